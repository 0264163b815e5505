"""Open-loop simulation of plant (3): our plain loop against control.input_output_response.

Both run the same interconnected plant in this process, 1000 samples; the ratio is
python-control's time over ours (best of 5). Run: python benchmarks/open_loop.py [--json]
"""
import argparse
import json
import time

import control
import numpy as np

from stictiontools import QuadrupleTank, hammerstein, simulate_open_loop, third_order_plant, valve


def best_of(fn, repeat=5):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def cases(T, rng):
    tank = hammerstein([valve(6.0, 2.0, dt=5.0, name="V1"),
                        valve(0.0, 0.0, dt=5.0, name="V2", offset=1)],
                       QuadrupleTank().discretize(5.0))
    yield ("quadruple tank (2 valves, RK4)", tank, 5.0,
           np.clip(40 + np.cumsum(rng.normal(0, 2, (T, 2)), 0), 0, 100),
           np.r_[39.58, 38.15, 12.0, 12.19, 1.51, 1.42])
    siso = hammerstein(valve(5.0, 2.0, dt=1.0, name="V"), third_order_plant())
    yield ("SISO P(s) (1 valve, linear)", siso, 1.0,
           np.clip(50 + np.cumsum(rng.normal(0, 2, (T, 1)), 0), 0, 100), np.r_[50.0, 0, 0, 0])


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    rows = []
    for name, plant, dt, u, z0 in cases(args.samples, rng):
        t = np.arange(args.samples) * dt
        ours = simulate_open_loop(plant, u.T, z0)
        ref = control.input_output_response(plant, t, u.T, z0)
        p = ours.outputs.shape[0]
        err = float(np.abs(ours.outputs - ref.outputs[:p]).max())
        t_ours = best_of(lambda: simulate_open_loop(plant, u.T, z0))
        t_ref = best_of(lambda: control.input_output_response(plant, t, u.T, z0))
        rows.append(dict(plant=name, samples=args.samples, ours_s=t_ours,
                         python_control_s=t_ref, ratio=t_ref / t_ours, max_abs_diff=err))
    if args.json:
        print(json.dumps(rows))
    else:
        for r in rows:
            print(f"{r['plant']:34s} ours {r['ours_s'] * 1e3:7.2f} ms   python-control "
                  f"{r['python_control_s'] * 1e3:7.2f} ms   ratio {r['ratio']:5.1f}x   "
                  f"max |dy| {r['max_abs_diff']:.1e}")


if __name__ == "__main__":
    main()
