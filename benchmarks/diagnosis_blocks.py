"""Fit time of the Hammerstein identification for sizes of its blocks of valve rows,
as ratios to the first size, run alternately in one process on one BLAS thread.

    python benchmarks/diagnosis_blocks.py [--bytes 48000000,16777216] [--loops 8]
                                          [--repeat 3] [--seed 11]

The dense stage computes the valve positions of thousands of (fS, fD, start) rows in
blocks of ``hammerstein_id.CHUNK_BYTES`` and filters each block; every size gives the
same bits (checked here), only the time differs. 48 000 000 bytes is 2000 rows of a
3000-sample loop, the block before 16 MiB.
"""
import argparse
import time

import numpy as np
from threadpoolctl import threadpool_limits

from stictiontools.diagnosis import fit_hammerstein, random_loops
from stictiontools.diagnosis import hammerstein_id


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bytes", default="48000000,16777216",
                    help="block sizes in bytes, the first is the baseline")
    ap.add_argument("--loops", type=int, default=8)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seed", type=int, default=11)
    args = ap.parse_args(argv)
    sizes = [int(v) for v in args.bytes.split(",")]
    loops = [rec for rec, _, _ in random_loops(args.loops, seed=args.seed)]
    times = {b: [] for b in sizes}
    fits = {b: [] for b in sizes}
    default = hammerstein_id.CHUNK_BYTES
    try:
        with threadpool_limits(1):
            for rep in range(args.repeat):
                for rec in loops:
                    # alternate the order too: the first fit after another pays its
                    # allocations
                    for b in (sizes if rep % 2 == 0 else sizes[::-1]):
                        hammerstein_id.CHUNK_BYTES = b
                        t = time.perf_counter()
                        f = fit_hammerstein(rec.op, rec.pv)
                        times[b].append(time.perf_counter() - t)
                        if rep == 0:
                            fits[b].append(f)
    finally:
        hammerstein_id.CHUNK_BYTES = default
    base = float(np.sum(times[sizes[0]]))
    print(f"{args.loops} loops of seed {args.seed} x {args.repeat}, 1 BLAS thread")
    for b in sizes:
        same = all(f == g for f, g in zip(fits[b], fits[sizes[0]]))
        print(f"blocks of {b} bytes: total {np.sum(times[b]):.2f} s, ratio "
              f"{np.sum(times[b]) / base:.3f}, median per fit {np.median(times[b]):.2f} s, "
              f"same fits as the first: {same}")


if __name__ == "__main__":
    main()
