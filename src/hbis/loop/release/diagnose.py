"""The loop on release tests: residual → candidate effect → augmented model → error before/after.

Model. Each test has its own isolation (stage-1 ratios k0/m, k1/m, Q/m, μN/m, ζ with the mass
from the push force; the rubber depends on the amplitude), all tests share the superstructure
(stage 2, scale λ from the synthesis) and the effects' parameters. Every model is refitted on the
compared channels (:func:`hbis.loop.release.residuals.compared_channels`) by warm-started
CMA-ES on Σ_tests Σ_channels SSE_c/Σ measured_c² (the NRMSE of every channel squared), the
effects' parameters and each training test's ratios together.

Held-out error. For each validation test the isolation ratios are refitted with the effects'
parameters kept from training; the error is the mean channel NRMSE [%], averaged over the tests.

Two "before" errors are reported. ``identified`` is the model the loop is handed — stage 1 on
each test, stage 2 and the synthesis λ, nothing refitted — the error a user sees before the loop.
``heldout_error_before`` is the base model refitted exactly as every augmented model is (all
compared channels, warm-started CMA-ES): the like-for-like comparison the acceptance of an
effect rests on, so that no effect is credited with what a refit of the base model does alone.

Rounds (:func:`diagnose_release_data`):

1. *Probe* every candidate on the training tests: two short refits (a large and a small step of
   the isolation ratios) for model effects, a 1-D scan of the current model's channels for
   sensor effects. Score = fraction of the training SSE it
   removes. The isolation-force residual is regressed on the effects' force features too
   (``feature_r2``, partial R² over the base regressors u, v, sign v): a diagnostic, not the rank.
2. The ``top_k`` best-scoring candidates above ``min_score`` are refitted in full and evaluated
   on the held-out tests. A candidate is *accepted* when the held-out error falls by at least
   ``max(min_drop_pp, min_drop_rel · before)`` and the BIC of the training fit falls (Gaussian
   channel residuals counted with their effective sample numbers). Of the accepted, the one with
   the lowest held-out error is added, refitted once more with small steps (``polish``), and its
   held-out error recomputed.
3. Repeat until no candidate is accepted or ``max_rounds`` is reached.

Finally the isolation-force residual of the final model is regressed sparsely (STLSQ) on generic
state features, pointing at structure no candidate explains, and the per-test rubber stiffness
is regressed on the push amplitude.
"""

from __future__ import annotations

import dataclasses
import math
import time as _time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hbis.engine import Release
from hbis.errors import ConfigError, ModelError
from hbis.identify.cmaes import ParameterSpace, minimize
from hbis.identify.datasets import IsolationData, isolation_data, load_processed
from hbis.identify.stage1 import IsolationParameters, identify_isolation
from hbis.identify.pipeline import identify_building
from hbis.identify.stage2 import ModalSuperstructure
from hbis.identify.synthesis import full_building
from hbis.loop.diagnose import SparseStructure, effective_samples, sparse_structure
from hbis.loop.release.effects import (
    AppliedEffect,
    ReleaseEffect,
    augmented_building,
    release_library,
    simulate_channels,
    superstructure_scale,
)
from hbis.loop.release.residuals import (
    IsolationForceResidual,
    compared_channels,
    isolation_force_residual,
    measured_channels,
    nrmse_pct,
    state_features,
)

__all__ = [
    "BaseModel",
    "ModelFit",
    "CandidateRecord",
    "Diagnosis",
    "fit_model",
    "heldout_errors",
    "diagnose_release_data",
    "identify_base",
    "default_split",
    "diagnose_release",
]

RATIOS = ("k0_m", "k1_m", "Q_m", "muN_m", "zeta")
_WALL = 1e3


@dataclass(frozen=True)
class BaseModel:
    """What every candidate shares: the superstructure, its scale and the device counts.

    Attributes
    ----------
    superstructure : ModalSuperstructure
    lam : float
        Superstructure mass scale λ.
    n_bearings : int
    ramp_s : float
        Release ramp of the tests [s].
    """

    superstructure: ModalSuperstructure
    lam: float
    n_bearings: int = 16
    ramp_s: float = 0.02

    def building(self, iso: IsolationParameters, effects: Sequence[AppliedEffect] = ()):
        """The augmented full building of one test."""
        return augmented_building(full_building(iso, self.superstructure, self.lam, self.n_bearings), effects)

    def scaled(self, iso: IsolationParameters, effects: Sequence[AppliedEffect], data: IsolationData
               ) -> IsolationParameters:
        """``iso`` with the mass that makes the model's push force at release equal the measured
        one (the model's own friction held by the push, :meth:`hbis.engine.Release.mass_scale`;
        every isolation force scales with m at fixed ratios)."""
        scale = Release(data.u0, self.ramp_s).mass_scale(self.building(iso, effects), data.push_force_kN)
        return dataclasses.replace(iso, m=iso.m * scale)


