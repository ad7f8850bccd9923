"""Loaders of release-test and device-test records (CSV.gz + JSON sidecar).

A test is two files side by side (``shared/DATA_FORMAT.md``): ``<id>.csv.gz``, a
gzip-compressed CSV with a ``time`` column and one column per channel, and
``<id>.json``, the sidecar naming each channel's quantity, unit and level.  The
loaders convert every channel to SI (m/s², m/s, m, kN) and reject anything
malformed with a :class:`~hbis.errors.RecordError` whose message names the file,
the channel or field, and the offending value.
"""

from __future__ import annotations

import gzip
import io
import json
import math
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hbis.errors import RecordError
from hbis.io.units import quantity_of_unit, to_si

__all__ = [
    "ChannelInfo",
    "TestRecord",
    "DeviceTestRecord",
    "load_test",
    "load_dataset",
    "load_device_test",
]

#: Relative tolerance on the time step: the CSV stores time with a few decimals.
_DT_RTOL = 1e-3


@dataclass(frozen=True)
class ChannelInfo:
    """Description of one channel, as the sidecar gives it.

    Attributes
    ----------
    quantity : str
        'acceleration', 'displacement', 'velocity' or 'force'.
    unit : str
        Unit of the samples in the file (the loaded data are in SI).
    level : int or None
        0 = isolation level (base slab), 1..N floors; None for device tests.
    """

    quantity: str
    unit: str
    level: int | None = None


@dataclass(frozen=True)
class TestRecord:
    """A push-and-release test record in SI units.

    Attributes
    ----------
    test_id, kind : str
    dt : float
        Time step (s).
    time : numpy.ndarray
        Sample times (s) from the start of the record.
    channels : dict[str, ChannelInfo]
    data : dict[str, numpy.ndarray]
        Samples per channel in SI: m/s² for accelerations, m for displacements.
    u0_m, u_res_m : float
        Measured initial and residual base displacements (m), the boundary
        conditions of the baseline fitting (Eq 2.2).
    push_force_kN : float or None
        Load-cell reading of the jack force just before release.
    path : pathlib.Path
        The CSV file.
    """

    test_id: str
    kind: str
    dt: float
    time: np.ndarray
    channels: dict[str, ChannelInfo]
    data: dict[str, np.ndarray]
    u0_m: float
    u_res_m: float
    push_force_kN: float | None
    path: Path

    def channels_of(self, quantity: str) -> list[str]:
        """Names of the channels measuring ``quantity``, ordered by level."""
        names = [n for n, c in self.channels.items() if c.quantity == quantity]
        return sorted(names, key=lambda n: (self.channels[n].level, n))


@dataclass(frozen=True)
class DeviceTestRecord:
    """A force–displacement laboratory test of one device, in SI units.

    Attributes
    ----------
    test_id : str
    dt : float
        Time step (s).
    time : numpy.ndarray
        Sample times (s).
    stroke_m : numpy.ndarray
        Imposed stroke (m), the displacement channel.
    force_kN : numpy.ndarray
        Measured device force (kN), the (first) force channel.
    stroke_channel, force_channel : str
        Names of the channels that gave ``stroke_m`` and ``force_kN``.
    channels : dict[str, ChannelInfo]
    data : dict[str, numpy.ndarray]
        Every channel in SI (m, m/s, kN).
    path : pathlib.Path
    """

    test_id: str
    dt: float
    time: np.ndarray
    stroke_m: np.ndarray
    force_kN: np.ndarray
    stroke_channel: str
    force_channel: str
    channels: dict[str, ChannelInfo]
    data: dict[str, np.ndarray]
    path: Path


def _pair(path) -> tuple[Path, Path]:
    """Return (csv, sidecar) paths for a ``.csv.gz``, ``.csv`` or ``.json`` path."""
    path = Path(path)
    name = path.name
    for suffix in (".csv.gz", ".csv", ".json"):
        if name.endswith(suffix):
            stem = path.with_name(name[: -len(suffix)])
            break
    else:
        raise RecordError(f"{path}: not a record file (expected .csv.gz, .csv or .json)")
    sidecar = stem.with_name(stem.name + ".json")
    csv = stem.with_name(stem.name + ".csv.gz")
    if not csv.exists() and stem.with_name(stem.name + ".csv").exists():
        csv = stem.with_name(stem.name + ".csv")
    for p in (csv, sidecar):
        if not p.is_file():
            raise RecordError(f"{p}: file not found (a record needs both .csv.gz and .json)")
    return csv, sidecar


