"""Loop records (PV, OP, SP with a sample time) and the readers for them.

The input of every diagnosis: a CSV file with columns Time, PV, OP, SP, or a loop of
the International Stiction Data Base file ``isdb10.mat``. No paper equations here.
"""
import csv
import os
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import numpy as np

__all__ = ["LoopRecord", "read_csv", "write_csv", "read_isdb", "loop_files",
           "MIN_SAMPLES", "GAP_STEPS"]

#: Shortest record a diagnosis accepts: fewer samples cannot show a limit cycle.
MIN_SAMPLES = 100

#: A Time step longer than this many sample times (or one that goes back) is a gap:
#: the samples on either side are not one continuous run (historian exports join
#: the days they hold; the irregular stamps of one run vary by far less).
GAP_STEPS = 5


@dataclass(frozen=True)
class LoopRecord:
    """One control loop's routine data.

    Parameters
    ----------
    name : str
        Loop name (a CSV file's name without ``.csv``).
    pv, op : array_like, shape (N,)
        Process variable and controller output (the valve input), in the plant's units.
    sp : array_like, shape (N,), optional
        Set point; defaults to the mean of `pv` (a regulator at a constant set point).
    ts : float, default 1.0
        Sample time in seconds.
    source : str, optional
        Where the record came from (a path), for messages.
    breaks : tuple of int, optional
        Samples that start a new continuous run after a gap in time (:func:`read_csv`
        finds them in the Time column); a diagnosis analyses the longest run.

    Examples
    --------
    >>> rec = LoopRecord("demo", pv=np.sin(np.arange(200) / 5), op=np.arange(200.0))
    >>> rec.n, rec.ts, float(rec.sp[0]) == float(np.mean(rec.pv))
    (200, 1.0, True)
    >>> LoopRecord("joined", pv=np.zeros(300), op=np.zeros(300), breaks=(120,)).runs
    [(0, 120), (120, 300)]
    """

    name: str
    pv: np.ndarray
    op: np.ndarray
    sp: np.ndarray = None
    ts: float = 1.0
    source: str = field(default="", compare=False)
    breaks: tuple = ()

    def __post_init__(self):
        where = self.source or self.name
        arrays = {}
        for key in ("pv", "op", "sp"):
            value = getattr(self, key)
            if value is None:
                continue
            try:
                arr = np.asarray(value, dtype=float).ravel()
            except (TypeError, ValueError):
                raise ValueError(f"{where}: {key.upper()} is not numeric") from None
            arrays[key] = arr
        n = len(arrays["pv"])
        if "sp" not in arrays:
            arrays["sp"] = np.full(n, np.nanmean(arrays["pv"]) if n else 0.0)
        for key, arr in arrays.items():
            if len(arr) != n:
                raise ValueError(f"{where}: {key.upper()} has {len(arr)} samples, "
                                 f"PV has {n}")
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise ValueError(f"{where}: {key.upper()} has {bad.size} missing or "
                                 f"non-finite samples (first at row {bad[0]}); fill or "
                                 f"cut the gap before diagnosing")
        if n < MIN_SAMPLES:
            raise ValueError(f"{where}: {n} samples, a diagnosis needs at least "
                             f"{MIN_SAMPLES}")
        if not (np.isfinite(self.ts) and self.ts > 0):
            raise ValueError(f"{where}: sample time ts must be > 0 (got {self.ts!r})")
        breaks = tuple(np.atleast_1d(self.breaks).tolist())
        if (not all(isinstance(b, int) and 0 < b < n for b in breaks)
                or list(breaks) != sorted(set(breaks))):
            raise ValueError(f"{where}: breaks must be increasing sample indices in "
                             f"1..{n - 1} (got {self.breaks!r})")
        object.__setattr__(self, "breaks", breaks)
        start, stop = self.longest_run()
        if breaks and stop - start < MIN_SAMPLES:
            raise ValueError(f"{where}: the longest continuous run between the gaps "
                             f"in time (before samples {', '.join(map(str, breaks))}) "
                             f"has {stop - start} samples, a diagnosis needs at least "
                             f"{MIN_SAMPLES}")
        for key, arr in arrays.items():
            object.__setattr__(self, key, arr)
        object.__setattr__(self, "ts", float(self.ts))

    @property
    def n(self):
        """Number of samples."""
        return len(self.pv)

    @property
    def error(self):
        """Control error SP - PV."""
        return self.sp - self.pv

    @property
    def runs(self):
        """The continuous runs between the breaks, as (start, stop) sample indices."""
        edges = [0, *self.breaks, self.n]
        return list(zip(edges[:-1], edges[1:]))

    def longest_run(self):
        """The longest continuous run, the latest of equally long ones (start, stop)."""
        return max(self.runs, key=lambda r: (r[1] - r[0], r[0]))


