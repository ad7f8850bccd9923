"""The device-test driver: one dataset folder in, one :class:`DeviceDiagnosis` out.

:func:`diagnose_device_dataset` loads the device tests of a folder, splits them into training and
validation tests, runs the rounds (:func:`hbis.loop.diagnose.diagnose_device`, model chosen by
leave-one-record-out cross-validation over the training records), fits the one-state baselines
a user tries first (Coulomb, Coulomb + viscous, Bouc–Wen, LuGre, Dahl: each an independent fit,
cross-validated and validated the same way), optionally the model that reads the measured
auxiliary channels (reported apart), and points at what the final residual still holds
(:mod:`hbis.loop.device_pointer`). The CLI only parses and formats.

Initial state of a scored record (a left-out training record or a validation record): the
core's internal state (element core: slider position ``p0_m``; Bouc–Wen/LuGre/Dahl: ``z0``;
behind a backlash: the engagement coordinate ``s0``) is fitted on the first
:data:`hbis.loop.diagnose.STATE_WINDOW_FRACTION` of the record by a grid search, the device
parameters fixed; the error is taken over the whole record.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hbis.errors import ConfigError, RecordError
from hbis.io.records import load_device_test
from hbis.loop.diagnose import (
    STATE_WINDOW_FRACTION,
    DeviceCase,
    Diagnosis,
    Fit,
    case_errors,
    device_case,
    diagnose_device,
    fit_device_model,
    loo_cv,
    validate_fit,
)
from hbis.loop import core
from hbis.loop.device_pointer import Pointer, pointer
from hbis.loop.effects import DEVICE_EFFECTS, DataScales, DeviceModel, measured_input_effect
from hbis.loop.residuals import aux_correlation

__all__ = ["BASELINES", "periodicity", "split_tests", "aux_channels", "DeviceDiagnosis", "diagnose_device_dataset",
           "device_sidecars"]

#: One-state models a user tries first (effects added to the Coulomb slider), fitted beside the loop.
BASELINES = ((), ("viscous",), ("bouc_wen",), ("lugre",), ("dahl",))
#: |ρ| from which the residual is said to correlate with a measured input.
CORRELATION_NOTE = 0.3


def device_sidecars(folder: Path) -> dict[str, tuple[Path, str | None]]:
    """Test id → (sidecar path, kind) of every ``*.json`` sidecar of ``folder``."""
    folder = Path(folder)
    if not folder.is_dir():
        raise RecordError(f"{folder}: not a directory")
    out = {}
    for side in sorted(folder.glob("*.json")):
        if side.name == "truth.json":
            continue
        try:
            meta = json.loads(side.read_text(encoding="utf-8-sig"))
        except json.JSONDecodeError as exc:
            raise RecordError(f"{side}: not valid JSON ({exc})") from None
        out[str(meta.get("test_id", side.stem))] = (side, meta.get("kind"))
    if not out:
        raise RecordError(f"{folder}: no test sidecar (*.json) found")
    return out


def periodicity(u: np.ndarray) -> float:
    """Fraction of the stroke's power within ±2 bins of its largest spectral peak (1: a pure sine)."""
    a = np.abs(np.fft.rfft(u - u.mean())) ** 2
    k = int(np.argmax(a))
    return float(a[max(k - 2, 0):k + 3].sum() / a.sum()) if a.sum() > 0 else 1.0


def split_tests(records: dict, train, validate) -> tuple[list[str], list[str]]:
    """(train, validate) ids (:func:`hbis.loop.core.split_tests`); by default the least periodic
    stroke is validated, the rest trained on."""
    def least_periodic(ids: list[str]) -> tuple[list[str], list[str]]:
        held = [min(ids, key=lambda i: periodicity(records[i].stroke_m))] if len(ids) > 1 else []
        return [i for i in ids if i not in held], held

    return core.split_tests(list(records), train, validate, least_periodic)


