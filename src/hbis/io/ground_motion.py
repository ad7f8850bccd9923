"""Earthquake ground-motion records: PEER ``.AT2`` files and ``time,acc`` CSV files.

Two layouts are read (``shared/DATA_FORMAT.md``, section *Earthquake ground motions*):

* PEER ``.AT2``: four header lines, then acceleration samples in g, any number per
  line.  Both the NGA-West2 layout (line 1 ``PEER NGA STRONG MOTION DATABASE RECORD``,
  line 4 ``NPTS=   5372, DT=   .0100 SEC,``) and the 1999-era layout (line 1
  ``PEER STRONG MOTION DATABASE RECORD. PROCESSING BY ...``, line 3 ``ACCELERATION
  TIME HISTORY IN UNITS OF G. ...``, line 4 without trailing comma) are accepted, as is
  the NGA-West1 line 4 ``4000   .01000   NPTS, DT``.  The reader is deliberately
  tolerant of line 1 (it is free text in practice) and strict about what carries
  numbers: line 3 must say *acceleration* and name a known unit, line 4 must give NPTS
  and DT, and the number of samples must equal NPTS.  CRLF line ends, trailing commas
  and blank-padded last lines are accepted.
* CSV: a header row ``time,acc`` and one row per sample (optionally gzip-compressed,
  ``.csv.gz``), with a JSON sidecar of the same stem that names the unit, either as
  ``"unit"`` or as ``"channels": {"acc": {"unit": ...}}`` (both must agree if both are
  given).  Optional sidecar keys ``dt_s`` and ``npts`` are checked against the data.

Everything is converted to m/s² on reading.
"""

from __future__ import annotations

import csv
import gzip
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

from hbis.errors import RecordError
from hbis.io.units import G, UNITS, quantity_of_unit, to_si

__all__ = ["GroundMotionRecord", "read_ground_motion", "read_at2", "read_acc_csv"]

#: Relative tolerance on the time step: a CSV time column may deviate from the
#: uniform grid t0 + k·dt by this fraction of dt (covers printing round-off), and a
#: sidecar ``dt_s`` must agree with the time column to this fraction.
DT_RTOL = 1e-3

#: Unit words found in AT2 line 3 -> unit names of :data:`hbis.io.units.UNITS`.
_AT2_UNITS = {
    "G": "g",
    "CM/S/S": "cm/s2",
    "CM/SEC/SEC": "cm/s2",
    "CM/S2": "cm/s2",
    "CM/S^2": "cm/s2",
    "CM/SEC2": "cm/s2",
    "M/S/S": "m/s2",
    "M/SEC/SEC": "m/s2",
    "M/S2": "m/s2",
    "M/S^2": "m/s2",
}

_NPTS_DT_NAMED = re.compile(
    r"NPTS\s*=\s*(?P<npts>\d+)\s*,?\s*DT\s*=\s*(?P<dt>[-+0-9.EeDd]+)", re.IGNORECASE
)
_NPTS_DT_WEST1 = re.compile(
    r"^\s*(?P<npts>\d+)\s+(?P<dt>[-+0-9.EeDd]+)\s+NPTS\s*,\s*DT", re.IGNORECASE
)
_UNITS_OF = re.compile(r"UNITS\s+OF\s+(?P<unit>[A-Z0-9/^*.]+)", re.IGNORECASE)


