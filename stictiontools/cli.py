"""The ``stictiontools`` command: linearize the tank (28), run a valve law, reproduce the
paper, diagnose stiction in recorded loops.

linearize, valve, reproduce, diagnose; bad input prints one line and exits with status 2.
"""
import argparse
import json
import sys

import numpy as np

__all__ = ["main"]


def _linearize(args):
    from .linearize import linearize, operating_point
    from .processes import QuadrupleTank

    proc = QuadrupleTank(args.preset).discretize(args.Ts, nsub=args.nsub)
    op = operating_point(proc, chi=args.chi)
    lin = linearize(proc, op.xi, op.chi)
    out = {"preset": args.preset, "Ts": args.Ts, "chi": op.chi.tolist(),
           "xi": op.xi.tolist(), "y": op.y.tolist(), "A": lin.A.tolist(),
           "B": lin.B.tolist(), "C": lin.C.tolist(), "dt": lin.dt}
    if args.json:
        print(json.dumps(out))
    else:
        np.set_printoptions(precision=4, suppress=True)
        print(f"quadruple tank, preset {args.preset!r}, Ts = {args.Ts} s")
        print(f"chi_ss = {op.chi}\nxi_ss  = {op.xi}\nA =\n{lin.A}\nB =\n{lin.B}")


def _read_inputs(path):
    """Valve inputs from a CSV file: one column per valve, an optional header row
    (a file this command wrote: its ``chi`` columns are left out)."""
    import csv
    try:
        with open(path, newline="") as fh:
            rows = [r for r in csv.reader(fh) if any(c.strip() for c in r)]
    except OSError as exc:
        raise ValueError(f"--input: cannot read {path} ({exc.strerror})") from None
    names = None
    if rows:
        try:
            [float(c) for c in rows[0]]
        except ValueError:
            names, rows = [c.strip() for c in rows[0]], rows[1:]
    if not rows:
        raise ValueError(f"--input: {path} has no data rows")
    try:
        data = np.array([[float(c) for c in r] for r in rows])
    except ValueError as exc:
        raise ValueError(f"--input: {path} has a non-numeric entry ({exc})") from None
    if data.ndim != 2 or len({len(r) for r in rows}) != 1:
        raise ValueError(f"--input: {path} has rows of different lengths")
    if names is not None:
        keep = [i for i, n in enumerate(names) if not n.lower().startswith("chi")]
        data = data[:, keep]
    if not np.all(np.isfinite(data)):
        raise ValueError(f"--input: {path} contains NaN or inf")
    return data


def _valve(args):
    from .valves import HeStiction

    data = _read_inputs(args.input)
    ncol = data.shape[1]
    for name in ("fs", "fd") + (("x0",) if args.x0 is not None else ()):
        vals = getattr(args, name)
        if len(vals) not in (1, ncol):
            raise ValueError(f"--{name}: give one value or one per input column ({ncol})")
        if not np.all(np.isfinite(vals)):
            raise ValueError(f"--{name} must be finite (got {vals})")
    law = HeStiction(np.broadcast_to(args.fs, ncol), np.broadcast_to(args.fd, ncol), args.M)
    # the valve starts where the first input is, unless told otherwise
    x0 = data[0] if args.x0 is None else np.broadcast_to(args.x0, ncol)
    chi = law.simulate(data, x0)
    header = ",".join([f"u{i}" for i in range(ncol)] + [f"chi{i}" for i in range(ncol)])
    np.savetxt(args.output, np.hstack([data, chi]), delimiter=",", header=header,
               comments="", fmt="%.10g")


def _writable(out):
    """Refuse an output directory that cannot be created or written, before any run."""
    import os
    import tempfile
    from pathlib import Path

    path = Path(out)
    probe = path
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK):
        raise ValueError(f"--out: {out} is not a writable directory")
    if path.exists():
        try:
            tempfile.TemporaryFile(dir=path).close()
        except OSError:
            raise ValueError(f"--out: {out} is not a writable directory") from None


def _reproduce(args):
    import time

    from .experiments import EXTRA_STUDIES, STUDIES

    studies = STUDIES if args.study == "all" else (args.study,)
    if args.study not in STUDIES + EXTRA_STUDIES + ("all",):
        raise ValueError(f"unknown study {args.study!r}; choose from "
                         f"{', '.join(STUDIES + EXTRA_STUDIES + ('all',))}")
    levels = None
    if args.noise_levels is not None:
        from .experiments.table2 import check_levels
        levels = check_levels(args.noise_levels)
    _writable(args.out)
    if args.scheduler:
        from .experiments.sweep import dask_client, use_scheduler
        dask_client(args.scheduler).close()      # fail now, clearly, not mid-study
        use_scheduler(args.scheduler)
    t0 = time.perf_counter()
    results = {}
    for name in studies:
        mod = __import__(f"stictiontools.experiments.{name}", fromlist=["run"])
        kw = dict(levels=levels) if name == "table2" else {}
        data, text = mod.run(args.out, quick=args.quick,
                             progress=None if not args.json else False, **kw)
        results[name] = data
        if not args.json:
            print(text + "\n", flush=True)
    wall = time.perf_counter() - t0
    if args.json:
        print(json.dumps(results[studies[0]] if len(studies) == 1
                         else {"study": "all", "wall_time_s": wall, "studies": results}))
    else:
        print(f"{len(studies)} studies in {wall:.0f} s; files in {args.out}")