def _column(header, name, where, required=True):
    lowered = [h.strip().lower() for h in header]
    if name in lowered:
        return lowered.index(name)
    if required:
        raise ValueError(f"{where}: no {name.upper()} column (columns: "
                         f"{', '.join(h.strip() for h in header)})")
    return None


def _numbers(cells, where, column, decimal_comma):
    values = np.empty(len(cells))
    for i, cell in enumerate(cells):
        text = cell.replace(",", ".") if decimal_comma else cell
        try:
            values[i] = float(text) if text and text.lower() != "nan" else np.nan
        except ValueError:
            raise ValueError(f"{where}: non-numeric {column!r} entry {cell!r} at data "
                             f"row {i + 1}") from None
    return values


def _is_datetime(cell):
    try:
        float(cell.replace(",", "."))
        return False
    except ValueError:
        return _parse_datetime(cell) is not None


def _parse_datetime(cell):
    try:
        return datetime.fromisoformat(cell.replace("Z", "+00:00"))
    except ValueError:
        return None


def _seconds(cells, where, column):
    """An ISO 8601 date-time column as seconds from its first stamp."""
    stamps = []
    for i, cell in enumerate(cells):
        stamp = _parse_datetime(cell)
        if stamp is None:
            raise ValueError(f"{where}: {column!r} entry {cell!r} at data row {i + 1} is "
                             f"neither a number nor an ISO 8601 date-time")
        stamps.append(stamp)
    try:
        return np.array([(t - stamps[0]).total_seconds() for t in stamps])
    except TypeError:
        raise ValueError(f"{where}: {column!r} mixes date-times with and without a "
                         f"time zone") from None


def read_csv(path, name=None):
    """Read a loop record from a CSV file with columns Time, PV, OP, SP.

    Column names are case-insensitive, the delimiter is a comma or a semicolon (then
    a decimal comma is read as a point) and extra columns are ignored. The sample time
    is the median step of the Time column, numbers in seconds or ISO 8601 date-times
    such as ``2024-05-01 12:00:05`` (irregular stamps are tolerated); without a Time
    column it is 1 (sample index). A step of more than ``GAP_STEPS`` sample times, or
    one back in time, is a gap between two runs of the record (``LoopRecord.breaks``).
    Without an SP column the set point is the mean PV.
    The file is UTF-8 (a byte-order mark is skipped) or else Latin-1.

    Parameters
    ----------
    path : str or os.PathLike
        The CSV file.
    name : str, optional
        Loop name; default the file name without ``.csv``.

    Returns
    -------
    LoopRecord

    Raises
    ------
    ValueError
        Naming the file and the problem: no PV or OP column, a non-numeric entry, a
        missing value, fewer than 100 samples, a Time column that does not increase.
    """
    path = os.fspath(path)
    name = name or os.path.splitext(os.path.basename(path))[0]
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except OSError as exc:
        raise ValueError(f"{path}: cannot read ({exc.strerror})") from None
    try:    # UTF-8, with the byte-order mark spreadsheet programs write
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:      # a legacy export (a degree sign in Latin-1)
        text = raw.decode("latin-1")
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if not lines:
        raise ValueError(f"{path}: empty file")
    delim = ";" if lines[0].count(";") > lines[0].count(",") else ","
    rows = list(csv.reader(lines, delimiter=delim))
    header, body = rows[0], rows[1:]
    cols = {k: _column(header, k, path, required=k in ("pv", "op"))
            for k in ("time", "pv", "op", "sp")}
    # a semicolon file is usually a decimal-comma one (a comma cannot delimit there)
    decimal_comma = delim == ";"
    data = {}
    for key, j in cols.items():
        if j is None:
            continue
        cells = [row[j].strip() if j < len(row) else "" for row in body]
        if key == "time" and cells and _is_datetime(cells[0]):
            data[key] = _seconds(cells, path, header[j].strip())
            continue
        data[key] = _numbers(cells, path, header[j].strip(), decimal_comma)
    ts, breaks = 1.0, ()
    if "time" in data and len(data["time"]) >= 2:
        steps = np.diff(data["time"])
        if not np.all(np.isfinite(steps)) or np.median(steps) <= 0:
            raise ValueError(f"{path}: the Time column does not increase")
        ts = float(np.median(steps))
        breaks = tuple(np.flatnonzero((steps > GAP_STEPS * ts) | (steps < 0)) + 1)
    return LoopRecord(name, data["pv"], data["op"], data.get("sp"), ts, source=path,
                      breaks=breaks)