@dataclass(frozen=True)
class ModelFit:
    """A model (base + effects) fitted to training tests.

    Attributes
    ----------
    effects : tuple of AppliedEffect
    isolation : dict
        Test id → IsolationParameters of each training test.
    errors : dict
        Test id → channel → NRMSE [%].
    sse : dict
        Channel → Σ_tests normalised SSE.
    evaluations : int
    """

    effects: tuple[AppliedEffect, ...]
    isolation: dict[str, IsolationParameters]
    errors: dict[str, dict[str, float]]
    sse: dict[str, float]
    evaluations: int

    @property
    def error(self) -> float:
        """Mean channel NRMSE over the tests [%]."""
        return float(np.mean([np.mean(list(e.values())) for e in self.errors.values()]))

    @property
    def n_parameters(self) -> int:
        return sum(len(a.effect.parameters) for a in self.effects) + len(RATIOS) * len(self.isolation)

    def label(self) -> str:
        return "base" + "".join(f" + {a.effect.name}" for a in self.effects if a.effect.name != "superstructure_scale")


def _with(iso: IsolationParameters, ratios: Sequence[float]) -> IsolationParameters:
    return IsolationParameters(*map(float, ratios), m=iso.m, N=iso.N)


def _channels(base: BaseModel, data: IsolationData, isos: Sequence[IsolationParameters],
              effects: Sequence[Sequence[AppliedEffect]]) -> dict[str, np.ndarray]:
    """Compared channels of candidates (n_candidates, n_samples), sensor effects applied; NaN rows
    for candidates that make no building (e.g. the floors heavier than the mass the push force gives)."""
    buildings = []
    for i, e in zip(isos, effects):
        try:
            buildings.append(base.building(base.scaled(i, e, data), e))
        except (ConfigError, ModelError):
            buildings.append(None)
    ok = [k for k, b in enumerate(buildings) if b is not None]
    n = data.disp.shape[1]
    levels = compared_channels(data)
    ch = {k: np.full((len(buildings), n), np.nan) for k in levels}
    if ok:
        sim = simulate_channels([buildings[k] for k in ok], data.u0, data.dt, n, levels, base.ramp_s)
        for k in ch:
            ch[k][ok] = sim[k]
    for row, eff in enumerate(effects):
        for a in eff:
            if a.effect.sense is not None:
                one = a.effect.sense({k: v[row:row + 1] for k, v in ch.items()}, a.values, data.dt)
                for k in ch:
                    ch[k][row] = one[k][0]
    return ch