def _read_sidecar(path: Path) -> dict:
    try:
        meta = json.loads(path.read_text(encoding="utf-8-sig"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise RecordError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise RecordError(f"{path}: sidecar must be a JSON object, got {type(meta).__name__}")
    return meta


def _number(meta: dict, key: str, path: Path, *, required: bool, positive: bool = False):
    value = meta.get(key)
    if value is None:
        if required:
            raise RecordError(f"{path}: field {key!r} is missing")
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise RecordError(f"{path}: field {key!r} must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise RecordError(f"{path}: field {key!r} must be positive, got {value!r}")
    return float(value)


def _channel_infos(meta: dict, path: Path, *, need_level: bool) -> dict[str, ChannelInfo]:
    raw = meta.get("channels")
    if not isinstance(raw, dict) or not raw:
        raise RecordError(f"{path}: field 'channels' must be a non-empty object")
    infos = {}
    for name, spec in raw.items():
        if not isinstance(spec, dict):
            raise RecordError(f"{path}: channel {name!r} must be an object, got {spec!r}")
        unit = spec.get("unit")
        if not isinstance(unit, str):
            raise RecordError(f"{path}: channel {name!r}: 'unit' must be a string, got {unit!r}")
        try:
            quantity = quantity_of_unit(unit)
        except RecordError as exc:
            raise RecordError(f"{path}: channel {name!r}: {exc}") from None
        declared = spec.get("quantity", quantity)
        if declared != quantity:
            raise RecordError(
                f"{path}: channel {name!r}: quantity {declared!r} does not match unit {unit!r} "
                f"(a {quantity} unit)"
            )
        level = spec.get("level")
        if need_level or level is not None:
            if isinstance(level, bool) or not isinstance(level, int) or level < 0:
                raise RecordError(
                    f"{path}: channel {name!r}: 'level' must be an integer >= 0, got {level!r}"
                )
        infos[name] = ChannelInfo(quantity=quantity, unit=unit, level=level)
    return infos


def _read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    """Read header and samples; every failure becomes a RecordError naming ``path``."""
    try:
        if path.name.endswith(".gz"):
            with gzip.open(path, "rb") as fh:
                raw = fh.read()
        else:
            raw = path.read_bytes()
        text = raw.decode("utf-8-sig")  # tolerate a byte-order mark
    except (OSError, EOFError, zlib.error, UnicodeDecodeError) as exc:
        raise RecordError(f"{path}: cannot read ({exc})") from None
    lines = text.splitlines()
    if not lines or not lines[0].strip():
        raise RecordError(f"{path}: empty file (no header row)")
    header = [h.strip() for h in lines[0].split(",")]
    if any(not h for h in header):
        raise RecordError(f"{path}: header has an empty column name: {lines[0]!r}")
    if len(set(header)) != len(header):
        raise RecordError(f"{path}: header repeats a column name: {lines[0]!r}")
    if header[0] != "time":
        raise RecordError(f"{path}: first column must be 'time', got {header[0]!r}")
    body = [ln for ln in lines[1:] if ln.strip()]
    if len(body) < 2:
        raise RecordError(f"{path}: needs at least 2 samples, got {len(body)}")
    try:
        values = np.loadtxt(io.StringIO("\n".join(body)), delimiter=",", dtype=float, ndmin=2)
    except ValueError as exc:
        raise RecordError(f"{path}: malformed sample row ({exc})") from None
    if values.shape[1] != len(header):
        raise RecordError(
            f"{path}: rows have {values.shape[1]} values but the header names {len(header)} columns"
        )
    bad = ~np.isfinite(values)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise RecordError(
            f"{path}: channel {header[col]!r}: non-finite sample {values[row, col]!r} "
            f"at data row {row + 1}"
        )
    return header, values


def _uniform_step(time: np.ndarray, path: Path) -> float:
    steps = np.diff(time)
    if np.any(steps <= 0):
        i = int(np.flatnonzero(steps <= 0)[0])
        raise RecordError(
            f"{path}: channel 'time': not increasing at data row {i + 2} "
            f"({time[i]!r} -> {time[i + 1]!r})"
        )
    dt = (time[-1] - time[0]) / (len(time) - 1)
    dev = np.abs(steps - dt)
    if dev.max() > _DT_RTOL * dt:
        i = int(np.argmax(dev))
        raise RecordError(
            f"{path}: channel 'time': non-uniform time step {steps[i]!r} s at data row {i + 2} "
            f"(mean step {dt!r} s)"
        )
    return float(dt)


def _load_pair(path, *, kind: str):
    csv, sidecar = _pair(path)
    meta = _read_sidecar(sidecar)
    found_kind = meta.get("kind")
    if found_kind != kind:
        raise RecordError(f"{sidecar}: field 'kind' must be {kind!r}, got {found_kind!r}")
    test_id = meta.get("test_id")
    if not isinstance(test_id, str) or not test_id:
        raise RecordError(f"{sidecar}: field 'test_id' must be a non-empty string, got {test_id!r}")
    infos = _channel_infos(meta, sidecar, need_level=(kind == "release"))
    header, values = _read_csv(csv)
    missing = [n for n in infos if n not in header]
    if missing:
        raise RecordError(f"{csv}: missing column(s) {missing} named in {sidecar.name}")
    extra = [n for n in header[1:] if n not in infos]
    if extra:
        raise RecordError(f"{csv}: column(s) {extra} are not described in {sidecar.name}")
    time = values[:, 0].copy()
    dt = _uniform_step(time, csv)
    rate = _number(meta, "sampling_rate_hz", sidecar, required=False, positive=True)
    if rate is not None and abs(rate * dt - 1.0) > _DT_RTOL:
        raise RecordError(
            f"{sidecar}: sampling_rate_hz {rate!r} disagrees with the CSV time step {dt!r} s"
        )
    dt_side = _number(meta, "dt_s", sidecar, required=False, positive=True)
    if dt_side is not None and abs(dt_side / dt - 1.0) > _DT_RTOL:
        raise RecordError(f"{sidecar}: dt_s {dt_side!r} disagrees with the CSV time step {dt!r} s")
    npts = meta.get("npts")
    if npts is not None and npts != len(time):
        raise RecordError(f"{sidecar}: npts {npts!r} disagrees with the {len(time)} CSV rows")
    data = {n: to_si(values[:, header.index(n)], infos[n].unit) for n in infos}
    for n, x in data.items():
        bad = np.flatnonzero(~np.isfinite(x))
        if bad.size:
            raise RecordError(f"{csv}: channel {n!r}: sample {bad[0]} overflows when converted from "
                              f"{infos[n].unit} to SI")
    return csv, sidecar, meta, test_id, infos, time, dt, data


def load_test(path) -> TestRecord:
    """Load a release test from its ``.csv.gz`` or ``.json`` path.

    Parameters
    ----------
    path : str or pathlib.Path
        Either file of the pair; the other must sit beside it.

    Returns
    -------
    TestRecord
        Channels converted to SI.

    Raises
    ------
    RecordError
        Missing file or column, malformed CSV or JSON, unknown unit, NaN/inf,
        non-uniform or decreasing time, or a sidecar that disagrees with the CSV.
    """
    csv, sidecar, meta, test_id, infos, time, dt, data = _load_pair(path, kind="release")
    if not any(c.quantity == "acceleration" for c in infos.values()):
        raise RecordError(f"{sidecar}: no acceleration channel")
    return TestRecord(
        test_id=test_id,
        kind="release",
        dt=dt,
        time=time,
        channels=infos,
        data=data,
        u0_m=_number(meta, "u0_m", sidecar, required=True),
        u_res_m=_number(meta, "u_res_m", sidecar, required=True),
        push_force_kN=_number(meta, "push_force_kN", sidecar, required=False),
        path=csv,
    )


def load_dataset(folder) -> list[TestRecord]:
    """Load every release test of a folder, sorted by test_id.

    ``truth.json`` (the generator's truth of a synthetic dataset) is skipped.

    Raises
    ------
    RecordError
        If the folder does not exist or holds no test.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise RecordError(f"{folder}: not a directory")
    sidecars = sorted(p for p in folder.glob("*.json") if p.name != "truth.json")
    if not sidecars:
        raise RecordError(f"{folder}: no test sidecar (*.json) found")
    return sorted((load_test(p) for p in sidecars), key=lambda r: r.test_id)


def load_device_test(path) -> DeviceTestRecord:
    """Load a device test (``"kind": "device"``) from its ``.csv.gz`` or ``.json`` path.

    The stroke is the displacement channel and the device force the force
    channel named ``friction_force`` / ``force`` if present, else the first
    force channel of the sidecar.

    Returns
    -------
    DeviceTestRecord
        Stroke in m, force in kN, every channel in SI.

    Raises
    ------
    RecordError
        As :func:`load_test`, or if no displacement or no force channel exists.
    """
    csv, sidecar, meta, test_id, infos, time, dt, data = _load_pair(path, kind="device")
    disp = [n for n, c in infos.items() if c.quantity == "displacement"]
    forces = [n for n, c in infos.items() if c.quantity == "force"]
    if not disp:
        raise RecordError(f"{sidecar}: no displacement (stroke) channel")
    if not forces:
        raise RecordError(f"{sidecar}: no force channel")
    preferred = [n for n in forces if n in ("friction_force", "force")]
    force = (preferred or forces)[0]
    return DeviceTestRecord(
        test_id=test_id,
        dt=dt,
        time=time,
        stroke_m=data[disp[0]],
        force_kN=data[force],
        stroke_channel=disp[0],
        force_channel=force,
        channels=infos,
        data=data,
        path=csv,
    )
