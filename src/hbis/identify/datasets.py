"""From a dataset folder to the processed arrays each identification stage needs.

A dataset folder holds release tests (``<id>.csv.gz`` + ``<id>.json``, shared/DATA_FORMAT.md).
Each selected test is loaded (:func:`hbis.io.records.load_dataset`), processed by the Ch 2 chain
(:func:`hbis.signal.process_test`; time 0 = t1, the onset of base motion), and cut into

* :class:`IsolationData` — stage 1: absolute displacements and velocities of every level,
  u0, the load-cell push force;
* :class:`SuperstructureData` — stage 2: base absolute acceleration, floor velocities and
  accelerations (and displacements, reported only) relative to the base.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from hbis.errors import ConfigError, RecordError
from hbis.io.records import TestRecord, load_dataset
from hbis.model.sensors import SensorEffect
from hbis.signal import AUGUSTA_STORY_HEIGHTS_M, ProcessedTest, process_test

__all__ = ["ProcessedRecord", "IsolationData", "SuperstructureData", "load_processed", "corrected",
           "isolation_data", "superstructure_data"]


@dataclass(frozen=True)
class ProcessedRecord:
    """A raw release test and its processed response."""

    record: TestRecord
    processed: ProcessedTest

    @property
    def test_id(self) -> str:
        return self.record.test_id


@dataclass(frozen=True)
class IsolationData:
    """What stage 1 fits (Eq 3.6).

    Attributes
    ----------
    test_id : str
    dt : float
        Sampling interval [s].
    disp, vel, acc : ndarray, shape (n_levels, n_samples)
        Absolute displacement [m], velocity [m/s] and acceleration [m/s²] of base and floors
        from t1 on.
    u0 : float
        Push displacement at release [m].
    push_force_kN : float or None
        Load-cell push force at release [kN].
    channels : tuple of str
        Acceleration channel of each level.
    """

    test_id: str
    dt: float
    disp: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    u0: float
    push_force_kN: float | None
    channels: tuple[str, ...]


@dataclass(frozen=True)
class SuperstructureData:
    """What stage 2 fits (Eq 3.18).

    Attributes
    ----------
    test_id : str
    dt : float
    base_acc : ndarray, shape (n_samples,)
        Absolute base acceleration [m/s²].
    rel_disp, rel_vel, rel_acc : ndarray, shape (n_floors, n_samples)
        Floors 1..N relative to the base [m, m/s, m/s²].
    """

    test_id: str
    dt: float
    base_acc: np.ndarray
    rel_disp: np.ndarray
    rel_vel: np.ndarray
    rel_acc: np.ndarray


def _story_heights(record: TestRecord, given: Sequence[float] | None) -> tuple[float, ...]:
    if given is not None:
        return tuple(given)
    n_floors = len(record.channels_of("acceleration")) - 1
    if n_floors == len(AUGUSTA_STORY_HEIGHTS_M):
        return AUGUSTA_STORY_HEIGHTS_M
    return (1.0,) * n_floors


def load_processed(dataset: str | Path, test_ids: Sequence[str] | None = None,
                   story_heights_m: Sequence[float] | None = None) -> list[ProcessedRecord]:
    """Load and process the selected tests of a dataset folder (all when ``test_ids`` is None).

    ``story_heights_m`` only enter the drifts, which no stage uses; by default Augusta's when
    the record has three floors, else 1 m per story.

    Raises
    ------
    RecordError
        The folder is missing or holds no test, or a record is malformed or cannot be processed.
    ConfigError
        A requested test id is not in the folder (the message lists the ids there).
    """
    folder = Path(dataset)
    records = load_dataset(folder)
    by_id = {r.test_id: r for r in records}
    if test_ids:
        missing = [t for t in test_ids if t not in by_id]
        if missing:
            raise ConfigError(f"{folder}: no test {', '.join(map(repr, missing))}; tests there: {sorted(by_id)}")
        records = [by_id[t] for t in dict.fromkeys(test_ids)]
    return [ProcessedRecord(r, process_test(r, story_heights_m=_story_heights(r, story_heights_m))) for r in records]


def corrected(pr: ProcessedRecord, sensors: Sequence[SensorEffect],
              story_heights_m: Sequence[float] | None = None) -> ProcessedRecord:
    """The test with each raw channel of ``sensors`` corrected (:meth:`SensorEffect.correct`, SI
    units) and processed again: what the processing and every stage read when a channel's gain,
    lag or offset has been found. A sensor of a channel the record does not hold (``u_b``,
    ``v_b``: processed signals) is an error."""
    data = dict(pr.record.data)
    for s in sensors:
        if s.channel not in data:
            raise ConfigError(f"test {pr.test_id}: no raw channel {s.channel!r} to correct; channels: {sorted(data)}")
        data[s.channel] = s.correct(data[s.channel], pr.record.dt)
    record = replace(pr.record, data=data)
    return ProcessedRecord(record, process_test(record, story_heights_m=_story_heights(record, story_heights_m)))


def isolation_data(pr: ProcessedRecord) -> IsolationData:
    """Stage-1 arrays of a processed test."""
    p = pr.processed
    return IsolationData(pr.test_id, p.dt, p.disp, p.vel, p.acc, pr.record.u0_m, pr.record.push_force_kN,
                         p.channels)


def superstructure_data(pr: ProcessedRecord) -> SuperstructureData:
    """Stage-2 arrays of a processed test.

    Raises
    ------
    RecordError
        The record has no accelerometer above the base.
    """
    p = pr.processed
    if p.acc.shape[0] < 2:
        raise RecordError(
            f"{pr.record.path}: the superstructure stage needs accelerometers above the base (levels 1..N); "
            f"this record has only {list(p.channels)}"
        )
    return SuperstructureData(pr.test_id, p.dt, p.acc[0], p.rel_disp[1:], p.rel_vel[1:], p.rel_acc[1:])
