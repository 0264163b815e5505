"""Diagnose many loop records: files or directories of CSV, in parallel, with a
progress bar; a bad file is reported by name and the others go on.
"""
import os

from .records import loop_files, read_csv
from .verdict import diagnose

__all__ = ["diagnose_files", "plot_diagnosis"]


def _read(path):
    try:
        return read_csv(path), None
    except ValueError as exc:
        return None, str(exc)


def _diagnose(rec):
    try:
        return diagnose(rec), None
    except ValueError as exc:
        return None, str(exc)


def _one(path, plot_dir):
    rec, err = _read(path)
    if err is not None:
        return path, None, err
    result, err = _diagnose(rec)
    if err is None and plot_dir is not None:
        plot_diagnosis(rec, result, os.path.join(plot_dir, f"{rec.name}.png"))
    return path, result, err


def diagnose_files(paths, *, n_jobs=2, plot_dir=None, progress=True, scheduler=None):
    """Diagnose every loop record in `paths`.

    Parameters
    ----------
    paths : str or list of str
        CSV files, or directories whose ``*.csv`` files are read in sorted order.
    n_jobs : int, default 2
        Parallel workers (joblib processes); 1 runs in this process.
    plot_dir : str, optional
        Write one PNG per loop there (PV-OP phase plot with the fitted model, and the
        time series).
    progress : bool, default True
        A tqdm progress bar on stderr.
    scheduler : str, optional
        Address of a Dask scheduler: the records are read here and diagnosed on the
        cluster (default: the one set by ``experiments.sweep.use_scheduler``, else
        local workers).

    Returns
    -------
    results : list of Diagnosis
        One per readable file, in the order of the files.
    errors : list of (str, str)
        (file, message) for each file that could not be diagnosed.

    Raises
    ------
    ValueError
        A path that does not exist or a directory without CSV files.
    """
    files = loop_files(paths)
    if plot_dir is not None:
        os.makedirs(plot_dir, exist_ok=True)
    from ..experiments.sweep import _SCHEDULER
    scheduler = scheduler or _SCHEDULER["address"]
    if scheduler is not None:
        return _on_cluster(files, plot_dir, progress, scheduler)
    from tqdm.auto import tqdm

    bar = tqdm(total=len(files), desc="diagnose", unit="loop", disable=not progress)
    if n_jobs == 1 or len(files) == 1:
        out = []
        for f in files:
            out.append(_one(f, plot_dir))
            bar.update()
    else:
        from joblib import Parallel, delayed

        out = []
        for item in Parallel(n_jobs=n_jobs, return_as="generator")(
                delayed(_one)(f, plot_dir) for f in files):
            out.append(item)
            bar.update()
    bar.close()
    results = [r for _, r, e in out if e is None]
    errors = [(p, e) for p, _, e in out if e is not None]
    return results, errors


def _on_cluster(files, plot_dir, progress, address):
    from ..experiments.sweep import map_on_cluster

    read = [(f, *_read(f)) for f in files]
    recs = [(f, r) for f, r, e in read if e is None]
    errors = [(f, e) for f, _, e in read if e is not None]
    results = []
    for (f, rec), (res, err) in zip(recs, map_on_cluster(_diagnose, [(r,) for _, r in recs],
                                                         address, progress, "diagnose")):
        if err is not None:
            errors.append((f, err))
            continue
        if plot_dir is not None:
            plot_diagnosis(rec, res, os.path.join(plot_dir, f"{rec.name}.png"))
        results.append(res)
    return results, errors


def plot_diagnosis(record, result, path):
    """PV-OP phase plot with the fitted Hammerstein model, and the time series.

    Parameters
    ----------
    record : LoopRecord
    result : Diagnosis
    path : str
        PNG file to write.
    """
    import numpy as np

    from ..plotting import figure, save
    from .hammerstein_id import _lag, he_positions
    from .verdict import _prepare

    op, pv, sp, q, _, (first, _) = _prepare(record)    # the samples of the fit
    n = len(op)
    m = result.model
    x = he_positions(op, [m.fs], [m.fd], m.x0)[0]
    sim = _lag(x - x[0], m.pole, m.order)
    sim = np.r_[np.zeros(m.delay), sim[:n - m.delay]] * m.gain
    sim += np.mean(pv) - np.mean(sim)
    t = (first + np.arange(n) * q) * record.ts
    fig, (a1, a2, a3) = figure(3, 1, figsize=(7, 8))
    verdict = {True: "stiction", False: "no stiction", None: "undetermined"}[result.stiction]
    a1.plot(op, pv, ".", ms=2, color="0.6", label="record")
    a1.plot(x, sim, "-", lw=0.8, color="tab:blue",
            label=f"model: fS={m.fs:.3g}, fD={m.fd:.3g}")
    a1.set_xlabel("OP (and fitted valve position)")
    a1.set_ylabel("PV")
    a1.set_title(f"{record.name}: {verdict} (score {result.score:.2f})")
    a1.legend(fontsize=8)
    a2.plot(t, pv, lw=0.7, label="PV")
    a2.plot(t, sim, lw=0.7, label="model")
    a2.plot(t, sp, lw=0.7, color="k", label="SP")
    a2.legend(fontsize=8)
    a3.plot(t, op, lw=0.7, label="OP")
    a3.plot(t, x, lw=0.7, label="fitted valve position")
    a3.set_xlabel("time [s]")
    a3.legend(fontsize=8)
    save(fig, path)