def _diagnose(args):
    from .diagnosis.batch import diagnose_files

    if args.jobs < 1:
        raise ValueError(f"--jobs must be >= 1 (got {args.jobs})")
    results, errors = diagnose_files(args.paths, n_jobs=args.jobs, plot_dir=args.plot,
                                     progress=not args.no_progress,
                                     scheduler=args.scheduler)
    for path, message in errors:
        print(f"stictiontools diagnose: error: {message}", file=sys.stderr)
    if args.json:
        rows = []
        for r in results:
            d = r.to_dict()
            if r.stiction is not True:
                d["fs"] = d["fd"] = d["fs_std"] = d["fd_std"] = None
            rows.append(d)
        print(json.dumps(rows))
    else:
        for r in results:
            verdict = {True: "stiction", False: "no stiction", None: "undetermined"}
            fr = (f"  fS = {r.fs:.3g} +- {r.fs_std:.2g}, fD = {r.fd:.3g} +- {r.fd_std:.2g}"
                  if r.stiction else "")
            # a long record, or one with gaps in time, is analysed in part: say which
            part = f", samples {r.samples[0]}-{r.samples[1]}" if r.samples[0] else ""
            weak = ("  weak evidence: an oscillation from outside the loop looks alike"
                    if r.weak_evidence else "")
            alone = ("  decided by the evidence alone (the score says less)"
                     if r.evidence_alone else "")
            print(f"{r.loop}: {verdict[r.stiction]} (score {r.score:.2f}, "
                  f"{'oscillating' if r.oscillating else 'not oscillating'}{part}){fr}"
                  f"{weak}{alone}")
    if errors:
        raise ValueError(f"{len(errors)} of {len(errors) + len(results)} files could not "
                         f"be diagnosed")


def _parser():
    p = argparse.ArgumentParser(
        prog="stictiontools",
        description="MPC of processes with sticky valves (Bacci di Capaci et al.).")
    sub = p.add_subparsers(dest="command", required=True)
    lin = sub.add_parser("linearize", help="operating point and matrix (28)")
    lin.add_argument("--preset", default="paper", choices=["paper", "table1", "johansson"])
    lin.add_argument("--chi", type=float, nargs=2, default=[39.58, 38.15],
                     metavar=("CHI1", "CHI2"), help="valve positions [%%]")
    lin.add_argument("--Ts", type=float, default=5.0, help="sample time [s]")
    lin.add_argument("--nsub", type=int, default=None,
                     help="RK4 steps per sample (default: from the tank's time constants)")
    lin.add_argument("--json", action="store_true", help="print one JSON object")
    lin.set_defaults(func=_linearize)
    val = sub.add_parser("valve", help="He's semiphysical law on a recorded input")
    val.add_argument("--fs", type=float, nargs="+", required=True)
    val.add_argument("--fd", type=float, nargs="+", required=True)
    val.add_argument("--M", type=float, default=1.99)
    val.add_argument("--x0", type=float, nargs="+", default=None,
                     help="valve position before the first sample (default: the first "
                          "input, a valve at rest where it is driven)")
    val.add_argument("--input", required=True, help="CSV, one column per valve")
    val.add_argument("--output", required=True, help="CSV with u and chi columns")
    val.set_defaults(func=_valve)
    rep = sub.add_parser("reproduce", help="the paper's studies: figures, tables")
    rep.add_argument("study", help="fig9, fig12, fig14, table2, fig15, all (these five) "
                     "or robustness (its own: 7-23 minutes on 2 cores)")
    rep.add_argument("--out", default="results", help="output directory (default results)")
    rep.add_argument("--json", action="store_true", help="print one JSON object")
    rep.add_argument("--quick", action="store_true",
                     help="shortened scenarios (the tests use them)")
    rep.add_argument("--noise-levels", type=float, nargs="+", default=None,
                     help="R_wn values of table2 (default the paper's eight)")
    rep.add_argument("--scheduler", default=None, metavar="ADDRESS",
                     help="run on the Dask cluster at ADDRESS (tcp://host:8786); "
                          "unreachable after 10 s: exit 2")
    rep.set_defaults(func=_reproduce)
    dia = sub.add_parser("diagnose", help="stiction detection and fS, fD from loop records")
    dia.add_argument("paths", nargs="+", metavar="PATH",
                     help="CSV file (Time, PV, OP, SP) or a directory of them")
    dia.add_argument("--json", action="store_true", help="print one JSON list")
    dia.add_argument("--plot", default=None, metavar="DIR",
                     help="write a PNG per loop (phase plot, time series) to DIR")
    dia.add_argument("--jobs", type=int, default=2, help="parallel workers (default 2)")
    dia.add_argument("--no-progress", action="store_true", help="no progress bar")
    dia.add_argument("--scheduler", default=None, metavar="ADDRESS",
                     help="diagnose on the Dask cluster at ADDRESS; unreachable: exit 2")
    dia.set_defaults(func=_diagnose)
    return p


def main(argv=None):
    """Entry point of the ``stictiontools`` console command.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success, 2 on bad input (one line on stderr names the problem).
    """
    args = _parser().parse_args(argv)
    try:
        args.func(args)
    except (ValueError, RuntimeError, OSError) as exc:
        print(f"stictiontools {args.command}: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
