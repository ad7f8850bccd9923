"""Raw release records of buildings in the record format, for the whole chain on other buildings.

Two tests per building (shared/DATA_FORMAT.md: a 5-s hold at the push, the release, accelerations in
g with 2 mg noise and offsets, the base displacement with 0.05 mm noise, the push force), made by the
engine from shear frames of 2, 3 and 4 storeys, whose fixed-base higher modes are not stage 2's
node-pattern completion, or from the Augusta twins' declared building; declared effects only, or one
effect of :data:`loop_injection.FAMILIES`. Used by the stage-2 tests and
``solvers_bench/other_buildings.py``.
"""

from __future__ import annotations

import dataclasses

import gzip
import json
from pathlib import Path

import numpy as np

from loop_injection import AUGUSTA, FAMILIES, declared_isolation, injected_effect, shear_frame

from hbis.engine import Release
from hbis.identify.datasets import isolation_data, load_processed
from hbis.io.units import G
from hbis.loop.release.diagnose import BaseModel, fit_model
from hbis.loop.release.effects import AppliedEffect, simulate_channels
from hbis.model.sensors import SensorEffect


#: name → (fixed-base superstructure at λ = 1, building mass t, slider load kN, two tests: (id, u0 m,
#: k0, k1 kN/m per bearing, Q kN, μ)); the Augusta twins' declared building with its own tests for
#: the chain on the building the method was written for
BUILDINGS = {
    "two": (shear_frame([600.0, 420.0], [6.0e5, 4.0e5], [0.03, 0.04]), 1600.0, 9000.0, None),
    "three": (shear_frame([600.0, 450.0, 300.0], [8.0e5, 6.0e5, 4.0e5], [0.03, 0.04, 0.04]), 2000.0, 12000.0, None),
    "four": (shear_frame([420.0, 400.0, 380.0, 250.0], [9.0e5, 8.0e5, 6.5e5, 4.0e5], [0.03, 0.04, 0.04, 0.03]),
             2100.0, 12000.0, None),
    "augusta": (AUGUSTA.superstructure, AUGUSTA.mass_t, AUGUSTA.slider_load_kN,
                tuple(t[:6] for t in AUGUSTA.tests)),
}
#: the shear frames' two tests: (id, u0 m, k0, k1 kN/m per bearing, Q kN, μ)
TESTS = (("A", 0.11, 1500.0, 420.0, 28.0, 0.010), ("B", 0.08, 1650.0, 450.0, 26.0, 0.0095))
FS_HZ, HOLD_S, RECORD_S = 1000.0, 5.0, 40.0


def channel_names(n_floors: int) -> list[str]:
    """The accelerometer channels of a frame of ``n_floors``, base first."""
    return ["GFL-X"] + [f"{i}FL-X" for i in range(1, n_floors + 1)]


def on_building(inject, names: list[str]):
    """``inject``, a sensor effect on a channel the building has not (the Augusta roof's ``3FL-X``
    on a two-storey frame) moved to its roof channel."""
    if isinstance(inject, SensorEffect) and inject.channel not in names + ["u_b", "v_b"]:
        return dataclasses.replace(inject, channel=names[-1])
    return inject


def write_dataset(folder: Path, building: str, family: str | None, size: str, seed: int) -> dict:
    """Two raw release tests of ``building`` with one injected effect of ``family`` (None: declared
    effects only) in ``folder``; returns what was injected."""
    superstructure, m_total, n_kn, tests = BUILDINGS[building]
    base = BaseModel(superstructure, 1.0)
    n = superstructure.n_floors
    rng = np.random.default_rng(seed)
    inject, truth = FAMILIES[family](rng, size) if family else (None, {})
    names = channel_names(n)
    inject = on_building(inject, names)
    dt = 1.0 / FS_HZ
    for test in tests or TESTS:
        tid, u0 = test[:2]
        b = base.building(declared_isolation(test, m_total, n_kn))
        if inject is not None and not isinstance(inject, SensorEffect):
            b = inject(b)
        levels = {f"{q_}{i}": (q_, i) for q_ in ("disp", "acc") for i in range(n + 1)}
        ch = simulate_channels([b], u0, dt, int(RECORD_S * FS_HZ), levels)
        hold = int(HOLD_S * FS_HZ)
        clean = {names[i]: np.concatenate([np.zeros(hold), ch[f"acc{i}"][0]]) for i in range(n + 1)}  # m/s²
        clean["X-base"] = np.concatenate([np.full(hold, u0), ch["disp0"][0]])  # m
        if isinstance(inject, SensorEffect):  # the bench's channels: u_b is the base displacement
            key = "X-base" if inject.channel == "u_b" else inject.channel
            clean[key] = inject.apply(clean[key], dt)
        cols = {c: x / G + 2e-3 * rng.standard_normal(x.size) + rng.uniform(-1e-3, 1e-3)
                for c, x in clean.items() if c != "X-base"}
        disp = clean["X-base"]
        cols["X-base"] = disp + 5e-5 * rng.standard_normal(disp.size)
        meta = {"test_id": tid, "kind": "release", "sampling_rate_hz": FS_HZ, "u0_m": u0,
                "u_res_m": float(disp[-1]), "push_force_kN": float(Release(u0).push_force(b)),
                "channels": {**{c: {"quantity": "acceleration", "unit": "g", "level": i} for i, c in enumerate(names)},
                             "X-base": {"quantity": "displacement", "unit": "m", "level": 0}},
                "notes": f"synthetic {building} building, {n} storeys ({family or 'declared effects only'}), hbis engine"}
        (folder / f"{tid}.json").write_text(json.dumps(meta, indent=1))
        t = np.arange(disp.size) * dt
        with gzip.open(folder / f"{tid}.csv.gz", "wt") as fh:
            fh.write(",".join(["time", *cols]) + "\n")
            rows = np.column_stack([t, *cols.values()])
            np.savetxt(fh, rows, fmt=["%.3f"] + ["%.6g"] * len(cols), delimiter=",")
    return truth


def generator_errors(folder: Path, building: str, family: str | None, size: str, seed: int) -> dict[str, float]:
    """Test id → mean channel NRMSE [%] of the generator's own model on the processed records of
    ``folder`` (:func:`write_dataset`'s building, isolation and injected effect; nothing fitted,
    the processing's windows and baselines as the loop sees them): what a diagnosis of these
    records can reach, so that a miss is either the loop's or the records' (an effect the base
    model's refit explains to within the acceptance threshold of this error is not in the data)."""
    superstructure, m_total, n_kn, tests = BUILDINGS[building]
    inject = FAMILIES[family](np.random.default_rng(seed), size)[0] if family else None
    inject = on_building(inject, channel_names(superstructure.n_floors))
    effect = (AppliedEffect(injected_effect(inject, family), {}),)
    rows = {t[0]: t for t in tests or TESTS}
    out = {}
    for d in (isolation_data(r) for r in load_processed(folder)):
        out[d.test_id] = fit_model(BaseModel(superstructure, 1.0), [d], effect,
                                   {d.test_id: declared_isolation(rows[d.test_id], m_total, n_kn)},
                                   max_evaluations=0).error
    return out