def aux_channels(records: list) -> tuple[str, ...]:
    """Force channels other than the device force, present in every record (measured inputs)."""
    sets = [{n for n, c in r.channels.items() if c.quantity == "force" and n != r.force_channel}
            for r in records]
    return tuple(sorted(set.intersection(*sets))) if sets else ()


def _mean(d: dict | None) -> float | None:
    return float(np.mean(list(d.values()))) if d else None


def _fit_json(fit: Fit, scales: DataScales) -> dict[str, Any]:
    return {"base": fit.model.base.as_dict(scales, fit.params),
            "effects": [e.as_dict(scales, fit.params) for e in fit.model.effects]}


@dataclass(frozen=True)
class BaselineResult:
    """One baseline: its fit (cross-validated) and its validation."""

    fit: Fit
    validate_errors: dict[str, float]
    validate_errors_unloaded: dict[str, float]
    validate_states: dict[str, dict[str, float]]
    train_errors: dict[str, float]

    def as_dict(self, scales: DataScales) -> dict[str, Any]:
        f = self.fit
        return {"model": f.model.label(), **_fit_json(f, scales), "error": _mean(self.train_errors),
                "cv_error": f.cv_error, "cv_errors": f.cv_errors, "cv_initial_state": f.cv_states,
                "heldout_error": _mean(self.validate_errors), "heldout_errors": self.validate_errors,
                "heldout_error_unloaded_start": _mean(self.validate_errors_unloaded),
                "initial_state": self.validate_states, "parameters": f.params}


@dataclass(frozen=True)
class DeviceDiagnosis:
    """Everything :func:`diagnose_device_dataset` found.

    Attributes
    ----------
    folder : str
    train, validate : tuple of str
    diagnosis : Diagnosis
        The rounds' result (final model, candidate records, errors).
    baselines : tuple of BaselineResult
    measured_input_model : dict or None
        The final model plus the measured auxiliary channels (reported apart), if asked for.
    aux_correlation : dict
        Correlation of the base and of the final residual with each measured input.
    pointer : Pointer
        Where the final residual sits (phase, band, state features), record by record.
    wall_time_s : float
    """

    folder: str
    train: tuple[str, ...]
    validate: tuple[str, ...]
    diagnosis: Diagnosis
    baselines: tuple[BaselineResult, ...]
    measured_input_model: dict | None
    aux_correlation: dict
    pointer: Pointer
    wall_time_s: float
    train_cases: tuple[DeviceCase, ...] = field(default=(), repr=False, compare=False)
    validate_cases: tuple[DeviceCase, ...] = field(default=(), repr=False, compare=False)

    def beats_baselines(self) -> dict[str, bool]:
        """Per validation record: does the final model beat every baseline on it?"""
        final = self.diagnosis.validate_errors.get(self.diagnosis.final.model.label(), {})
        return {r: all(e < b.validate_errors[r] for b in self.baselines) for r, e in final.items()}

    def correlated_inputs(self) -> list[str]:
        """Sentences naming the measured inputs the base residual correlates with (|ρ| ≥ 0.3)."""
        out = []
        for name, rho in self.aux_correlation.get("base", {}).items():
            if abs(rho) >= CORRELATION_NOTE:
                after = self.aux_correlation.get("final", {}).get(name)
                out.append(f"the base residual correlates with measured input {name!r} (rho = {rho:+.2f}"
                           + (f"; final residual {after:+.2f})" if after is not None else ")")
                           + ": a model that uses it reads the force it should predict; reported apart")
        return out

    def as_dict(self) -> dict[str, Any]:
        d = self.diagnosis
        f = d.final
        label = f.model.label()
        by_name = {e.name: e for e in DEVICE_EFFECTS}
        cands = []
        for c in d.candidates:
            e = by_name.get(c.name)
            row = c.as_dict()
            if e is not None:
                row["description"] = e.description
                row["parameters"] = e.as_dict(d.scales, c.parameters)["parameters"] if c.parameters else {}
            row["probe_score_valid"] = c.status != "optimiser failure"
            cands.append(row)
        return {
            "folder": self.folder,
            "train": list(self.train),
            "validate": list(self.validate),
            "model": label,
            **_fit_json(f, d.scales),
            "error_before": d.error_before,
            "error_after": d.error_after,
            "cv_error_before": d.cv_error_before,
            "cv_error_after": d.cv_error_after,
            "cv_errors": f.cv_errors,
            "heldout_error_before": d.heldout_error_before,
            "heldout_error_after": d.heldout_error_after,
            "heldout_error_after_unloaded_start": _mean(d.validate_errors_unloaded.get(label)),
            "heldout_error_after_excluding_state_window": _mean(d.validate_errors_after_window.get(label)),
            "model_selection": "leave-one-record-out cross-validation over the training records: each left out in "
                               "turn, the model refitted on the others (Levenberg-Marquardt from the full fit), "
                               "scored on the left-out record; a candidate is accepted when this error falls by "
                               "max(0.2 pp, 3 %) and the BIC falls",
            "initial_state": {
                "method": f"initial state (element core: slider position p0_m; Bouc-Wen/LuGre/Dahl: z0; behind a "
                          f"backlash: engagement coordinate s0 in [-2, 2]) fitted by grid search on the first "
                          f"{STATE_WINDOW_FRACTION:.0%} of each scored record, device parameters fixed; "
                          "'unloaded_start' starts at the unloaded state",
                "estimated": d.validate_states.get(label, {}),
                "cv_estimated": f.cv_states,
            },
            "candidates": cands,
            "ambiguities": [a.as_dict() for a in d.ambiguities],
            "findings": [x.as_dict() for x in d.findings],
            "train_errors": d.train_errors,
            "validate_errors": d.validate_errors,
            "baselines": [b.as_dict(d.scales) for b in self.baselines],
            "beats_every_baseline": self.beats_baselines(),
            "unexplained": self.pointer.as_dict(),
            "aux_correlation": self.aux_correlation,
            "correlated_inputs": self.correlated_inputs(),
            **({"measured_input_model": self.measured_input_model} if self.measured_input_model else {}),
            "wall_time_s": self.wall_time_s,
        }