def _normalised_sse(measured: Mapping[str, np.ndarray], model: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    out = {}
    for k, m in measured.items():
        e = np.sum((model[k] - m) ** 2, axis=-1) / np.sum(m**2)
        out[k] = np.where(np.isfinite(e), e, _WALL)
    return out


@dataclass(frozen=True)
class _Layout:
    """Column layout of a refit: the effects' parameters, then each test's ratios."""

    effects: tuple[ReleaseEffect, ...]
    tests: tuple[str, ...]

    @property
    def names(self) -> tuple[str, ...]:
        eff = tuple(f"{e.name}.{p.name}" for e in self.effects for p in e.parameters)
        return eff + tuple(f"{t}.{r}" for t in self.tests for r in RATIOS)

    def split(self, x: np.ndarray) -> tuple[list[AppliedEffect], dict[str, np.ndarray]]:
        applied, j = [], 0
        for e in self.effects:
            applied.append(AppliedEffect(e, {p.name: float(x[j + i]) for i, p in enumerate(e.parameters)}))
            j += len(e.parameters)
        return applied, {t: x[j + 5 * i:j + 5 * i + 5] for i, t in enumerate(self.tests)}


def _ratio_bounds(r: Sequence[float]) -> tuple[list[float], list[float], list[float]]:
    """Search box around ratios: stiffnesses ×/÷ 2, friction ×/÷ 3, ζ in [0, max(0.1, 2ζ)]."""
    x = [max(float(v), 1e-9) for v in r[:4]] + [float(r[4])]
    lo = [x[0] / 2, x[1] / 2, x[2] / 2, x[3] / 3, 0.0]
    hi = [x[0] * 2, x[1] * 2, x[2] * 2, x[3] * 3, max(0.1, 2 * x[4])]
    x[4] = min(max(x[4], 0.0), hi[4])
    return x, lo, hi


def _space(layout: _Layout, start_eff: Sequence[AppliedEffect], start_iso: Mapping[str, Sequence[float]],
           sigma0: float, sigma0_effects: float) -> ParameterSpace:
    x0, lo, hi, logs, sig = [], [], [], [], []
    for e, a in zip(layout.effects, start_eff):
        for p in e.parameters:
            x0.append(min(max(a.values[p.name], p.lower), p.upper))
            lo.append(p.lower)
            hi.append(p.upper)
            logs.append(p.log)
            sig.append(sigma0_effects)
    for t in layout.tests:
        x, l, h = _ratio_bounds(start_iso[t])
        x0 += x
        lo += l
        hi += h
        logs += [True, True, True, True, False]
        sig += [sigma0] * 5
    return ParameterSpace(layout.names, tuple(x0), tuple(lo), tuple(hi), sigma0=tuple(sig), log_scale=tuple(logs))


def fit_model(base: BaseModel, train: Sequence[IsolationData], effects: Sequence[AppliedEffect],
              start: Mapping[str, IsolationParameters], *, max_evaluations: int = 1200, sigma0: float = 0.1,
              sigma0_effects: float = 0.3, seed: int = 1) -> ModelFit:
    """Refit a model's effect parameters and every training test's ratios (warm start).

    Parameters
    ----------
    base : BaseModel
    train : sequence of IsolationData
    effects : sequence of AppliedEffect
        The effects and their start values.
    start : mapping
        Test id → start IsolationParameters (its mass is kept).
    max_evaluations : int
        CMA-ES budget (one run); 0 evaluates the start point only.
    sigma0, sigma0_effects : float
        Initial CMA-ES steps (fractions of the box) of the ratios (warm: small) and of the
        effects' parameters (new ones start from a guess: large).
    """
    layout = _Layout(tuple(a.effect for a in effects), tuple(d.test_id for d in train))
    meas = {d.test_id: measured_channels(d) for d in train}

    def evaluate(X: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(X)
        parts = [layout.split(x) for x in X]
        f = np.zeros(X.shape[0])
        for d in train:
            rat = [p[1][d.test_id] for p in parts]
            ok = np.array([r[0] > r[1] for r in rat])
            f[~ok] = _WALL
            if ok.any():
                idx = np.flatnonzero(ok)
                ch = _channels(base, d, [_with(start[d.test_id], rat[i]) for i in idx], [parts[i][0] for i in idx])
                f[idx] += sum(_normalised_sse(meas[d.test_id], ch).values())
        return f

    space = _space(layout, effects, {t: start[t].ratios for t in layout.tests}, sigma0, sigma0_effects)
    if max_evaluations > 0 and len(space.names):
        res = minimize(evaluate, space, runs=1, seed=seed, options={"maxfevals": max_evaluations},
                       scheduler=None, progress=False)
        x, n_eval = np.asarray(res.best_x), sum(r.evaluations for r in res.runs)
        x0 = np.asarray(space.x0)
        if evaluate(x0[None])[0] < evaluate(x[None])[0]:
            x = x0
    else:
        x, n_eval = np.asarray(space.x0), 1
    applied, rat = layout.split(x)
    by_id = {d.test_id: d for d in train}
    isolation = {t: base.scaled(_with(start[t], rat[t]), applied, by_id[t]) for t in layout.tests}
    errors, sse = {}, {}
    for d in train:
        ch = _channels(base, d, [isolation[d.test_id]], [applied])
        errors[d.test_id] = {k: float(nrmse_pct(m, ch[k][0])) for k, m in meas[d.test_id].items()}
        for k, v in _normalised_sse(meas[d.test_id], ch).items():
            sse[k] = sse.get(k, 0.0) + float(v[0])
    return ModelFit(tuple(applied), isolation, errors, sse, n_eval)


def heldout_errors(base: BaseModel, fit: ModelFit, validate: Sequence[IsolationData],
                   start: Mapping[str, IsolationParameters], *, max_evaluations: int = 600,
                   seed: int = 1) -> tuple[dict[str, dict[str, float]], dict[str, IsolationParameters]]:
    """Channel NRMSE [%] of each validation test with its own isolation refitted and the
    effects' parameters of ``fit`` kept; also the refitted isolation of each test."""
    frozen = tuple(AppliedEffect(_frozen(a), {}) for a in fit.effects)
    errors, isos = {}, {}
    for d in validate:
        single = fit_model(base, [d], frozen, {d.test_id: start[d.test_id]}, max_evaluations=max_evaluations,
                           seed=seed)
        errors[d.test_id] = single.errors[d.test_id]
        isos[d.test_id] = single.isolation[d.test_id]
    return errors, isos


def _frozen(a: AppliedEffect) -> ReleaseEffect:
    """The effect with its parameters fixed at the applied values (no search parameters)."""
    values = dict(a.values)
    e = a.effect
    aug = None if e.augment is None else (lambda b, _v, f=e.augment: f(b, values))
    sense = None if e.sense is None else (lambda ch, _v, dt, f=e.sense: f(ch, values, dt))
    return ReleaseEffect(e.name, e.family, e.description, (), augment=aug, sense=sense)


def _transfer(fit: ModelFit, base_fit: ModelFit, start: IsolationParameters) -> IsolationParameters:
    """Start ratios of a held-out test under ``fit``: its base ratios times the mean change the
    effects caused on the training tests."""
    ratio = np.mean([np.asarray(fit.isolation[t].ratios) / np.where(np.asarray(base_fit.isolation[t].ratios) > 0,
                                                                   base_fit.isolation[t].ratios, 1.0)
                     for t in fit.isolation], axis=0)
    r = np.asarray(start.ratios) * np.where(np.asarray(start.ratios) > 0, ratio, 1.0)
    if not r[0] > r[1]:
        r = np.asarray(start.ratios)
    return _with(start, r)


@dataclass(frozen=True)
class CandidateRecord:
    """What the loop did with one candidate in one round.

    Attributes
    ----------
    name : str
    round : int
    score : float
        Fraction of the training SSE the probe removed.
    feature_r2 : float or None
        Partial R² of the effect's force feature on the isolation-force residual.
    decision : str
        ``"accepted"``, ``"rejected: ..."`` or ``"not refitted (score ...)"``.
    error : float or None
        Training error of the full refit [%].
    heldout_error : float or None
        Held-out error of the full refit [%].
    delta_bic : float or None
    parameters : dict
    """

    name: str
    round: int
    score: float
    feature_r2: float | None
    decision: str
    error: float | None = None
    heldout_error: float | None = None
    delta_bic: float | None = None
    parameters: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Diagnosis:
    """Result of :func:`diagnose_release_data` (errors are mean channel NRMSE in %).

    Attributes
    ----------
    base, final : ModelFit
    candidates : tuple of CandidateRecord
    error_before, error_after : float
        Training error of the base and final model.
    heldout_error_before, heldout_error_after : float or None
    heldout_before, heldout_after : dict
        Validation test → channel → NRMSE [%].
    heldout_isolation : dict
        Validation test → IsolationParameters under the final model.
    identified : dict
        Test → channel → NRMSE [%] of the identified model the loop starts from (stage 1, stage 2
        and the synthesis λ, nothing refitted), training and validation tests.
    force_residual_before, force_residual_after : dict
        Training test → IsolationForceResidual.
    sparse : SparseStructure
        STLSQ of the final force residual on generic state features.
    amplitude : dict
        ``{"u0_m": [...], "k0_m": [...], "slope_log_k0_log_u0": float or None}`` over all tests.
    wall_time_s : float
    """

    base: ModelFit
    final: ModelFit
    candidates: tuple[CandidateRecord, ...]
    error_before: float
    error_after: float
    heldout_error_before: float | None
    heldout_error_after: float | None
    heldout_before: dict[str, dict[str, float]]
    heldout_after: dict[str, dict[str, float]]
    heldout_isolation: dict[str, IsolationParameters]
    identified: dict[str, dict[str, float]]
    force_residual_before: dict[str, IsolationForceResidual]
    force_residual_after: dict[str, IsolationForceResidual]
    sparse: SparseStructure
    amplitude: dict
    wall_time_s: float

    @property
    def heldout_identified_error(self) -> float | None:
        """Mean held-out error of the identified model, before the loop [%]."""
        return _mean_error({t: e for t, e in self.identified.items() if t in self.heldout_before})

    @property
    def effects(self) -> tuple[AppliedEffect, ...]:
        """The effects the loop added (the base model's own refinement excluded)."""
        return self.final.effects[len(self.base.effects):]

    def as_dict(self) -> dict:
        """The JSON object of issue 5 (``effects``, ``error_*``, ``candidates``) plus details."""
        return {
            "model": self.final.label(),
            "base_refinement": [a.as_dict() for a in self.base.effects],
            "effects": [a.as_dict() for a in self.effects],
            "error_before": self.error_before,
            "error_after": self.error_after,
            "heldout_error_before": self.heldout_error_before,
            "heldout_error_after": self.heldout_error_after,
            "heldout_identified_error": self.heldout_identified_error,
            "identified_errors": self.identified,
            "candidates": [{"name": c.name, "round": c.round, "score": c.score, "feature_r2": c.feature_r2,
                            "decision": c.decision, "error": c.error, "heldout_error": c.heldout_error,
                            "delta_bic": c.delta_bic, "parameters": c.parameters} for c in self.candidates],
            "train_errors": {"before": self.base.errors, "after": self.final.errors},
            "heldout_errors": {"before": self.heldout_before, "after": self.heldout_after},
            "isolation": {t: dict(zip(RATIOS, p.ratios)) | {"m": p.m, "mu": p.muN_m * p.m / p.N}
                          for t, p in {**self.final.isolation, **self.heldout_isolation}.items()},
            "isolation_units": {"k0_m": "1/s2", "k1_m": "1/s2", "Q_m": "m/s2", "muN_m": "m/s2", "zeta": "-",
                                "m": "t (from the push force)", "mu": "- (mu_max with velocity friction)"},
            "unexplained_structure": {"terms": self.sparse.terms, "explained": self.sparse.explained},
            "amplitude_dependence": self.amplitude,
            "error_unit": "NRMSE % = RMS(model - measured)/RMS(measured), mean over channels "
                          "(u_b, v_b and the absolute acceleration of every level)",
            "wall_time_s": self.wall_time_s,
        }


def _mean_error(errors: Mapping[str, Mapping[str, float]]) -> float | None:
    if not errors:
        return None
    return float(np.mean([np.mean(list(e.values())) for e in errors.values()]))


def _delta_bic(old: ModelFit, new: ModelFit, n_eff: Mapping[str, float]) -> float:
    """BIC(new) − BIC(old) with Gaussian channel residuals of n_eff,c independent samples each."""
    ll = sum(n_eff[c] * math.log(max(new.sse[c], 1e-300) / max(old.sse[c], 1e-300)) for c in old.sse)
    return float(ll + (new.n_parameters - old.n_parameters) * math.log(sum(n_eff.values())))


def _feature_r2(effect: ReleaseEffect, force: Sequence[IsolationForceResidual]) -> float | None:
    """Largest partial R² of the effect's force feature over the base regressors u, v, sign v,
    scanning its parameters on a 5-point grid each (moving samples of all training tests)."""
    if effect.feature is None:
        return None
    u = np.concatenate([f.u[f.moving] for f in force])
    v = np.concatenate([f.v[f.moving] for f in force])
    r = np.concatenate([f.residual[f.moving] for f in force])
    B = np.column_stack([u, v, np.sign(v), np.ones_like(u)])
    rb = r - B @ np.linalg.lstsq(B, r, rcond=None)[0]
    if not rb @ rb > 0:
        return 0.0
    grids = [np.geomspace(p.lower, p.upper, 5) if p.log else np.linspace(p.lower, p.upper, 5)
             for p in effect.parameters]
    best = 0.0
    for point in np.array(np.meshgrid(*grids, indexing="ij")).reshape(len(grids), -1).T:
        phi = effect.feature(u, v, dict(zip(effect.names, point)))
        phi = phi - B @ np.linalg.lstsq(B, phi, rcond=None)[0]
        if phi @ phi > 0:
            best = max(best, float((phi @ rb) ** 2 / (phi @ phi) / (rb @ rb)))
    return best


def _probe_sensor(base: BaseModel, fit: ModelFit, train: Sequence[IsolationData], effect: ReleaseEffect,
                  n: int = 41) -> tuple[float, dict[str, float]]:
    """Best training SSE over a scan of a one-parameter sensor effect on the current model."""
    p = effect.parameters[0]
    grid = np.linspace(p.lower, p.upper, n)
    total = np.zeros(n)
    for d in train:
        ch = _channels(base, d, [fit.isolation[d.test_id]], [fit.effects])
        tiled = {k: np.repeat(v, n, axis=0) for k, v in ch.items()}
        for i, g in enumerate(grid):
            one = effect.sense({k: v[i:i + 1] for k, v in tiled.items()}, {p.name: g}, d.dt)
            for k in tiled:
                tiled[k][i] = one[k][0]
        total += sum(_normalised_sse(measured_channels(d), tiled).values())
    i = int(np.argmin(total))
    return float(total[i]), {p.name: float(grid[i])}


def _force_residuals(base: BaseModel, fit: ModelFit, data: Sequence[IsolationData]) -> dict[str, IsolationForceResidual]:
    return {d.test_id: isolation_force_residual(d, base.building(fit.isolation[d.test_id], fit.effects))
            for d in data}


def diagnose_release_data(
    base: BaseModel,
    train: Sequence[IsolationData],
    validate: Sequence[IsolationData] = (),
    start: Mapping[str, IsolationParameters] | None = None,
    *,
    library: Sequence[ReleaseEffect] | None = None,
    top_k: int = 2,
    min_score: float = 0.02,
    min_drop_pp: float = 0.2,
    min_drop_rel: float = 0.03,
    max_rounds: int = 3,
    probe_evaluations: int = 500,
    fit_evaluations: int = 1200,
    heldout_evaluations: int = 600,
    polish_evaluations: int = 3000,
    warm_sigma0: float = 0.1,
    seed: int = 1,
) -> Diagnosis:
    """Run the loop (module notes) on processed release tests.

    Parameters
    ----------
    base : BaseModel
    train, validate : sequence of IsolationData
        Training and held-out tests (validation may be empty: then the BIC alone decides).
    start : mapping
        Test id → stage-1 IsolationParameters (with mass) of every test.
    library : sequence of ReleaseEffect, optional
        Candidates; default :func:`release_library` of the compared channels.
    top_k, min_score, min_drop_pp, min_drop_rel, max_rounds
        Decision settings (module notes).
    probe_evaluations, fit_evaluations, heldout_evaluations, polish_evaluations : int
        CMA-ES budgets of a probe, a full refit, a held-out isolation refit, and the final refit
        of an accepted model (small steps; its held-out error is then recomputed). Measured on the
        vfriction twin: after 1200 evaluations v_ref = 0.019 m/s, μ_max = 0.0132; a 3000-evaluation
        polish gives 0.0243 m/s and 0.0147 from two different step sizes alike (truth 0.03, 0.016).
    warm_sigma0 : float
        Initial step of the ratios in probes and refits (fraction of their box). A model effect is
        probed twice, with ``warm_sigma0`` and ``0.3 · warm_sigma0``, and refitted with the step of
        the better probe. Measured: with 0.03 alone velocity friction is lost (v_ref → 0.006 or
        0.29 m/s); with 0.1 alone an appendage is (the ratios jump out of its narrow valley);
        0.03 finds the appendage's 2.5 Hz in 500 evaluations.

    Returns
    -------
    Diagnosis
    """
    t0 = _time.perf_counter()
    if not train:
        raise ConfigError("diagnosis: no training test")
    start = dict(start or {})
    missing = [d.test_id for d in (*train, *validate) if d.test_id not in start]
    if missing:
        raise ConfigError(f"diagnosis: no stage-1 start for test(s) {missing}")
    library = tuple(library if library is not None else release_library(tuple(compared_channels(train[0]))))
    neutral = (AppliedEffect(superstructure_scale(), {"scale": 1.0}),)
    identified = {d.test_id: fit_model(base, [d], neutral, start, max_evaluations=0).errors[d.test_id]
                  for d in (*train, *validate)}
    base_fit = fit_model(base, train, neutral, start, max_evaluations=fit_evaluations, seed=seed)
    n_eff = {}
    for d in train:
        ch = _channels(base, d, [base_fit.isolation[d.test_id]], [base_fit.effects])
        for k, m in measured_channels(d).items():
            n_eff[k] = n_eff.get(k, 0.0) + effective_samples(ch[k][0] - m)
    held_start = {d.test_id: start[d.test_id] for d in validate}
    held_base, held_iso_base = heldout_errors(base, base_fit, validate, held_start,
                                              max_evaluations=heldout_evaluations, seed=seed)
    current, held_current, held_iso = base_fit, held_base, held_iso_base
    records: list[CandidateRecord] = []
    used: set[str] = set()
    for rnd in range(1, max_rounds + 1):
        force = list(_force_residuals(base, current, train).values())
        total = sum(current.sse.values())
        probes = []
        for e in library:
            if e.name in used:
                continue
            if e.sense is not None:
                sse, values = _probe_sensor(base, current, train, e)
                probe, sigma = None, warm_sigma0
            else:
                sigma, probe = min(((sg, fit_model(base, train, current.effects + (AppliedEffect(e, e.start()),),
                                                   current.isolation, max_evaluations=probe_evaluations, sigma0=sg,
                                                   seed=seed))
                                    for sg in (warm_sigma0, 0.3 * warm_sigma0)), key=lambda p: sum(p[1].sse.values()))
                sse, values = sum(probe.sse.values()), dict(probe.effects[-1].values)
            probes.append((1 - sse / total, e, values, probe, _feature_r2(e, force), sigma))
        probes.sort(key=lambda p: -p[0])
        accepted = []
        for rank, (score, e, values, probe, fr2, sigma) in enumerate(probes):
            if rank >= top_k or score < min_score:
                records.append(CandidateRecord(e.name, rnd, score, fr2, f"not refitted (score {score:.3f})",
                                               parameters=values))
                continue
            warm = probe.isolation if probe is not None else current.isolation
            cand = fit_model(base, train, current.effects + (AppliedEffect(e, values),), warm,
                             max_evaluations=fit_evaluations, sigma0=sigma, seed=seed)
            dbic = _delta_bic(current, cand, n_eff)
            params = dict(cand.effects[-1].values)
            if validate:
                hs = {t: _transfer(cand, base_fit, s) for t, s in held_start.items()}
                h, hi = heldout_errors(base, cand, validate, hs, max_evaluations=heldout_evaluations, seed=seed)
                before, after = _mean_error(held_current), _mean_error(h)
                need = max(min_drop_pp, min_drop_rel * before)
                ok = before - after >= need and dbic < 0
                why = (f"held-out {before:.2f} → {after:.2f} % (needs a drop of {need:.2f}), ΔBIC {dbic:.1f}")
            else:
                h, hi, after, ok = {}, {}, None, dbic < 0
                why = f"ΔBIC {dbic:.1f} (no held-out test)"
            records.append(CandidateRecord(e.name, rnd, score, fr2, ("accepted: " if ok else "rejected: ") + why,
                                           cand.error, after, dbic, params))
            if ok:
                accepted.append((after if after is not None else dbic, cand, h, hi, e.name, len(records) - 1))
        if not accepted:
            break
        _, chosen, _, _, name, _ = min(accepted, key=lambda a: a[0])
        used.add(name)
        current = fit_model(base, train, chosen.effects, chosen.isolation, max_evaluations=polish_evaluations,
                            sigma0=0.2 * warm_sigma0, sigma0_effects=0.1, seed=seed)
        if validate:
            hs = {t: _transfer(current, base_fit, s) for t, s in held_start.items()}
            held_current, held_iso = heldout_errors(base, current, validate, hs,
                                                    max_evaluations=heldout_evaluations, seed=seed)
        for _, _, _, _, other, idx in accepted:
            if other != name:
                rec = records[idx]
                records[idx] = CandidateRecord(rec.name, rec.round, rec.score, rec.feature_r2,
                                               "accepted, but another explained the held-out data better: "
                                               + rec.decision.split(": ", 1)[1], rec.error, rec.heldout_error,
                                               rec.delta_bic, rec.parameters)
    force_after = _force_residuals(base, current, train)
    names, Theta, resid = None, [], []
    for d, f in zip(train, force_after.values()):
        names, X = state_features(f.u, f.v, d.dt)
        Theta.append(X[f.moving])
        resid.append(f.residual[f.moving])
    sparse = sparse_structure(names, np.vstack(Theta), np.concatenate(resid))
    every = {**current.isolation, **held_iso}
    u0 = {d.test_id: abs(d.u0) for d in (*train, *validate)}
    ids = sorted(every, key=lambda t: u0[t])
    slope = None
    if len({u0[t] for t in ids}) > 1:
        slope = float(np.polyfit(np.log([u0[t] for t in ids]), np.log([every[t].k0_m for t in ids]), 1)[0])
    amplitude = {"tests": ids, "u0_m": [u0[t] for t in ids], "k0_m": [every[t].k0_m for t in ids],
                 "slope_log_k0_log_u0": slope}
    return Diagnosis(
        base=base_fit, final=current, candidates=tuple(records),
        error_before=base_fit.error, error_after=current.error,
        heldout_error_before=_mean_error(held_base), heldout_error_after=_mean_error(held_current),
        heldout_before=held_base, heldout_after=held_current, heldout_isolation=held_iso, identified=identified,
        force_residual_before=_force_residuals(base, base_fit, train), force_residual_after=force_after,
        sparse=sparse, amplitude=amplitude, wall_time_s=_time.perf_counter() - t0,
    )


def identify_base(records, *, runs: int = 1, superstructure_runs: int = 6, seed: int = 1, scheduler=None
                  ) -> tuple[BaseModel, dict[str, IsolationParameters]]:
    """The identified model the loop starts from: the identification pipeline
    (:func:`hbis.identify.pipeline.identify_building`, without refinement) on the first record,
    stage 1 on the others.

    Parameters
    ----------
    records : sequence of ProcessedRecord
        The first is used for the superstructure (a training test).
    runs : int
        IPOP-CMA-ES runs of stage 1 (only a warm start: the loop refits the isolation).
    superstructure_runs : int
        IPOP-CMA-ES runs of stage 2 (docs/loop_release.md: fewer runs can leave the third mode
        on its bound).
    scheduler
        Dask scheduler of the searches (None: serial).

    Returns
    -------
    (BaseModel, {test id: IsolationParameters})
    """
    for pr in records:
        if isolation_data(pr).push_force_kN is None:
            raise ConfigError(f"{pr.record.path}: the diagnosis needs the push force (mass scale) of every test")
    first = identify_building(records[0], isolation_runs=runs, superstructure_runs=superstructure_runs, refine=False,
                              seed=seed, scheduler=scheduler, progress=False)
    start = {first.test_id: first.isolation.parameters}
    for pr in records[1:]:
        d = isolation_data(pr)
        start[d.test_id] = identify_isolation(d.disp, d.vel, d.dt, d.u0, push_force_kN=d.push_force_kN, runs=runs,
                                              seed=seed, scheduler=scheduler, progress=False).parameters
    return BaseModel(first.superstructure.model, first.synthesis.lam), start


def default_split(u0: Mapping[str, float], train: Sequence[str] | None,
                  validate: Sequence[str] | None) -> tuple[list[str], list[str]]:
    """Training and validation ids: by default the largest push trains, the next validates;
    given one list, the other is the rest."""
    ids = list(u0)
    for label, chosen in (("train", train), ("validate", validate)):
        unknown = [t for t in chosen or () if t not in u0]
        if unknown:
            raise ConfigError(f"--{label}: unknown test id(s) {unknown}; the dataset has {ids}")
    if train is None and validate is None:
        order = sorted(ids, key=lambda t: -abs(u0[t]))
        train, validate = order[:1], order[1:2]
    elif train is None:
        train = [t for t in ids if t not in validate]
    elif validate is None:
        validate = [t for t in ids if t not in train]
    overlap = sorted(set(train) & set(validate))
    if overlap:
        raise ConfigError(f"tests {overlap} are both training and validation tests")
    if not train:
        raise ConfigError("no training test left")
    return list(train), list(validate)


def diagnose_release(dataset: str | Path, train: Sequence[str] | None = None, validate: Sequence[str] | None = None,
                     *, seed: int = 1, runs: int = 1, superstructure_runs: int = 6, **options) -> Diagnosis:
    """The loop on a release-test dataset folder (``hbis diagnose`` for release tests).

    Parameters
    ----------
    dataset : path
        Folder of release tests (shared/DATA_FORMAT.md).
    train, validate : sequence of str, optional
        Test ids (:func:`default_split`).
    seed : int
    runs, superstructure_runs : int
        IPOP runs of the base identification (:func:`identify_base`).
    **options
        Passed to :func:`diagnose_release_data`.

    Returns
    -------
    Diagnosis
    """
    t0 = _time.perf_counter()
    records = {pr.test_id: pr for pr in load_processed(dataset)}
    train, validate = default_split({t: pr.record.u0_m for t, pr in records.items()}, train, validate)
    base, start = identify_base([records[t] for t in (*train, *validate)], runs=runs,
                                superstructure_runs=superstructure_runs, seed=seed)
    d = diagnose_release_data(base, [isolation_data(records[t]) for t in train],
                              [isolation_data(records[t]) for t in validate], start, seed=seed, **options)
    return Diagnosis(**{**d.__dict__, "wall_time_s": _time.perf_counter() - t0})