@dataclass(frozen=True)
class GroundMotionRecord:
    """One horizontal component of an earthquake ground acceleration.

    Attributes
    ----------
    name : str
        Record name (the file stem, unless the caller renames it).
    dt : float
        Uniform time step (s).
    acc : numpy.ndarray, shape (n,)
        Ground acceleration (m/s²), read-only, sample k at time k·dt.
    source : pathlib.Path or None
        File the record was read from.
    metadata : Mapping
        Header information (format, original unit, header lines or sidecar contents).
    """

    name: str
    dt: float
    acc: np.ndarray
    source: Path | None = None
    metadata: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        where = self.source if self.source is not None else self.name
        if not (np.isfinite(self.dt) and self.dt > 0.0):
            raise RecordError(f"{where}: time step must be a positive number, got DT={self.dt!r}")
        acc = np.array(self.acc, dtype=float)
        if acc.ndim != 1 or acc.size < 2:
            raise RecordError(f"{where}: need a 1-D series of at least 2 samples, got shape {acc.shape}")
        _check_finite(acc, where)
        acc.flags.writeable = False
        object.__setattr__(self, "acc", acc)
        object.__setattr__(self, "dt", float(self.dt))
        object.__setattr__(self, "metadata", MappingProxyType(dict(self.metadata)))

    @property
    def npts(self) -> int:
        """Number of samples."""
        return int(self.acc.size)

    @property
    def duration(self) -> float:
        """Time of the last sample (s)."""
        return (self.npts - 1) * self.dt

    @property
    def time(self) -> np.ndarray:
        """Sample times k·dt (s)."""
        return np.arange(self.npts) * self.dt

    @property
    def pga(self) -> float:
        """Peak ground acceleration max|ü_g| (m/s²)."""
        return float(np.max(np.abs(self.acc)))

    @property
    def pga_g(self) -> float:
        """Peak ground acceleration in g."""
        return self.pga / G

    def scaled(self, factor: float) -> "GroundMotionRecord":
        """Return the record with every sample multiplied by ``factor`` (> 0)."""
        if not (np.isfinite(factor) and factor > 0.0):
            raise RecordError(f"{self.name}: scale factor must be positive, got {factor!r}")
        meta = dict(self.metadata)
        meta["scale"] = float(factor) * float(meta.get("scale", 1.0))
        return GroundMotionRecord(self.name, self.dt, factor * self.acc, self.source, meta)


def read_ground_motion(path: str | Path) -> GroundMotionRecord:
    """Read a ground-motion record, choosing the layout from the file name.

    ``*.AT2`` (any case) is read by :func:`read_at2`; ``*.csv`` and ``*.csv.gz`` by
    :func:`read_acc_csv`.

    Raises
    ------
    RecordError
        Unknown file type, or any problem found by the layout's reader.
    """
    path = Path(path)
    name = path.name.lower()
    if name.endswith(".at2"):
        return read_at2(path)
    if name.endswith(".csv") or name.endswith(".csv.gz"):
        return read_acc_csv(path)
    raise RecordError(f"{path}: unknown ground-motion file type (expected .AT2, .csv or .csv.gz)")


