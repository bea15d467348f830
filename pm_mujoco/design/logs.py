"""Rig logs: time, measured position and measured chamber pressure, as CSV.

The format read by ``pm-mujoco identify`` and written by ``pm-mujoco excite``: a header row,
then one row per sample, SI units::

    t_s,x_m,p_pa
    0.0,0.01801,200312.5
    ...

Other column names are mapped with ``columns={"t": "time", "x": "pos", "p": "pressure"}``
(the CLI's ``--columns t=time,x=pos,p=pressure``); further columns are ignored.
:func:`read_log` checks what identification needs and names the problem in one line.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["DEFAULT_COLUMNS", "MIN_RATE_HZ", "RigLog", "check_log", "parse_columns", "read_log", "write_log"]

#: Default column names: time [s], position [m], pressure [Pa].
DEFAULT_COLUMNS = {"t": "t_s", "x": "x_m", "p": "p_pa"}
#: Lowest accepted mean sampling rate [Hz].
MIN_RATE_HZ = 100.0


@dataclass(frozen=True)
class RigLog:
    """One logged rig run.

    Attributes
    ----------
    t_s : ndarray
        Sample times [s], strictly increasing.
    x_m : ndarray
        Measured contraction [m] (positive up).
    p_pa : ndarray
        Measured gauge pressure [Pa].
    """

    t_s: np.ndarray
    x_m: np.ndarray
    p_pa: np.ndarray

    @property
    def duration_s(self) -> float:
        """Time from the first to the last sample [s]."""
        return float(self.t_s[-1] - self.t_s[0])

    @property
    def rate_hz(self) -> float:
        """Mean sampling rate [Hz]."""
        return (self.t_s.size - 1) / self.duration_s

    def slice(self, start: int, stop: int) -> RigLog:
        """Samples ``start:stop``."""
        return RigLog(self.t_s[start:stop], self.x_m[start:stop], self.p_pa[start:stop])


def parse_columns(text: str | None) -> dict[str, str]:
    """``"t=time,x=pos,p=pressure"`` -> ``{"t": "time", "x": "pos", "p": "pressure"}`` (missing keys: defaults).

    Raises
    ------
    ValueError
        An item that is not ``KEY=NAME`` with ``KEY`` one of ``t``, ``x``, ``p``.
    """
    columns = dict(DEFAULT_COLUMNS)
    if not text:
        return columns
    for item in text.split(","):
        key, sep, name = item.partition("=")
        key, name = key.strip(), name.strip()
        if not sep or key not in DEFAULT_COLUMNS or not name:
            raise ValueError(f"--columns: each item must be t=NAME, x=NAME or p=NAME, got {item!r}")
        columns[key] = name
    return columns


def write_log(path: str | Path, log: RigLog) -> Path:
    """Write ``log`` as CSV with the header ``t_s,x_m,p_pa`` (full float precision)."""
    path = Path(path)
    data = np.column_stack([log.t_s, log.x_m, log.p_pa])
    np.savetxt(path, data, delimiter=",", header="t_s,x_m,p_pa", comments="", fmt="%.17g")
    return path


def read_log(path: str | Path, columns: dict[str, str] | None = None, *, min_samples: int = 200) -> RigLog:
    """Read and check a rig log.

    Parameters
    ----------
    path : str or Path
        CSV file with a header row.
    columns : dict, optional
        Column names for ``"t"``, ``"x"``, ``"p"`` (default :data:`DEFAULT_COLUMNS`).
    min_samples : int
        Fewest samples accepted.

    Raises
    ------
    ValueError
        One line: the file cannot be read, a column is missing, a value is not a finite
        number (NaN included; the row is named), time is not strictly increasing, the log
        is too short, or its mean rate is below :data:`MIN_RATE_HZ`.
    """
    columns = dict(DEFAULT_COLUMNS) | dict(columns or {})
    path = Path(path)
    try:
        with path.open(newline="") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise ValueError(f"log {str(path)!r}: cannot read it ({exc.strerror or exc})") from None
    if not rows:
        raise ValueError(f"log {str(path)!r}: empty file (expected a header row {','.join(DEFAULT_COLUMNS.values())})")
    header = [h.strip() for h in rows[0]]
    index = {}
    for key, what in (("t", "time [s]"), ("x", "position [m]"), ("p", "pressure [Pa]")):
        name = columns[key]
        if name not in header:
            raise ValueError(
                f"log {str(path)!r}: missing column {name!r} ({what}); the header has {', '.join(header)} "
                f"(map other names with --columns {key}=NAME)"
            )
        index[key] = header.index(name)
    body = [r for r in rows[1:] if any(c.strip() for c in r)]
    values = np.empty((len(body), 3))
    for i, row in enumerate(body):
        for j, key in enumerate(("t", "x", "p")):
            try:
                v = float(row[index[key]])
            except (IndexError, ValueError):
                raise ValueError(
                    f"log {str(path)!r}: row {i + 2}, column {columns[key]!r}: not a number "
                    f"({row[index[key]] if index[key] < len(row) else 'missing'!r})"
                ) from None
            if not math.isfinite(v):
                raise ValueError(f"log {str(path)!r}: row {i + 2}, column {columns[key]!r}: {v!r} (must be finite)")
            values[i, j] = v
    log = RigLog(values[:, 0], values[:, 1], values[:, 2])
    return check_log(log, source=f"log {str(path)!r}", min_samples=min_samples)


def check_log(log: RigLog, source: str = "log", *, min_samples: int = 200) -> RigLog:
    """Check a log's length, time axis and values (see :func:`read_log`); returns it."""
    t = np.asarray(log.t_s, dtype=float)
    x = np.asarray(log.x_m, dtype=float)
    p = np.asarray(log.p_pa, dtype=float)
    if not (t.shape == x.shape == p.shape and t.ndim == 1):
        raise ValueError(f"{source}: t_s, x_m and p_pa must be 1-D arrays of one length")
    for name, a in (("t_s", t), ("x_m", x), ("p_pa", p)):
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise ValueError(f"{source}: `{name}[{bad[0]}]` is {float(a[bad[0]])!r} (must be finite)")
    if t.size < min_samples:
        raise ValueError(f"{source}: too short: `t_s` has {t.size} samples, need at least {min_samples}")
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0.0)
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"{source}: time `t_s` must increase strictly: sample {i + 1} at t={float(t[i + 1])!r} s "
            f"follows t={float(t[i])!r} s"
        )
    rate = (t.size - 1) / (t[-1] - t[0])
    if rate < MIN_RATE_HZ:
        raise ValueError(f"{source}: mean sampling rate {rate:.4g} Hz is below {MIN_RATE_HZ:g} Hz")
    return RigLog(t, x, p)
