"""Parallel, resumable sweeps: each run is cached on disk as it ends, a rerun skips it."""
import json
import os
import sys
from pathlib import Path

from joblib import Parallel, delayed

__all__ = ["sweep"]


def _one(fn, key, kwargs, cache):
    if cache is not None and cache.exists():
        return json.loads(cache.read_text())
    value = fn(**kwargs)
    if cache is not None:
        tmp = cache.with_suffix(".part")
        tmp.write_text(json.dumps(value))
        os.replace(tmp, cache)           # a run is either fully written or absent
    return value


def sweep(fn, jobs, cache_dir=None, n_jobs=-1, progress=None, desc="runs"):
    """Run ``fn(**kwargs)`` for each ``(key, kwargs)`` of `jobs`, in parallel.

    Each result (JSON-serializable) is written to ``cache_dir/<key>.json`` when its run
    ends; an interrupted sweep loses only the runs in progress. `progress` (default:
    when stderr is a terminal) shows a tqdm bar. Returns ``{key: result}``.
    """
    cache = None if cache_dir is None else Path(cache_dir)
    if cache is not None:
        cache.mkdir(parents=True, exist_ok=True)
    progress = sys.stderr.isatty() if progress is None else progress
    tasks = [delayed(_one)(fn, key, kw, None if cache is None else cache / f"{key}.json")
             for key, kw in jobs]
    par = Parallel(n_jobs=n_jobs, return_as="generator")
    out = par(tasks)
    if progress:
        from tqdm.auto import tqdm
        out = tqdm(out, total=len(tasks), desc=desc)
    return dict(zip([k for k, _ in jobs], out))