def read_at2(path: str | Path) -> GroundMotionRecord:
    """Read a PEER ``.AT2`` acceleration file (NGA-West2, NGA-West1 or 1999 layout).

    Parameters
    ----------
    path : str or Path
        The ``.AT2`` file.

    Returns
    -------
    GroundMotionRecord
        Acceleration in m/s²; ``metadata`` holds ``format``, ``unit`` (as in the
        file), ``header`` (the four lines), ``event`` (line 2) and ``npts``.

    Raises
    ------
    RecordError
        Fewer than four header lines, a line 3 that does not describe an acceleration
        in a known unit, a line 4 without NPTS/DT, DT ≤ 0, a non-numeric sample,
        NPTS different from the number of samples, or NaN/inf samples.
    """
    path = Path(path)
    text = path.read_text(encoding="latin-1")
    lines = text.splitlines()
    if len(lines) < 4:
        raise RecordError(f"{path}: an AT2 file needs 4 header lines, found {len(lines)} lines")
    header = [line.rstrip() for line in lines[:4]]

    if "ACCELERATION" not in header[2].upper():
        raise RecordError(f"{path}: line 3 does not describe an acceleration series: {header[2].strip()!r}")
    unit_match = _UNITS_OF.search(header[2])
    if unit_match is None:
        raise RecordError(f"{path}: line 3 names no unit ('UNITS OF ...'): {header[2].strip()!r}")
    unit_word = unit_match.group("unit").upper().rstrip(".,")
    if unit_word not in _AT2_UNITS:
        raise RecordError(
            f"{path}: unknown unit {unit_match.group('unit')!r} on line 3; "
            f"known: {', '.join(sorted(set(_AT2_UNITS)))}"
        )
    unit = _AT2_UNITS[unit_word]

    npts_dt = _NPTS_DT_NAMED.search(header[3]) or _NPTS_DT_WEST1.search(header[3])
    if npts_dt is None:
        raise RecordError(f"{path}: line 4 gives no 'NPTS=..., DT=...': {header[3].strip()!r}")
    npts = int(npts_dt.group("npts"))
    dt = _parse_float(npts_dt.group("dt"), path, "DT on line 4")
    if not (np.isfinite(dt) and dt > 0.0):
        raise RecordError(f"{path}: wrong time step DT={npts_dt.group('dt')} on line 4 (must be > 0)")

    values = []
    for lineno, line in enumerate(lines[4:], start=5):
        for token in line.replace(",", " ").split():
            values.append(_parse_float(token, path, f"sample on line {lineno}"))
    acc = np.asarray(values, dtype=float)
    if acc.size != npts:
        raise RecordError(f"{path}: NPTS={npts} on line 4 but {acc.size} samples in the file")
    _check_finite(acc, path)

    fmt = "PEER NGA AT2" if "NGA" in header[0].upper() else "PEER AT2 (legacy header)"
    meta = {
        "format": fmt,
        "unit": unit,
        "header": tuple(header),
        "event": header[1].strip(),
        "npts": npts,
    }
    return GroundMotionRecord(path.stem, dt, to_si(acc, unit), path, meta)