def _baselines(d, train: Sequence[DeviceCase], validate: Sequence[DeviceCase], scales: DataScales, *, seed: int,
               max_evaluations: int, runs: int, say: Callable[[str], None]) -> tuple[BaselineResult, ...]:
    """The one-state baselines; plain Coulomb is the diagnosis ``d``'s own base model (the same fit
    with the same seed and budget, cross-validated and validated there already)."""
    by_name = {e.name: e for e in DEVICE_EFFECTS}
    out = []
    for names in BASELINES:
        if not names:
            label = d.base.model.label()
            out.append(BaselineResult(d.base, d.validate_errors.get(label, {}), d.validate_errors_unloaded.get(label, {}),
                                      d.validate_states.get(label, {}), d.train_errors[label]))
            continue
        model = DeviceModel(tuple(by_name[n] for n in names)).for_scales(scales)
        say(f"baseline {model.label()}")
        fit = fit_device_model(model, train, scales, seed=seed, runs=runs, max_evaluations=max_evaluations)
        fit = loo_cv(fit, train, scales)
        val = validate_fit(fit, validate, scales)
        out.append(BaselineResult(fit, val.errors, val.errors_unloaded, val.states,
                                  case_errors(fit.model, fit.params, train)))
    return tuple(out)


def _progress(enabled: bool | None):
    import sys

    from tqdm.auto import tqdm

    if enabled is None:
        enabled = sys.stderr.isatty()
    bar = tqdm(total=None, unit="step", desc="diagnose", disable=not enabled, leave=False, file=sys.stderr)

    def say(text: str) -> None:
        bar.set_postfix_str(text, refresh=False)
        bar.update(1)

    return bar, say