def write_csv(record, path, *, delimiter=","):
    """Write a loop record as a CSV file with columns Time, PV, OP, SP.

    The form :func:`read_csv` reads, so that a simulated or edited record can go to
    ``stictiontools diagnose``. Time is in seconds from 0; after each of
    ``record.breaks`` it jumps by ``GAP_STEPS`` sample times more, so the file holds
    the same runs. Numbers are written in full (the shortest text that reads back as
    the same float); with ``delimiter=";"`` they take a decimal comma, as spreadsheet
    programs of decimal-comma locales write such files.

    Parameters
    ----------
    record : LoopRecord
        The record to write.
    path : str or os.PathLike
        The CSV file (overwritten).
    delimiter : {",", ";"}, default ","
        Column separator.

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    ValueError
        A record that is not a LoopRecord, a delimiter other than ``,`` or ``;``, or a
        file that cannot be written.

    Examples
    --------
    >>> import os, tempfile
    >>> rec = LoopRecord("demo", pv=np.sin(np.arange(300) / 7), op=np.arange(300.0),
    ...                  ts=2.0, breaks=(150,))
    >>> path = write_csv(rec, os.path.join(tempfile.mkdtemp(), "demo.csv"))
    >>> back = read_csv(path)
    >>> all(np.array_equal(getattr(back, k), getattr(rec, k)) for k in ("pv", "op", "sp"))
    True
    >>> back.name, back.ts, back.breaks
    ('demo', 2.0, (150,))
    """
    if not isinstance(record, LoopRecord):
        raise ValueError(f"record must be a LoopRecord (got {type(record).__name__})")
    if delimiter not in (",", ";"):
        raise ValueError(f"delimiter must be ',' or ';' (got {delimiter!r})")
    path = os.fspath(path)
    k = np.arange(record.n)
    gaps_before = np.searchsorted(np.asarray(record.breaks, int), k, side="right")
    time = (k + GAP_STEPS * gaps_before) * record.ts

    def cell(v):
        text = repr(float(v))     # the shortest text that reads back as the same float
        return text.replace(".", ",") if delimiter == ";" else text

    lines = [delimiter.join(("Time", "PV", "OP", "SP"))]
    lines += [delimiter.join(map(cell, row))
              for row in zip(time, record.pv, record.op, record.sp)]
    try:
        with open(path, "w", encoding="utf-8") as fh:
            fh.write("\n".join(lines) + "\n")
    except OSError as exc:
        raise ValueError(f"{path}: cannot write ({exc.strerror})") from None
    return Path(path)


def read_isdb(path, sector=None):
    """Read the loops of the ISDB file ``isdb10.mat`` (Jelali and Huang, 2010).

    Parameters
    ----------
    path : str
        The ``isdb10.mat`` file (``cdata.<sector>.loopN`` structures with fields Ts,
        PV, OP, SP and comments).
    sector : str, optional
        Only this sector (for example ``"chemicals"``).

    Returns
    -------
    dict of str to LoopRecord
        Keyed ``"<sector>/loopN"``; each record's ``source`` holds the ISDB comment.
    """
    from scipy.io import loadmat
    from scipy.io.matlab import MatReadError

    try:
        mat = loadmat(path, squeeze_me=True, struct_as_record=False)
    except (OSError, ValueError, MatReadError) as exc:     # a truncated or text file
        raise ValueError(f"{path}: cannot read as a MATLAB file ({exc})") from None
    if "cdata" not in mat:
        raise ValueError(f"{path}: no 'cdata' structure (not an ISDB file)")
    cdata = mat["cdata"]
    out = {}
    for sec in getattr(cdata, "_fieldnames", []):
        if sector is not None and sec != sector:
            continue
        group = getattr(cdata, sec)
        for loop in getattr(group, "_fieldnames", []):
            rec = getattr(group, loop)
            fields = set(getattr(rec, "_fieldnames", []))
            if not {"PV", "OP"} <= fields:
                continue
            sp = getattr(rec, "SP", None) if "SP" in fields else None
            if sp is not None and np.size(sp) != np.size(rec.PV):
                sp = None
            ts = float(np.atleast_1d(getattr(rec, "Ts", 1.0))[0]) if "Ts" in fields else 1.0
            comment = str(getattr(rec, "comments", "")) if "comments" in fields else ""
            out[f"{sec}/{loop}"] = LoopRecord(f"{sec}/{loop}", rec.PV, rec.OP, sp,
                                              ts if ts > 0 else 1.0, source=comment)
    if not out:
        raise ValueError(f"{path}: no loops found" +
                         (f" in sector {sector!r}" if sector else ""))
    return out


def loop_files(paths):
    """The CSV files named by `paths`: files as given, directories as their sorted
    ``*.csv`` files.

    Parameters
    ----------
    paths : str, os.PathLike or list of them

    Returns
    -------
    list of str

    Raises
    ------
    ValueError
        A path that does not exist, or a directory without CSV files.
    """
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    files = []
    for p in map(os.fspath, paths):
        if os.path.isdir(p):
            found = sorted(f for f in os.listdir(p) if f.lower().endswith(".csv"))
            if not found:
                raise ValueError(f"{p}: directory without CSV files")
            files += [os.path.join(p, f) for f in found]
        elif os.path.exists(p):
            files.append(p)
        else:
            raise ValueError(f"{p}: no such file or directory")
    return files
