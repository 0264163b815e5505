"""Parallel, resumable sweeps: each run is cached on disk as it ends, a rerun skips it.

No paper equations here. A cached file holds the run's key and arguments beside its
result, so a file that is truncated, empty, or belongs to another run is named in a
warning and recomputed, never used. Workers stop when the process that started them
dies.
"""
import json
import os
import sys
import threading
import time
import uuid
import warnings
from pathlib import Path

from joblib import Parallel, delayed

__all__ = ["sweep", "load_cached", "CacheWarning"]


class CacheWarning(UserWarning):
    """A cached run could not be used and is recomputed (the message names the file)."""


_WATCHING = {"pid": None}


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _watch_owner(owner):
    """In a worker process: exit when the process that started the sweep is gone
    (a SIGKILLed sweep must not leave its workers computing for minutes)."""
    if owner == os.getpid() or _WATCHING["pid"] == os.getpid():
        return
    _WATCHING["pid"] = os.getpid()

    def watch():
        while _alive(owner):
            time.sleep(1.0)
        os._exit(1)
    threading.Thread(target=watch, daemon=True, name="owner-watch").start()


def _jsonable(kwargs):
    return json.loads(json.dumps(kwargs, sort_keys=True, default=str))


def load_cached(path, key, kwargs):
    """The result cached in `path` for (key, kwargs), or None when there is none.

    A file that cannot be read, is not the JSON this module writes, or was written
    for another key or other arguments is reported (:class:`CacheWarning`) and
    ignored.
    """
    path = Path(path)
    if not path.exists():
        return None
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        warnings.warn(f"{path}: unreadable cached run ({exc}); recomputing", CacheWarning,
                      stacklevel=2)
        return None
    if not isinstance(doc, dict) or set(doc) != {"key", "kwargs", "result"}:
        warnings.warn(f"{path}: not a cached run of this version; recomputing",
                      CacheWarning, stacklevel=2)
        return None
    if doc["key"] != key or doc["kwargs"] != _jsonable(kwargs):
        warnings.warn(f"{path}: holds run {doc['key']!r} with other arguments, not "
                      f"{key!r}; recomputing", CacheWarning, stacklevel=2)
        return None
    return doc["result"]


def _one(fn, key, kwargs, cache, owner):
    _watch_owner(owner)
    if cache is not None:
        hit = load_cached(cache, key, kwargs)
        if hit is not None:
            return hit
    value = fn(**kwargs)
    if cache is not None:
        doc = {"key": key, "kwargs": _jsonable(kwargs), "result": value}
        # a unique temporary name: two sweeps on one directory cannot collide
        tmp = cache.with_name(f".{cache.name}.{os.getpid()}.{uuid.uuid4().hex}.part")
        tmp.write_text(json.dumps(doc))
        os.replace(tmp, cache)           # a run is either fully written or absent
    return value


def sweep(fn, jobs, cache_dir=None, n_jobs=-1, progress=None, desc="runs"):
    """Run ``fn(**kwargs)`` for each ``(key, kwargs)`` of `jobs`, in parallel.

    Parameters
    ----------
    fn : callable
        Returns a JSON-serializable result.
    jobs : list of (str, dict)
        Key (the cache file's name) and keyword arguments of each run.
    cache_dir : path, optional
        Each result is written to ``cache_dir/<key>.json`` when its run ends; an
        interrupted sweep loses only the runs in progress.
    n_jobs : int, default -1
        joblib's worker count (-1: every core).
    progress : bool, optional
        Show a tqdm bar (default: when stderr is a terminal).
    desc : str
        Label of the bar.

    Returns
    -------
    dict
        ``{key: result}`` in the order of `jobs`.
    """
    cache = None if cache_dir is None else Path(cache_dir)
    if cache is not None:
        cache.mkdir(parents=True, exist_ok=True)
    progress = sys.stderr.isatty() if progress is None else progress
    owner = os.getpid()
    tasks = [delayed(_one)(fn, key, kw, None if cache is None else cache / f"{key}.json",
                           owner) for key, kw in jobs]
    par = Parallel(n_jobs=n_jobs, return_as="generator")
    out = par(tasks)
    if progress:
        from tqdm.auto import tqdm
        out = tqdm(out, total=len(tasks), desc=desc)
    return dict(zip([k for k, _ in jobs], out))