def diagnose_device_dataset(folder, train: Sequence[str] | None = None, validate: Sequence[str] | None = None,
                            seed: int = 1, progress: bool | Callable[[str], None] | None = None, *,
                            measured_inputs: bool = False, max_evaluations: int = 1500, runs: int = 1
                            ) -> DeviceDiagnosis:
    """Diagnose the device tests of ``folder`` (module notes).

    Parameters
    ----------
    folder : path
        Dataset folder of ``"kind": "device"`` tests.
    train, validate : sequence of test ids, optional
        Default: validate the least periodic stroke, train on the others.
    seed : int
        CMA-ES seed.
    progress : bool, callable or None
        A callable receives one line per step; True/None: a tqdm bar on stderr (None: only on a
        terminal); False: silent.
    measured_inputs : bool
        Also fit the final model plus the measured auxiliary channels (reported apart).
    max_evaluations, runs :
        CMA-ES budget per fit (evaluations per run) and IPOP runs.
    """
    t0 = time.perf_counter()
    found = device_sidecars(Path(folder))
    kinds = {k for _, k in found.values()}
    if kinds != {"device"}:
        said = ", ".join(sorted("none given" if k is None else repr(k) for k in kinds))
        raise ConfigError(f"{folder}: not a dataset hbis diagnose reads: the kind of its sidecars is {said}, "
                          f"where release tests say 'release' and device tests 'device' (shared/DATA_FORMAT.md)")
    records = {i: load_device_test(p) for i, (p, _) in found.items()}
    tr_ids, va_ids = split_tests(records, None if train is None else list(train),
                                 None if validate is None else list(validate))
    aux = aux_channels([records[i] for i in tr_ids + va_ids])
    tr = [device_case(records[i], aux) for i in tr_ids]
    va = [device_case(records[i], aux) for i in va_ids]
    bar = None
    if callable(progress):
        say = progress
    else:
        bar, say = _progress(progress)
    try:
        d = diagnose_device(tr, va, seed=seed, max_evaluations=max_evaluations, runs=runs, progress=say)
        base_rows = _baselines(d, tr, va, d.scales, seed=seed, max_evaluations=max_evaluations, runs=runs, say=say)
        measured = None
        if measured_inputs and aux:
            say("measured-input model")
            model = d.final.model.with_effect(measured_input_effect(aux))
            mfit = fit_device_model(model, tr, d.scales, start=d.final.params, seed=seed, runs=runs,
                                    max_evaluations=max_evaluations)
            val = validate_fit(mfit, va, d.scales)
            measured = {"model": model.label(), "uses_measured_inputs": list(aux),
                        "error": _mean(case_errors(mfit.model, mfit.params, tr)),
                        "heldout_error": _mean(val.errors), "initial_state": val.states, "parameters": mfit.params}
        say("pointer")
        aux_corr = {}
        for label, f in (("base", d.base), ("final", d.final)):
            r = np.concatenate([c.force - f.model.simulate({n: np.array([v]) for n, v in f.params.items()},
                                                           c.inp)[0] for c in tr])
            chans = {a: np.concatenate([c.inp.aux[a] for c in tr]) for a in aux}
            aux_corr[label] = aux_correlation(r, chans)
        f = d.final
        states = d.validate_states.get(f.model.label(), {})
        rows = []
        for c in tr + va:
            st = states.get(c.name) if c in va else (f.cv_states or {}).get(c.name)
            x = {n: np.array([v]) for n, v in {**f.params, **(st or {})}.items()}
            rows.append((c.name, c.inp.u, c.inp.dt, c.force, f.model.simulate(x, c.inp)[0]))
        pt = pointer(rows, (f.params["F_pos_kN"], f.params["F_neg_kN"]), tr_ids)
    finally:
        if bar is not None:
            bar.close()
    return DeviceDiagnosis(str(folder), tuple(tr_ids), tuple(va_ids), d, base_rows, measured, aux_corr, pt,
                           time.perf_counter() - t0, tuple(tr), tuple(va))
