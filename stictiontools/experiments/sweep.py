"""Parallel, resumable sweeps: each run is cached on disk as it ends, a rerun skips it.

Runs go to local joblib workers, or to a Dask cluster (``scheduler=``, or
:func:`use_scheduler`) with the same cache, seeds and numbers. No paper equations here. A cached file holds the run's key and arguments beside its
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

__all__ = ["sweep", "load_cached", "CacheWarning", "use_scheduler", "dask_client",
           "SchedulerError", "CONNECT_TIMEOUT"]

#: Seconds to wait for a Dask scheduler before giving up (SchedulerError).
CONNECT_TIMEOUT = 10.0

#: The scheduler every sweep uses when none is passed (set by use_scheduler).
_SCHEDULER = {"address": None}


class SchedulerError(RuntimeError):
    """The Dask scheduler cannot be reached, or Dask is not installed."""


def use_scheduler(address):
    """Send every later :func:`sweep` (and batch diagnosis) to the Dask scheduler at
    `address` (for example ``"tcp://127.0.0.1:8786"``); None goes back to local
    workers. Returns the previous address.

    Parameters
    ----------
    address : str or None

    Returns
    -------
    str or None
        The address used until now.
    """
    old, _SCHEDULER["address"] = _SCHEDULER["address"], address
    return old


def dask_client(address, timeout=None):
    """A ``distributed.Client`` connected to `address`, or :class:`SchedulerError`
    after `timeout` seconds (default :data:`CONNECT_TIMEOUT`; never a hang).

    Parameters
    ----------
    address : str
        Scheduler address, for example ``"tcp://127.0.0.1:8786"``.
    timeout : float, optional
        Seconds to wait.

    Raises
    ------
    SchedulerError
        Dask missing, or no answer in time.
    """
    timeout = CONNECT_TIMEOUT if timeout is None else timeout
    try:
        from distributed import Client
    except ImportError:
        raise SchedulerError("a scheduler needs Dask: pip install "
                             "'stictiontools[dask]'") from None
    try:
        return Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise SchedulerError(f"cannot reach the Dask scheduler at {address} within "
                             f"{timeout:g} s ({type(exc).__name__}: {exc})") from None


def map_on_cluster(fn, args_list, address, progress=False, desc="runs"):
    """``[fn(*args) for args in args_list]`` on the Dask cluster at `address`, in
    order, as a generator (results arrive as the workers finish them)."""
    client = dask_client(address)
    try:
        futures = client.map(fn, *zip(*args_list), pure=False) if args_list else []
        it = (f.result() for f in futures)
        if progress:
            from tqdm.auto import tqdm
            it = tqdm(it, total=len(futures), desc=desc)
        yield from it
    finally:
        client.close()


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

    Parameters
    ----------
    path : path-like
        The cache file.
    key : str
        The run's key.
    kwargs : dict
        The run's arguments, compared with those stored.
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


def _store(cache, key, kwargs, value):
    doc = {"key": key, "kwargs": _jsonable(kwargs), "result": value}
    # a unique temporary name: two sweeps on one directory cannot collide
    tmp = cache.with_name(f".{cache.name}.{os.getpid()}.{uuid.uuid4().hex}.part")
    tmp.write_text(json.dumps(doc))
    os.replace(tmp, cache)               # a run is either fully written or absent


def _one(fn, key, kwargs, cache, owner):
    if owner is not None:
        _watch_owner(owner)
    if cache is not None:
        hit = load_cached(cache, key, kwargs)
        if hit is not None:
            return hit
    value = fn(**kwargs)
    if cache is not None:
        _store(cache, key, kwargs, value)
    return value


def _call(fn, kwargs):
    """One run on a Dask worker; the result comes back as JSON text, as the cache
    would hold it, so that a cluster run is the local run bit for bit."""
    return json.dumps(fn(**kwargs)), os.getpid()


def _on_cluster(fn, jobs, cache, address, progress, desc):
    """The sweep on Dask: the cache is read and written here, by the client (workers
    need not share its disk); only the runs it lacks go to the cluster."""
    paths = {key: None if cache is None else cache / f"{key}.json" for key, _ in jobs}
    done = {key: load_cached(paths[key], key, kw) if cache is not None else None
            for key, kw in jobs}
    todo = [(key, kw) for key, kw in jobs if done[key] is None]
    workers = set()
    results = map_on_cluster(_call, [(fn, kw) for _, kw in todo], address, progress, desc)
    for (key, kw), (text, pid) in zip(todo, results):
        value = json.loads(text)
        workers.add(pid)
        if cache is not None:
            _store(paths[key], key, kw, value)
        done[key] = value
    _on_cluster.last_worker_pids = workers
    return [done[key] for key, _ in jobs]


def sweep(fn, jobs, cache_dir=None, n_jobs=-1, progress=None, desc="runs",
          scheduler=None):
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
    scheduler : str, optional
        Address of a Dask scheduler (default: the one set by :func:`use_scheduler`,
        else local joblib workers). The cache is kept by this process either way.

    Returns
    -------
    dict
        ``{key: result}`` in the order of `jobs`.
    """
    cache = None if cache_dir is None else Path(cache_dir)
    if cache is not None:
        cache.mkdir(parents=True, exist_ok=True)
    progress = sys.stderr.isatty() if progress is None else progress
    scheduler = scheduler or _SCHEDULER["address"]
    if scheduler is not None:
        return dict(zip([k for k, _ in jobs],
                        _on_cluster(fn, jobs, cache, scheduler, progress, desc)))
    owner = os.getpid()
    tasks = [delayed(_one)(fn, key, kw, None if cache is None else cache / f"{key}.json",
                           owner) for key, kw in jobs]
    par = Parallel(n_jobs=n_jobs, return_as="generator")
    out = par(tasks)
    if progress:
        from tqdm.auto import tqdm
        out = tqdm(out, total=len(tasks), desc=desc)
    return dict(zip([k for k, _ in jobs], out))