def read_acc_csv(path: str | Path) -> GroundMotionRecord:
    """Read a two-column ``time,acc`` CSV (or ``.csv.gz``) with its JSON sidecar.

    Parameters
    ----------
    path : str or Path
        The CSV file; the sidecar is the same name with ``.json`` instead of
        ``.csv``/``.csv.gz``.

    Returns
    -------
    GroundMotionRecord
        Acceleration in m/s², name = ``record_id`` of the sidecar or the file stem;
        ``metadata`` is the sidecar plus ``format``, ``unit`` and ``t0`` (first time, s).
        The record is re-based to start at t = 0 (its first sample is ü_g(0)).

    Raises
    ------
    RecordError
        Missing or unreadable sidecar, no/unknown/non-acceleration unit, header other
        than ``time,acc``, non-numeric or NaN/inf values, fewer than 2 rows, a
        non-uniform time column, or a sidecar ``dt_s``/``npts`` that disagrees with the data.
    """
    path = Path(path)
    stem = path.name[: -len(".csv.gz")] if path.name.lower().endswith(".csv.gz") else path.stem
    sidecar_path = path.with_name(stem + ".json")
    if not sidecar_path.exists():
        raise RecordError(f"{path}: sidecar {sidecar_path.name} not found (it must name the unit)")
    try:
        sidecar = json.loads(sidecar_path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise RecordError(f"{sidecar_path}: not valid JSON ({exc})") from None
    if not isinstance(sidecar, dict):
        raise RecordError(f"{sidecar_path}: expected a JSON object")
    unit = _sidecar_unit(sidecar, sidecar_path)

    opener = gzip.open if path.name.lower().endswith(".gz") else open
    with opener(path, "rt", encoding="utf-8", newline="") as handle:
        rows = list(csv.reader(handle))
    rows = [row for row in rows if any(cell.strip() for cell in row)]
    if not rows:
        raise RecordError(f"{path}: empty file")
    columns = [cell.strip() for cell in rows[0]]
    if columns != ["time", "acc"]:
        raise RecordError(f"{path}: header must be 'time,acc', found {','.join(columns)!r}")
    data = np.empty((len(rows) - 1, 2))
    for i, row in enumerate(rows[1:]):
        if len(row) != 2:
            raise RecordError(f"{path}: row {i + 2} has {len(row)} fields, expected 2")
        for j, cell in enumerate(row):
            data[i, j] = _parse_float(cell, path, f"row {i + 2}, column {columns[j]!r}")
    if data.shape[0] < 2:
        raise RecordError(f"{path}: need at least 2 samples, found {data.shape[0]}")
    time, acc = data[:, 0], data[:, 1]
    _check_finite(time, path, "time")
    _check_finite(acc, path, "acc")

    n = time.size
    dt = (time[-1] - time[0]) / (n - 1)
    if not dt > 0.0:
        raise RecordError(f"{path}: time column does not increase (t0={time[0]}, t_end={time[-1]})")
    deviation = np.abs(time - (time[0] + dt * np.arange(n)))
    worst = int(np.argmax(deviation))
    if deviation[worst] > DT_RTOL * dt:
        raise RecordError(
            f"{path}: non-uniform time step: row {worst + 2} is at t={time[worst]!r} s, "
            f"{deviation[worst]:.3g} s off the uniform grid of step {dt:.6g} s"
        )
    if "dt_s" in sidecar:
        dt_side = _parse_float(sidecar["dt_s"], sidecar_path, "dt_s")
        if not abs(dt_side - dt) <= DT_RTOL * dt:
            raise RecordError(
                f"{path}: wrong time step: sidecar dt_s={dt_side} s but the time column has step {dt:.6g} s"
            )
    if "npts" in sidecar and int(sidecar["npts"]) != n:
        raise RecordError(f"{path}: NPTS mismatch: sidecar npts={sidecar['npts']} but {n} samples in the file")

    meta = dict(sidecar)
    meta.update({"format": "time,acc CSV", "unit": unit, "t0": float(time[0])})
    name = str(sidecar.get("record_id", stem))
    return GroundMotionRecord(name, dt, to_si(acc, unit), path, meta)


def _sidecar_unit(sidecar: Mapping[str, Any], sidecar_path: Path) -> str:
    """The acceleration unit named by a sidecar (top level and/or channel ``acc``)."""
    named = []
    if "unit" in sidecar:
        named.append(("unit", sidecar["unit"]))
    channel = sidecar.get("channels", {}).get("acc") if isinstance(sidecar.get("channels"), dict) else None
    if isinstance(channel, dict) and "unit" in channel:
        named.append(("channels.acc.unit", channel["unit"]))
    if not named:
        raise RecordError(f"{sidecar_path}: no unit given ('unit' or 'channels.acc.unit')")
    units = {str(value) for _, value in named}
    if len(units) > 1:
        raise RecordError(f"{sidecar_path}: sidecar disagrees with itself on the unit: {dict(named)}")
    unit = units.pop()
    if unit not in UNITS:
        raise RecordError(f"{sidecar_path}: unknown unit {unit!r}; known units: {', '.join(UNITS)}")
    if quantity_of_unit(unit) != "acceleration":
        raise RecordError(f"{sidecar_path}: unit {unit!r} is not an acceleration unit")
    return unit


def _parse_float(token: Any, path: Path, what: str) -> float:
    """``float(token)`` accepting Fortran ``D`` exponents; RecordError naming the place."""
    try:
        return float(str(token).strip().replace("D", "E").replace("d", "e"))
    except ValueError:
        raise RecordError(f"{path}: {what} is not a number: {token!r}") from None


def _check_finite(values: np.ndarray, where: Any, column: str = "acceleration") -> None:
    """Raise RecordError naming the first NaN/inf sample."""
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        raise RecordError(
            f"{where}: {bad.size} non-finite {column} sample(s) (NaN/inf), first at index {bad[0]}"
            f" (value {values[bad[0]]!r})"
        )
