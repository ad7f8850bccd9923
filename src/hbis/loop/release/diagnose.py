"""The loop on release tests: residual → candidate effect → augmented model → error before/after.

Model. Each test has its own isolation (stage-1 ratios k0/m, k1/m, Q/m, μN/m with the mass
from the push force, ζ held at 0 — linear bearing damping is a candidate; the rubber depends on
the amplitude), all tests share the superstructure
(stage 2, scale λ from the synthesis) and the effects' parameters. Every model is refitted on the
compared channels (:func:`hbis.loop.release.residuals.compared_channels`) by warm-started
CMA-ES on Σ_tests Σ_channels SSE_c/Σ measured_c² (the NRMSE of every channel squared), the
effects' parameters and each training test's ratios together. An effect that interacts with the
superstructure (an added DOF) frees the superstructure's modal frequencies in its fits too.

Held-out error. For each validation test the isolation ratios are refitted with the effects'
parameters kept from training; the error is the mean channel NRMSE [%], averaged over the tests.

Two "before" errors are reported. ``identified`` is the model the loop is handed — stage 1 on
each test, stage 2 and the synthesis λ, nothing refitted — the error a user sees before the loop.
``heldout_error_before`` is the base model refitted exactly as every augmented model is: the
like-for-like comparison the acceptance of an effect rests on.

Rounds: those of :func:`hbis.loop.core.run_rounds` on :class:`ReleaseProblem`:

* a *probe* starts at the current optimum with the effect at its null values, evaluates a Sobol
  scan of the effect's own parameters (the rest held) in one batch, and runs a short CMA-ES
  from the best point found; its score (fraction of the training misfit removed) cannot be
  negative. Sensor effects are probed on the current model's channels, without simulation;
* a refit frees every parameter of the model and the training tests' ratios (a longer CMA-ES);
* acceptance: the held-out error falls by ``max(min_drop_pp, min_drop_rel·before)`` and the BIC
  (Gaussian channel residuals with their effective sample numbers) falls;
* the accepted model is polished: a CMA-ES with small steps, then the added effects' parameters
  by :func:`scipy.optimize.least_squares` on the stacked channel residuals.

Whatever the identification could not fit (a parameter on its bound, λ on its bound, floors
heavier than a test's mass) is a finding of the diagnosis, and the loop goes on with what can be
fitted. Finally the unexplained residual is pointed at in physical terms
(:mod:`hbis.loop.release.pointer`), and the per-test rubber stiffness is regressed on the push
amplitude.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time as _time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hbis.engine import Release
from hbis.errors import ConfigError, HbisError, ModelError
from hbis.identify.cmaes import ParameterSpace, minimize
from hbis.identify.datasets import IsolationData, corrected, isolation_data, load_processed
from hbis.identify.pipeline import Finding, identify_building
from hbis.identify.stage1 import DEFAULT_SEARCH, IsolationParameters, identify_isolation
from hbis.identify.stage2 import ModalSuperstructure
from hbis.identify.synthesis import full_building, refine_isolation
from hbis.model import Building, Superstructure
from hbis.model.sensors import SensorEffect
from hbis.signal.window import white_noise_sigma
from hbis.loop.core import AcceptanceRule, Ambiguity, CandidateRecord, run_rounds, split_tests
from hbis.loop.diagnose import effective_samples
from hbis.loop.forkmap import fork_map
from hbis.loop.release.effects import (
    OTHER_STIFFENING_EXPONENTS,
    STIFFENING_EXPONENT,
    AppliedEffect,
    RecordScales,
    ReleaseEffect,
    augmented_building,
    release_library,
    sensor_model,
    simulate_channels,
    superstructure_modes,
    superstructure_scale,
    with_stiffening_exponent,
)
from hbis.loop.release.pointer import Pointer, phases, point_at_residual
from hbis.loop.release.residuals import (
    IsolationForceResidual,
    compared_channels,
    isolation_force_residual,
    measured_channels,
    nrmse_pct,
)

__all__ = [
    "BaseModel",
    "ModelFit",
    "Diagnosis",
    "ReleaseProblem",
    "bound_findings",
    "common_lag",
    "fit_model",
    "heldout_errors",
    "probe_fit",
    "diagnose_release_data",
    "identify_base",
    "default_split",
    "diagnose_release",
]

RATIOS = ("k0_m", "k1_m", "Q_m", "muN_m", "zeta")
#: The ratios a fit searches per test. ζ is held at the start's: the loop starts from ζ = 0, the
#: declared isolation without a viscous damper, and linear damping in the bearings is the candidate
#: ``bearing_viscosity`` (one ζ_b for all tests), which a per-test ζ would absorb (docs/loop_release.md).
SEARCHED = RATIOS[:4]
#: Stage-1 parameters the loop does not use: where stage 1 left them is no finding of the loop.
UNUSED = frozenset(RATIOS) - frozenset(SEARCHED)
_WALL = 1e3
#: Largest share of a test's mass the floors may take (:meth:`BaseModel.lam_for`).
FLOOR_SHARE_MAX = 0.95
#: Spread (largest over smallest, minus one) of the tests' stage-1 masses beyond which the
#: diagnosis states it: twice the 7.8 % of the eight Augusta tests' (Table 3.3, 2226–2400 t).
MASS_SPREAD_MAX = 0.156
#: Relative push-force mismatch below which a test's mass is kept (:meth:`BaseModel.scaled`).
MASS_SCALE_RTOL = 1e-9
#: Share of a probed channel offset that the current residual's mean must reach, with its sign,
#: in every phase of every training record (:meth:`ReleaseProblem.signature`).
OFFSET_PHASE_SHARE = 0.5
#: Spread of the lags of several added gain/lag effects, as a share of the sampling interval and of
#: the smallest lag, within which they read as one time shift of the record (record.timing): the
#: onset detector places the release to about a sample (docs/loop_release.md, Records sampled below
#: 1 kHz), and the shift must be larger than the lags' differences.
COMMON_LAG_SPREAD = 0.5
#: Smallest share of the misfit a probe score is measured against (a model at the noise floor
#: would otherwise make any change look large).
EXPLAINABLE_MIN = 0.1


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

    @functools.cached_property
    def _floors(self) -> Superstructure:
        """The stage-2 superstructure at λ = 1 (built from its modes once)."""
        return self.superstructure.superstructure

    def lam_for(self, iso: IsolationParameters) -> float:
        """λ of one test: the synthesis' λ, cut so that the floors keep below 95 % of the test's
        mass (an effect the model lacks can bias a test's mass from its push force below the
        floors stage 2 found; the cut is reported as a finding)."""
        floors = float(self.superstructure.masses.sum())
        return min(self.lam, FLOOR_SHARE_MAX * iso.m / floors) if iso.m else self.lam

    def building(self, iso: IsolationParameters, effects: Sequence[AppliedEffect] = ()):
        """The augmented full building of one test."""
        return augmented_building(full_building(iso, self._floors, self.lam_for(iso), self.n_bearings), effects)

    def scaled(self, iso: IsolationParameters, effects: Sequence[AppliedEffect], data: IsolationData
               ) -> IsolationParameters:
        """``iso`` with the mass that makes the model's push force at release equal the measured
        one (the model's own friction held by the push, :meth:`hbis.engine.Release.mass_scale`;
        every isolation force scales with m at fixed ratios). Idempotent: a mass that gives the
        measured push force to :data:`MASS_SCALE_RTOL` is kept, since rescaling it would move it by
        round-off only, and a slider held at its breakaway limit by the push turns that into
        another slip onset (a fit re-evaluated from its own isolation would not give its error)."""
        return self.scaled_building(iso, effects, data)[0]

    def scaled_building(self, iso: IsolationParameters, effects: Sequence[AppliedEffect], data: IsolationData
                        ) -> tuple[IsolationParameters, Building]:
        """(:meth:`scaled` ``iso``, its augmented building): the building the push force was
        computed on when the mass is kept, so that a candidate is built once."""
        building = self.building(iso, effects)
        if data.push_force_kN is None:  # no load cell: the mass identify_base gave the test is kept
            return iso, building
        scale = Release(data.u0, self.ramp_s).mass_scale(building, data.push_force_kN)
        if abs(scale - 1.0) <= MASS_SCALE_RTOL:
            return iso, building
        iso = dataclasses.replace(iso, m=iso.m * scale)
        return iso, self.building(iso, effects)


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
        return sum(len(a.effect.parameters) for a in self.effects) + len(SEARCHED) * len(self.isolation)

    @property
    def added(self) -> tuple[AppliedEffect, ...]:
        """The effects beyond the base model's own refinements."""
        return tuple(a for a in self.effects if a.effect.family != "base")

    @property
    def total_sse(self) -> float:
        return float(sum(self.sse.values()))

    def label(self) -> str:
        return "base" + "".join(f" + {a.effect.name}" for a in self.added)


def _with(iso: IsolationParameters, ratios: Sequence[float]) -> IsolationParameters:
    """``iso`` with the searched ratios (:data:`SEARCHED`) of ``ratios``; its own ζ and mass."""
    return IsolationParameters(*map(float, ratios[:len(SEARCHED)]), iso.zeta, m=iso.m, N=iso.N)


def _channels(base: BaseModel, data: IsolationData, isos: Sequence[IsolationParameters],
              effects: Sequence[Sequence[AppliedEffect]]) -> dict[str, np.ndarray]:
    """Compared channels of candidates (n_candidates, n_samples), sensor effects applied; NaN rows
    for candidates that make no building (e.g. the floors heavier than the mass the push force gives)."""
    buildings = []
    for i, e in zip(isos, effects):
        try:
            buildings.append(base.scaled_building(i, e, data)[1])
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
        return eff + tuple(f"{t}.{r}" for t in self.tests for r in SEARCHED)

    @property
    def last(self) -> slice:
        """Columns of the last effect's parameters (the one a probe adds)."""
        j = sum(len(e.parameters) for e in self.effects)
        return slice(j - len(self.effects[-1].parameters), j)

    def ratio_columns(self, test: str) -> slice:
        """Columns of one test's ratios."""
        j = sum(len(e.parameters) for e in self.effects) + len(SEARCHED) * self.tests.index(test)
        return slice(j, j + len(SEARCHED))

    def split(self, x: np.ndarray) -> tuple[list[AppliedEffect], dict[str, np.ndarray]]:
        applied, j = [], 0
        for e in self.effects:
            applied.append(AppliedEffect(e, {p.name: float(x[j + i]) for i, p in enumerate(e.parameters)}))
            j += len(e.parameters)
        return applied, {t: x[self.ratio_columns(t)] for t in self.tests}


def _ratio_bounds(r: Sequence[float]) -> tuple[list[float], list[float], list[float]]:
    """Search box around the searched ratios: stiffnesses ×/÷ 2, friction ×/÷ 3."""
    x = [max(float(v), 1e-9) for v in r[:len(SEARCHED)]]
    lo = [x[0] / 2, x[1] / 2, x[2] / 2, x[3] / 3]
    hi = [x[0] * 2, x[1] * 2, x[2] * 2, x[3] * 3]
    return x, lo, hi


def _space(layout: _Layout, start_eff: Sequence[AppliedEffect], start_iso: Mapping[str, Sequence[float]],
           sigma0: float, sigma0_effects: float) -> ParameterSpace:
    x0, lo, hi, logs, sig = [], [], [], [], []
    for k, (e, a) in enumerate(zip(layout.effects, start_eff)):
        for p in e.parameters:
            x0.append(min(max(a.values[p.name], p.lower), p.upper))
            lo.append(p.lower)
            hi.append(p.upper)
            logs.append(p.log)
            # the effect being added searches widely; the others were fitted already (warm)
            sig.append(sigma0_effects if k == len(layout.effects) - 1 else sigma0)
    for t in layout.tests:
        x, l, h = _ratio_bounds(start_iso[t])
        x0 += x
        lo += l
        hi += h
        logs += [True] * len(SEARCHED)
        sig += [sigma0] * len(SEARCHED)
    return ParameterSpace(layout.names, tuple(x0), tuple(lo), tuple(hi), sigma0=tuple(sig), log_scale=tuple(logs))


def fit_model(base: BaseModel, train: Sequence[IsolationData], effects: Sequence[AppliedEffect],
              start: Mapping[str, IsolationParameters], *, max_evaluations: int = 1200,
              sigma0: float | Sequence[float] = 0.1,
              sigma0_effects: float = 0.3, seed: int = 1, scan: int = 0, spread: int = 0,
              spread_starts: int = 2, spread_sigma0: float = 0.03, scheduler: Any = None) -> ModelFit:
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
        effects' parameters (new ones start from their null values: large). Several steps of the
        ratios: one CMA-ES run each from the same scan, in the same batches, the best end point kept.
    scan : int
        Sobol points of the last effect's parameters (the rest at the start) evaluated in one
        batch before the CMA-ES, which then starts from the best of them and the start.
    spread, spread_starts, spread_sigma0 : int, int, float
        A followed scan: ``spread`` Sobol points of the last effect's parameters at sizes that
        matter (:func:`_spread_points`), each with the ratios that best fit each test with the
        effect there (:func:`_followed_ratios`); the ``spread_starts`` best of them start further
        CMA-ES runs (same batches), the effect at the small step ``spread_sigma0`` and the ratios at
        the largest of ``sigma0``. For an effect the ratios have absorbed, which they must follow
        far as it grows (docs/loop_release.md, Probes of an absorbed effect).
    scheduler
        Dask scheduler of the CMA-ES generations (None: in this process, where the batched
        kernel runs the candidates on threads).

    The result is never worse than the start point on the training misfit.
    """
    layout = _Layout(tuple(a.effect for a in effects), tuple(d.test_id for d in train))
    by_id = {d.test_id: d for d in train}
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

    steps = (sigma0,) if np.ndim(sigma0) == 0 else tuple(sigma0)
    ratios = {t: start[t].ratios for t in layout.tests}
    space = _space(layout, effects, ratios, steps[0], sigma0_effects)
    n_scan = 0
    if scan > 0 and effects and effects[-1].effect.parameters:
        space, n_scan = _scanned(space, evaluate, layout, scan, seed)

    def search(spaces: Sequence[ParameterSpace]) -> tuple[np.ndarray, int]:
        """The best end point of one CMA-ES run from each space (all in the same batches), or
        the start if none beats it."""
        x0 = np.asarray(spaces[0].x0)
        if not (max_evaluations > 0 and len(x0)):
            return x0, 1
        res = minimize(evaluate, spaces[0], runs=1, seed=seed, options={"maxfevals": max_evaluations},
                       scheduler=scheduler, progress=False, starts=spaces[1:])
        x = np.asarray(res.best_x)
        f0, f = evaluate(np.vstack([x0, x]))  # one batch
        return (x0 if f0 < f else x), res.evaluations

    def fitted(x: np.ndarray, n_eval: int) -> ModelFit:
        applied, rat = layout.split(x)
        isolation = {t: base.scaled(_with(start[t], rat[t]), applied, by_id[t]) for t in layout.tests}
        errors, sse = {}, {}
        for d in train:
            ch = _channels(base, d, [isolation[d.test_id]], [applied])
            errors[d.test_id] = {k: float(nrmse_pct(m, ch[k][0])) for k, m in meas[d.test_id].items()}
            for k, v in _normalised_sse(meas[d.test_id], ch).items():
                sse[k] = sse.get(k, 0.0) + float(v[0])
        return ModelFit(tuple(applied), isolation, errors, sse, n_scan + n_eval)

    spaces = [space] + [dataclasses.replace(_space(layout, effects, ratios, s, sigma0_effects), x0=space.x0)
                        for s in steps[1:]]
    if spread > 0 and effects and effects[-1].effect.parameters:
        wide = _space(layout, effects, ratios, steps[-1], spread_sigma0)
        followed = []
        for p in _spread_points(effects[-1].effect, spread, seed):
            x = np.array(space.x0)
            x[layout.last] = p
            applied = layout.split(x)[0]
            for t in layout.tests:
                x[layout.ratio_columns(t)], n = _followed_ratios(base, by_id[t], applied, start[t], seed, scheduler)
                n_scan += n
            followed.append(x)
        f = evaluate(np.vstack(followed))  # one batch
        n_scan += len(followed)
        spaces += [dataclasses.replace(wide, x0=tuple(followed[k])) for k in np.argsort(f)[:spread_starts]]
    return fitted(*search(spaces))


def _sobol(k: int, n: int, seed: int) -> np.ndarray:
    """``n`` rounded up to a power of 2 scrambled Sobol points in [0, 1)^k."""
    from scipy.stats import qmc

    return qmc.Sobol(k, scramble=True, seed=seed).random_base2(max(0, math.ceil(math.log2(n))))


def _in_box(u: np.ndarray, lower, upper, log_scale) -> np.ndarray:
    """Unit-cube points ``u`` mapped into a box, log-uniformly where ``log_scale``."""
    lo, hi, logs = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float), np.asarray(log_scale)
    safe_lo = np.where(logs, lo, 1.0)
    return np.where(logs, safe_lo * (np.where(logs, hi, 1.0) / safe_lo) ** u, lo + u * (hi - lo))


#: Span below its upper bound over which an effect's strength (a log parameter whose null is its
#: lower bound) is spread for the probe's extra starts: sizes under 1 % of the largest are the
#: null in all but name.
SPREAD_DECADES = 2.0


def _spread_points(e: ReleaseEffect, n: int, seed: int) -> np.ndarray:
    """``n`` start values of ``e``'s parameters at sizes that matter: Sobol points in the middle
    80 % of each parameter's range, a strength (log, null at its lower bound) within
    :data:`SPREAD_DECADES` of its upper bound (its whole range if that is narrower)."""
    lo = [max(p.lower, p.upper * 10**-SPREAD_DECADES) if p.log and p.null == p.lower else p.lower
          for p in e.parameters]
    u = 0.1 + 0.8 * _sobol(len(e.parameters), n, seed)[:n]
    return _in_box(u, lo, [p.upper for p in e.parameters], [p.log for p in e.parameters])


def _scanned(space: ParameterSpace, evaluate, layout: _Layout, n: int, seed: int) -> tuple[ParameterSpace, int]:
    """``space`` started at the best of its start and ``n`` (rounded up to a power of 2) Sobol
    points of the last effect's parameters (log-uniform where searched in logs), the rest held;
    and the evaluations."""
    cols = layout.last
    x0 = np.asarray(space.x0, dtype=float)
    u = _sobol(cols.stop - cols.start, n, seed)
    n = u.shape[0]
    pts = _in_box(u, space.lower[cols], space.upper[cols], space.log_scale[cols])
    X = np.tile(x0, (n + 1, 1))
    X[1:, cols] = pts
    f = evaluate(X)
    best = int(np.argmin(f))
    return dataclasses.replace(space, x0=tuple(X[best])), n + 1


def heldout_errors(base: BaseModel, fit: ModelFit, validate: Sequence[IsolationData],
                   start: Mapping[str, IsolationParameters | Sequence[IsolationParameters]], *,
                   max_evaluations: int = 600, seed: int = 1, scheduler: Any = None
                   ) -> tuple[dict[str, dict[str, float]], dict[str, IsolationParameters]]:
    """Channel NRMSE [%] of each validation test with its own isolation refitted and the
    effects' parameters of ``fit`` kept; also the refitted isolation of each test. A test may
    be given several starts: the refit starts from the one with the lowest misfit. A test without
    a push force takes the mean mass of ``fit``'s training tests: the building's mass under that
    model (the mass a push force gives follows the model: a friction law changes the force the push
    holds)."""
    frozen = tuple(AppliedEffect(_frozen(a), {}) for a in fit.effects)
    mass = float(np.mean([iso.m for iso in fit.isolation.values()]))
    errors, isos = {}, {}
    for d in validate:
        starts = start[d.test_id]
        starts = [starts] if isinstance(starts, IsolationParameters) else list(starts)
        if d.push_force_kN is None:
            starts = [dataclasses.replace(s0, m=mass) for s0 in starts]
        if len(starts) > 1:
            trial = [_start_sse(base, d, frozen, s0) for s0 in starts]
            starts = [starts[int(np.argmin(trial))]]
        single = fit_model(base, [d], frozen, {d.test_id: starts[0]}, max_evaluations=max_evaluations,
                           seed=seed, scheduler=scheduler)
        errors[d.test_id] = single.errors[d.test_id]
        isos[d.test_id] = single.isolation[d.test_id]
    return errors, isos


def _start_sse(base: BaseModel, d: IsolationData, effects: Sequence[AppliedEffect], start: IsolationParameters
               ) -> float:
    """Training misfit of one test at a start, or infinity where the start makes no building (an
    added DOF heavier than the base mass its push force gives)."""
    try:
        return fit_model(base, [d], effects, {d.test_id: start}, max_evaluations=0).total_sse
    except (ConfigError, ModelError):
        return math.inf


def _frozen(a: AppliedEffect) -> ReleaseEffect:
    """The effect with its parameters fixed at the applied values (no search parameters)."""
    values = dict(a.values)
    e = a.effect
    aug = None if e.augment is None else (lambda b, _v, f=e.augment: f(b, values))
    sense = None if e.sense is None else (lambda ch, _v, dt, f=e.sense: f(ch, values, dt))
    return dataclasses.replace(e, parameters=(), augment=aug, sense=sense)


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


def _mean_error(errors: Mapping[str, Mapping[str, float]]) -> float | None:
    if not errors:
        return None
    return float(np.mean([np.mean(list(e.values())) for e in errors.values()]))


def _delta_bic(old: ModelFit, new: ModelFit, n_eff: Mapping[str, float]) -> float:
    """BIC(new) − BIC(old) with Gaussian channel residuals of n_eff,c independent samples each."""
    ll = sum(n_eff[c] * math.log(max(new.sse[c], 1e-300) / max(old.sse[c], 1e-300)) for c in old.sse)
    return float(ll + (new.n_parameters - old.n_parameters) * math.log(sum(n_eff.values())))


def common_lag(effects: Sequence[AppliedEffect], dt: float) -> dict[str, str]:
    """``{"record.timing": why}`` when the lags of two or more gain/lag effects among ``effects``
    agree (same sign, spread within :data:`COMMON_LAG_SPREAD` of the sampling interval ``dt`` [s]
    and of the smallest lag): one time shift of several channels, which is the record's onset or
    the simulation's step rather than an error of each sensor; else ``{}``."""
    lags = [(a.effect.channel, a.values["lag_s"]) for a in effects if a.effect.family == "sensor.gain_lag"]
    if len(lags) < 2:
        return {}
    tau = np.array([lag for _, lag in lags])
    if not (np.all(tau * tau[0] > 0) and np.ptp(tau) <= COMMON_LAG_SPREAD * min(dt, float(np.min(np.abs(tau))))):
        return {}
    return {"record.timing": f"the lags of {', '.join(c for c, _ in lags)} agree ({1e3 * tau.min():.2f} to "
                             f"{1e3 * tau.max():.2f} ms, {tau.min() / dt:.2f} to {tau.max() / dt:.2f} sampling "
                             f"intervals of {1e3 * dt:.3g} ms): one time shift of several channels is the record's "
                             "onset or the simulation's step, not an error of each sensor"}


def _force_residuals(base: BaseModel, fit: ModelFit, data: Sequence[IsolationData]) -> dict[str, IsolationForceResidual]:
    out = {}
    for d in data:
        try:
            out[d.test_id] = isolation_force_residual(d, base.building(fit.isolation[d.test_id], fit.effects))
        except HbisError:
            continue
    return out


@dataclass(frozen=True)
class ReleaseSettings:
    """Budgets and decision settings of the release loop.

    Attributes
    ----------
    top_k, min_score, max_rounds
        Refit the ``top_k`` best probes scoring at least ``min_score``; at most ``max_rounds``.
        The probe is a screen on the training misfit, the held-out error decides: an effect that
        fits one test's particulars (an added DOF) can out-score the right one on the screen, so
        the screen passes several (docs/loop_release.md, Refits per round).
    rule : AcceptanceRule
    probe_scan : int
        Sobol points of a probe's scan of the effect's own parameters.
    probe_spread, probe_spread_starts : int
        Points per parameter of the followed scan of an effect the isolation ratios absorb
        (``interacts`` holds ``"isolation"``): at sizes that matter, each with the ratios followed,
        the best ``probe_spread_starts`` of them starting further CMA-ES runs (:func:`fit_model`,
        :meth:`spread_of`); in the first round, from the base optimum.
    probe_evaluations, fit_evaluations, heldout_evaluations, polish_evaluations : int
        CMA-ES budgets of a probe, a full refit, a held-out isolation refit, and the small-step
        refit of an accepted model.
    warm_sigma0 : float
        Initial step of the isolation ratios in probes and refits (fraction of their box); a probe
        also runs at twice it and keeps the better.
    seed : int
    scheduler
        Dask scheduler of the loop's CMA-ES generations (None: in this process).
    workers : int, optional
        Processes the probes of a round, and the refits of its leaders, run in side by side
        (:func:`hbis.loop.forkmap.fork_map`; None: one per available CPU, 1: here). Without
        effect when ``scheduler`` is given. The diagnosis does not depend on it (tested).
    """

    top_k: int = 5
    min_score: float = 0.02
    max_rounds: int = 3
    rule: AcceptanceRule = AcceptanceRule()
    probe_scan: int = 64
    probe_spread: int = 4
    probe_spread_starts: int = 2
    probe_evaluations: int = 400
    fit_evaluations: int = 1200
    heldout_evaluations: int = 600
    polish_evaluations: int = 1500
    warm_sigma0: float = 0.05
    seed: int = 1
    scheduler: Any = None
    workers: int | None = None

    def spread_of(self, e: ReleaseEffect) -> int:
        """Points of ``e``'s followed scan: :attr:`probe_spread` per parameter of an effect the
        isolation ratios absorb (Sobol points cover its parameters as densely whatever their
        number), none for the others."""
        return self.probe_spread * len(e.parameters) if "isolation" in e.interacts else 0


def probe_fit(base: BaseModel, train: Sequence[IsolationData], current: ModelFit, effects: Sequence[AppliedEffect],
              st: ReleaseSettings, absorbed: bool | None = None) -> ModelFit:
    """The probe's fit of the last of ``effects`` (at its null values) added to ``current``: a
    scan of its parameters, then CMA-ES at two steps of the ratios — a probe stopped by its budget
    may need to move them further (the breakaway twin) or stay near the start (a second rubber
    group); the better is kept — and, where ``current``'s ratios absorbed what the model lacks,
    the followed scan of an effect the ratios absorb (:meth:`ReleaseSettings.spread_of`).
    ``absorbed`` defaults to the first round's case: the base optimum's ratios absorbed it, a later
    round's were refitted with the effect it added (docs/loop_release.md)."""
    absorbed = not current.added if absorbed is None else absorbed
    return fit_model(base, train, effects, current.isolation, max_evaluations=st.probe_evaluations,
                     sigma0=(st.warm_sigma0, 2 * st.warm_sigma0), seed=st.seed, scan=st.probe_scan,
                     scheduler=st.scheduler, spread=st.spread_of(effects[-1].effect) if absorbed else 0,
                     spread_starts=st.probe_spread_starts)


def record_scales(tests: Sequence[IsolationData]) -> RecordScales:
    """The fastest measured base slip speed and the longest motion (until the base velocity last
    exceeds :data:`hbis.loop.release.residuals.V_STOP`) of ``tests``."""
    peak = max(float(np.max(np.abs(d.vel[0]))) for d in tests)
    motion = max(int(np.count_nonzero(~phases(d.vel[0], d.dt)["after the stop"])) * d.dt for d in tests)
    return RecordScales(peak, motion)


class ReleaseProblem:
    """The release-test diagnosis as a :class:`hbis.loop.core.Problem`."""

    def __init__(self, base: BaseModel, train: Sequence[IsolationData], validate: Sequence[IsolationData],
                 start: Mapping[str, IsolationParameters], library: Sequence[ReleaseEffect],
                 settings: ReleaseSettings, base_fit: ModelFit):
        self.base, self.train, self.validate = base, list(train), list(validate)
        self.start, self.library, self.settings = dict(start), tuple(library), settings
        self.base_fit = base_fit
        self.n_floors = base.superstructure.n_floors
        self.scales = record_scales(self.train)
        # per fit, keyed by id and holding the fit itself (so that its id cannot be reused)
        self._held: dict[int, tuple[ModelFit, tuple[dict, dict]]] = {}
        self._residuals: dict[int, tuple[ModelFit, list]] = {}
        # independent samples of each channel's base residual, summed over the training tests (BIC)
        self.n_eff: dict[str, float] = {}
        for _, meas, model in self.channels(base_fit):
            for k, m in meas.items():
                r = model[k][0] - m
                self.n_eff[k] = self.n_eff.get(k, 0.0) + (effective_samples(r) if np.all(np.isfinite(r))
                                                          else float(r.size))

    def channels(self, fit: ModelFit) -> list[tuple[IsolationData, dict, dict]]:
        """(training test, measured channels, model channels) of ``fit``, simulated once per fit:
        the BIC's sample counts, every sensor probe and signature check of a round and the
        pointer read them."""
        hit = self._residuals.get(id(fit))
        if hit is None:
            hit = self._residuals[id(fit)] = (fit, [
                (d, measured_channels(d), _channels(self.base, d, [fit.isolation[d.test_id]], [fit.effects]))
                for d in self.train])
        return hit[1]

    # --- what a fit of a candidate starts from -------------------------------------------------
    def _with_effect(self, current: ModelFit, e: ReleaseEffect, values: Mapping[str, float]
                     ) -> tuple[AppliedEffect, ...]:
        """``current``'s effects plus ``e`` (and the superstructure's modes when ``e`` interacts
        with it and they are not free yet), the new ones at ``values`` / null."""
        effects = list(current.effects)
        if "superstructure" in e.interacts and not any(a.effect.name == "superstructure_modes" for a in effects):
            modes = superstructure_modes(self.n_floors)
            base_n = sum(1 for a in effects if a.effect.family == "base")
            effects.insert(base_n, AppliedEffect(modes, modes.start()))
        effects.append(AppliedEffect(e, dict(values)))
        return tuple(effects)

    # --- Problem ---------------------------------------------------------------------------------
    def candidates(self, current: ModelFit) -> Sequence[ReleaseEffect]:
        """The library's effects not in ``current``; a refinement of the base (family ``base``)
        only while the loop has added no effect to the base's: it corrects what the stages identified, an alternative to
        the first effect, and acts on the stages' building."""
        used = {a.effect.name for a in current.effects}
        added = len(current.added) > len(self.base_fit.added)
        return [e for e in self.library if e.name not in used and not (e.family == "base" and added)]

    def sse(self, fit: ModelFit) -> float:
        return fit.total_sse

    @functools.cached_property
    def _noise_sse(self) -> float:
        """Normalised misfit white sensor noise alone leaves on the training channels: per channel
        n σ²/Σ measured² (:func:`hbis.signal.window.white_noise_sigma`)."""
        total = 0.0
        for d in self.train:
            for m in measured_channels(d).values():
                total += m.size * white_noise_sigma(m) ** 2 / float(m @ m)
        return total

    def explainable(self, fit: ModelFit) -> float:
        """The misfit above the noise floor, at least :data:`EXPLAINABLE_MIN` of the misfit."""
        return max(fit.total_sse - self._noise_sse, EXPLAINABLE_MIN * fit.total_sse)

    def signature(self, current: ModelFit, e: ReleaseEffect, values: Mapping[str, float]) -> str | None:
        """A sensor offset is a constant: the current residual (measured − model) of its channel
        must show it in every phase of every training record (release, sliding, after the stop),
        its mean there at least :data:`OFFSET_PHASE_SHARE` of the probed offset, same sign. A
        model error that an offset absorbs sits in some phases only: a wrong residual
        displacement after the stop leaves the release, which starts from the measured push,
        clean. Other families are not checked here (None)."""
        if e.family != "sensor.offset" or values["offset"] == 0:
            return None
        c, o = e.channel, values["offset"]
        for d, meas, model in self.channels(current):
            r = meas[c] - model[c][0]
            for phase, mask in phases(d.vel[0], d.dt).items():
                mean = float(np.mean(r[mask])) if mask.any() else o
                if not mean / o >= OFFSET_PHASE_SHARE:
                    return (f"an offset of {o:.3g} on {c} is not in the residual: its mean over the {phase} "
                            f"of test {d.test_id} is {mean:.3g} (a constant shows in every phase)")
        return None

    def probe(self, current: ModelFit, e: ReleaseEffect):
        if e.sense is not None:
            return self._probe_sensor(current, e)
        fit = probe_fit(self.base, self.train, current, self._with_effect(current, e, e.start()), self.settings)
        return fit.total_sse, fit, dict(fit.effects[-1].values)

    def _probe_sensor(self, current: ModelFit, e: ReleaseEffect):
        """Best training misfit of a sensor effect on the current model's channels (no simulation):
        a bounded Powell search from the null values, kept only if it improves on them."""
        from scipy.optimize import minimize as local

        chans = self.channels(current)

        def total(x) -> float:
            values = dict(zip(e.names, map(float, x)))
            return float(sum(np.sum(list(_normalised_sse(meas, e.sense(ch, values, d.dt)).values()))
                             for d, meas, ch in chans))

        x0 = np.array([p.start for p in e.parameters])
        bounds = [(p.lower, p.upper) for p in e.parameters]
        res = local(total, x0, method="Powell", bounds=bounds, options={"xtol": 1e-4, "ftol": 1e-10})
        f0 = total(x0)
        x, f = (res.x, float(res.fun)) if res.fun < f0 else (x0, f0)
        return f, None, dict(zip(e.names, map(float, x)))

    def refit(self, current: ModelFit, e: ReleaseEffect, values: Mapping[str, float], probe: ModelFit | None
              ) -> ModelFit:
        st = self.settings
        if probe is not None:
            effects, warm = probe.effects, probe.isolation
        else:
            effects, warm = self._with_effect(current, e, values), current.isolation
        return fit_model(self.base, self.train, effects, warm, max_evaluations=st.fit_evaluations,
                         sigma0=st.warm_sigma0, sigma0_effects=0.1, seed=st.seed, scheduler=st.scheduler)

    def heldout_detail(self, fit: ModelFit) -> tuple[dict, dict]:
        """(validation test → channel → NRMSE [%], validation test → IsolationParameters)."""
        hit = self._held.get(id(fit))
        if hit is None:
            # starts: the stage-1 ratios times the change the effects caused on the training tests,
            # and the base model's own held-out optimum
            base_hit = self._held.get(id(self.base_fit))
            base_iso = base_hit[1][1] if base_hit else {}
            hs = {d.test_id: [_transfer(fit, self.base_fit, self.start[d.test_id])]
                  + ([base_iso[d.test_id]] if d.test_id in base_iso else []) for d in self.validate}
            hit = self._held[id(fit)] = (fit, heldout_errors(
                self.base, fit, self.validate, hs, max_evaluations=self.settings.heldout_evaluations,
                seed=self.settings.seed, scheduler=self.settings.scheduler))
        return hit[1]

    def heldout(self, fit: ModelFit) -> float | None:
        if not self.validate:
            return None
        return _mean_error(self.heldout_detail(fit)[0])

    @staticmethod
    def _nulled(fit: ModelFit, e: ReleaseEffect) -> tuple[AppliedEffect, ...]:
        return tuple(AppliedEffect(a.effect, a.effect.start()) if a.effect.name == e.name else a for a in fit.effects)

    def heldout_without(self, fit: ModelFit, e: ReleaseEffect) -> float | None:
        if not self.validate:
            return None
        return self.heldout(dataclasses.replace(fit, effects=self._nulled(fit, e)))

    def train_without(self, fit: ModelFit, e: ReleaseEffect) -> float:
        return fit_model(self.base, self.train, self._nulled(fit, e), fit.isolation, max_evaluations=0).error

    def train_error(self, fit: ModelFit) -> float:
        return fit.error

    def n_parameters(self, fit: ModelFit) -> int:
        return fit.n_parameters

    def delta_bic(self, current: ModelFit, fit: ModelFit) -> float:
        return _delta_bic(current, fit, self.n_eff)

    def values(self, fit: ModelFit) -> Mapping[str, float]:
        return dict(fit.effects[-1].values)

    def readings(self, fit: ModelFit, e: ReleaseEffect) -> dict[str, str]:
        out = {} if e.also_at is None else e.also_at(next(a.values for a in fit.effects if a.effect.name == e.name),
                                                     self.scales)
        first_lag = next((a.effect.name for a in fit.added if a.effect.family == "sensor.gain_lag"), None)
        if e.name == first_lag:  # a common lag is stated once, at the first gain/lag effect
            out = {**out, **common_lag(fit.added, min(d.dt for d in self.train))}
        return out

    def polish(self, fit: ModelFit) -> ModelFit:
        st = self.settings
        small = fit_model(self.base, self.train, fit.effects, fit.isolation, max_evaluations=st.polish_evaluations,
                          sigma0=0.2 * st.warm_sigma0, sigma0_effects=0.05, seed=st.seed, scheduler=st.scheduler)
        best = small if small.total_sse <= fit.total_sse else fit
        local = _least_squares_polish(self.base, self.train, best)
        return local if local.total_sse < best.total_sse else best


def _least_squares_polish(base: BaseModel, train: Sequence[IsolationData], fit: ModelFit) -> ModelFit:
    """The added effects' parameters polished by :func:`scipy.optimize.least_squares` on the
    stacked channel residuals (each channel divided by its measured RMS norm, so that the sum of
    squares is the fit's misfit), the isolation held; the Jacobian by forward differences, all
    columns simulated in one batch per test."""
    from scipy.optimize import least_squares

    idx = [i for i, a in enumerate(fit.effects) if a.effect.family != "base" and a.effect.parameters]
    params = [(i, p) for i in idx for p in fit.effects[i].effect.parameters]
    if not params:
        return fit
    meas = {d.test_id: measured_channels(d) for d in train}
    norm = {d.test_id: {k: float(np.sqrt(np.sum(m**2))) for k, m in meas[d.test_id].items()} for d in train}

    def to_z(values):
        return np.array([math.log(v) if p.log else v for (i, p), v in zip(params, values)])

    def from_z(z):
        return [math.exp(x) if p.log else x for (i, p), x in zip(params, z)]

    lo = np.array([math.log(p.lower) if p.log else p.lower for _, p in params])
    hi = np.array([math.log(p.upper) if p.log else p.upper for _, p in params])

    def effects_at(z):
        vals = from_z(z)
        out = list(fit.effects)
        for (i, p), v in zip(params, vals):
            a = out[i]
            out[i] = AppliedEffect(a.effect, {**a.values, p.name: v})
        return tuple(out)

    def residuals(Z: np.ndarray) -> np.ndarray:
        rows = []
        for d in train:
            ch = _channels(base, d, [fit.isolation[d.test_id]] * len(Z), [effects_at(z) for z in Z])
            rows.append(np.hstack([(ch[k] - m) / norm[d.test_id][k] for k, m in meas[d.test_id].items()]))
        r = np.hstack(rows)
        return np.where(np.isfinite(r), r, 1.0)

    z0 = np.clip(to_z([fit.effects[i].values[p.name] for i, p in params]), lo, hi)
    step = 1e-4 * np.maximum(hi - lo, 1e-12)

    def fun(z):
        return residuals(z[None])[0]

    def jac(z):
        zz = np.clip(z, lo, hi - step)
        Z = np.vstack([zz] + [zz + np.eye(len(zz))[k] * step[k] for k in range(len(zz))])
        R = residuals(Z)
        return ((R[1:] - R[0]) / step[:, None]).T

    try:
        res = least_squares(fun, z0, jac=jac, bounds=(lo, hi), max_nfev=20, x_scale="jac")
    except (ValueError, HbisError):
        return fit
    return fit_model(base, train, effects_at(res.x), fit.isolation, max_evaluations=0)


def _followed_ratios(base: BaseModel, d: IsolationData, effects: Sequence[AppliedEffect],
                     iso: IsolationParameters, seed: int, scheduler: Any = None) -> tuple[np.ndarray, int]:
    """(The searched ratios of test ``d`` that best fit it with ``effects`` held, the simulations
    run): :func:`fit_model` of the ratios alone (the effects frozen), one CMA-ES run of
    :data:`FOLLOW_EVALUATIONS` from ``iso``'s at a step of :data:`FOLLOW_SIGMA0` of their box.
    Where the ratios go when an effect they had absorbed is put in at a size that matters; a
    local least-squares descent from the absorbed ratios ends in another minimum of the
    oscillation's phase (docs/loop_release.md). Where ``iso`` makes no building with the effects
    (the mass its push force gives below the floors), its ratios are returned unsearched: the
    caller's batch walls the point off."""
    try:
        fit = fit_model(base, [d], [AppliedEffect(_frozen(a), {}) for a in effects], {d.test_id: iso},
                        max_evaluations=FOLLOW_EVALUATIONS, sigma0=FOLLOW_SIGMA0, seed=seed, scheduler=scheduler)
    except (ConfigError, ModelError):
        return np.asarray(iso.ratios[:len(SEARCHED)]), 0
    return np.asarray(fit.isolation[d.test_id].ratios[:len(SEARCHED)]), fit.evaluations


#: Budget and step (fraction of the ratios' box) of :func:`_followed_ratios`: the budget at which
#: the ratios reach the best fit from absorbed ones, whatever the step (docs/loop_release.md,
#: Probes of an absorbed effect).
FOLLOW_EVALUATIONS = 400
FOLLOW_SIGMA0 = 0.2


@dataclass(frozen=True)
class Diagnosis:
    """Result of :func:`diagnose_release_data` (errors are mean channel NRMSE in %).

    Attributes
    ----------
    base, final : ModelFit
    candidates : tuple of CandidateRecord
    error_before, error_after : float
        Training error of the refitted base and of the final model [%].
    heldout_error_before, heldout_error_after : float or None
        Held-out error of the refitted base and of the final model [%].
    heldout_before, heldout_after : dict
        Validation test → channel → NRMSE [%].
    heldout_isolation, heldout_isolation_before : dict
        Validation test → IsolationParameters under the final and the refitted base model.
    base_model : BaseModel
        What every model shares (superstructure, λ): with a fit's effects and a test's isolation
        it makes that test's building (:mod:`hbis.loop.release.export`).
    identified : dict
        Test → channel → NRMSE [%] of the identified model the loop starts from (stage 1, stage 2
        and the synthesis λ, nothing refitted), training and validation tests.
    force_residual_before, force_residual_after : dict
        Training test → IsolationForceResidual [kN].
    ambiguities : tuple of Ambiguity
    runner_up : tuple
        Per round with several accepted candidates: (name, margin): the held-out error's [pp], or
        without held-out data the BIC's.
    findings : tuple of Finding
        What the identification and the loop could not fit as the model assumes.
    pointer : Pointer
        Where the final residual sits, in physical terms.
    amplitude : dict
        ``{"u0_m": [...], "k0_m": [...], "slope_log_k0_log_u0": float or None}`` over all tests.
    wall_time_s : float
    base_model_before : BaseModel or None
        The model ``base`` was fitted with when the diagnosis re-identified the superstructure
        from corrected records (:func:`diagnose_release`); None: ``base_model``.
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
    heldout_isolation_before: dict[str, IsolationParameters]
    base_model: BaseModel
    identified: dict[str, dict[str, float]]
    force_residual_before: dict[str, IsolationForceResidual]
    force_residual_after: dict[str, IsolationForceResidual]
    ambiguities: tuple[Ambiguity, ...]
    runner_up: tuple
    findings: tuple[Finding, ...]
    pointer: Pointer
    amplitude: dict
    wall_time_s: float
    base_model_before: BaseModel | None = None

    @property
    def heldout_identified_error(self) -> float | None:
        """Mean held-out error of the identified model, before the loop [%]."""
        return _mean_error({t: e for t, e in self.identified.items() if t in self.heldout_before})

    @property
    def effects(self) -> tuple[AppliedEffect, ...]:
        """The effects the loop added (the base model's own refinements excluded)."""
        return self.final.added

    def _effect_dict(self, a: AppliedEffect) -> dict:
        """An added effect's JSON, ``also_families`` with the readings its fitted values add."""
        d = a.as_dict()
        for amb in self.ambiguities:
            if amb.names == (a.effect.name, a.effect.name) and amb.families[1] not in d["also_families"]:
                d["also_families"].append(amb.families[1])
        return d

    def as_dict(self) -> dict:
        """JSON-ready summary: effects with their family, errors before/after, candidates,
        ambiguities, findings, the pointer and the details."""
        return {
            "train": list(self.final.isolation),
            "validate": list(self.heldout_isolation),
            "model": self.final.label(),
            "base_refinement": [a.as_dict() for a in self.final.effects if a.effect.family == "base"],
            "effects": [self._effect_dict(a) for a in self.effects],
            "families": [a.effect.family for a in self.effects],
            "ambiguous": [a.as_dict() for a in self.ambiguities],
            "runner_up": [{"name": n, "margin": m, "margin_unit": "pp" if self.heldout_error_before is not None
                           else "BIC (no held-out data)"} for n, m in self.runner_up],
            "error_before": self.error_before,
            "error_after": self.error_after,
            "heldout_error_before": self.heldout_error_before,
            "heldout_error_after": self.heldout_error_after,
            "heldout_identified_error": self.heldout_identified_error,
            "identified_errors": self.identified,
            "candidates": [c.as_dict() for c in self.candidates],
            "findings": [f.as_dict() for f in self.findings],
            "unexplained": self.pointer.as_dict(),
            "train_errors": {"before": self.base.errors, "after": self.final.errors},
            "heldout_errors": {"before": self.heldout_before, "after": self.heldout_after},
            "isolation": {t: dict(zip(RATIOS, p.ratios)) | {"m": p.m, "mu": p.muN_m * p.m / p.N}
                          for t, p in {**self.final.isolation, **self.heldout_isolation}.items()},
            "isolation_units": {"k0_m": "1/s2", "k1_m": "1/s2", "Q_m": "m/s2", "muN_m": "m/s2", "zeta": "-",
                                "m": "t (from the push force)", "mu": "- (mu_max with velocity friction)"},
            "amplitude_dependence": self.amplitude,
            "error_unit": "NRMSE % = RMS(model - measured)/RMS(measured), mean over channels "
                          "(u_b, v_b and the absolute acceleration of every level)",
            "wall_time_s": self.wall_time_s,
        }


def _base_findings(base: BaseModel, start: Mapping[str, IsolationParameters]) -> list[Finding]:
    out = []
    masses = {t: iso.m for t, iso in start.items() if iso.m}
    if len(masses) > 1:
        light, heavy = min(masses, key=masses.get), max(masses, key=masses.get)
        spread = masses[heavy] / masses[light] - 1
        if spread > MASS_SPREAD_MAX:
            out.append(Finding("isolation", "mass",
                               f"the tests' masses from stage 1 span {masses[light]:.0f} t (test {light}) to "
                               f"{masses[heavy]:.0f} t (test {heavy}), {spread:.0%} on one building, more than "
                               f"twice the Augusta tests' scatter: stage 1 is biased on at least one (by an "
                               f"effect the model lacks, or by floors its rigid superstructure cannot follow), "
                               f"and with its ratios the mass its push force gives"))
    for t, iso in start.items():
        lam = base.lam_for(iso)
        if lam < base.lam:
            out.append(Finding("synthesis", "lambda",
                               f"test {t}: λ = {base.lam:.4g} would put {base.lam * base.superstructure.masses.sum():.1f} t "
                               f"on the floors, more than {FLOOR_SHARE_MAX:.0%} of the {iso.m:.1f} t its push force "
                               f"gives; λ cut to {lam:.4g} for this test"))
    return out


def shape_finding(rule: AcceptanceRule, before: float, shapes: Mapping[float, tuple[float, float]]
                  ) -> Finding | None:
    """What the refits of an added stiffening at other onset shapes say.

    ``shapes``: exponent → (training error, held-out error) [%], the model's own among them;
    ``before``: the refitted base's held-out error [%], which sets the drop ``rule`` counts as
    real. Where the training errors lie within that drop and the held-out errors spread by more,
    the training tests do not fix the shape, and the held-out error the diagnosis reports depends
    on an exponent it could not choose (docs/loop_release.md, *Large-strain stiffening*).
    """
    order = sorted(shapes)
    train = [shapes[n][0] for n in order]
    held = [shapes[n][1] for n in order]
    need = rule.required_drop(before)
    if max(train) - min(train) >= need or max(held) - min(held) <= need:
        return None
    listed = ", ".join(f"{n:g}" for n in order)
    return Finding("loop", "stiffening_shape", (
        f"the training tests do not fix the stiffening's onset shape: exponents {listed} fit them to "
        + ", ".join(f"{x:.2f}" for x in train) + " % and predict the held-out tests at "
        + ", ".join(f"{x:.2f}" for x in held) + f" % (the model keeps {STIFFENING_EXPONENT:g}); a training "
        "test pushed to another amplitude fixes it"))


def _stiffening_shapes(problem: ReleaseProblem, final: ModelFit, map_fits) -> dict[float, tuple[float, float]]:
    """Exponent → (training, held-out error) [%] of ``final`` and of the same model with its
    stiffening at each of :data:`OTHER_STIFFENING_EXPONENTS`, found as the loop found it: its probe
    from the model without it, its refit and its polish (one shape per ``map_fits`` item). Started
    from the accepted values instead, the refits stay near them: the other shapes' optima lie far
    in (κ, onset). The probe runs without the followed scan: the ratios it starts from were
    fitted with a stiffening in place, they did not absorb one (docs/loop_release.md)."""
    (stiff,) = [a for a in final.effects if a.effect.family == "rubber.stiffening"]
    without = dataclasses.replace(final, effects=tuple(a for a in final.effects if a is not stiff))

    def refit(n: float) -> tuple[float, tuple[float, float]] | None:
        shape = with_stiffening_exponent(stiff.effect, n)
        try:
            probe = probe_fit(problem.base, problem.train, without,
                              (*without.effects, AppliedEffect(shape, shape.start())), problem.settings,
                              absorbed=False)
            fit = problem.polish(problem.refit(without, shape, {}, probe))
            return n, (fit.error, problem.heldout(fit))
        except (ConfigError, ModelError):  # a shape that makes no building says nothing
            return None

    others = [r for r in map_fits(refit, OTHER_STIFFENING_EXPONENTS) if r is not None]
    return {STIFFENING_EXPONENT: (final.error, problem.heldout(final)), **dict(others)}


def bound_findings(fit: ModelFit) -> list[Finding]:
    """Findings of the added effects' parameters that ``fit`` pins to a bound of the library's
    range other than their null value: the records ask for more of the form than the library
    holds (another law of the family, or a second effect of it)."""
    out = []
    for a in fit.added:
        e = a.effect
        if not e.parameters:
            continue
        space = ParameterSpace(e.names, tuple(a.values[n] for n in e.names), tuple(p.lower for p in e.parameters),
                               tuple(p.upper for p in e.parameters), log_scale=tuple(p.log for p in e.parameters))
        for p, side in zip(e.parameters, space.on_bound(np.asarray(space.x0))):
            v = a.values[p.name]
            if side is None or (p.upper if side == "upper" else p.lower) == p.null:
                continue
            out.append(Finding("loop", f"{e.name}.{p.name}",
                               f"{e.name} ended with {p.name} = {v:.4g} {p.unit} on the {side} bound of "
                               f"its range [{p.lower:g}, {p.upper:g}]: the records ask for more of this form than "
                               "the library holds (another law of its family, or a second effect)"))
    return out


def refinement_findings(base: BaseModel, fit: ModelFit) -> list[Finding]:
    """A refinement of the base that the loop accepted (:func:`~hbis.loop.release.effects.
    superstructure_damping`): what stage 2 identified, and what the release tests ask for."""
    out = []
    for a in fit.effects:
        if a.effect.name == "superstructure_damping":
            z, g = float(base.superstructure.damping[0]), a.values["zeta1_factor"]
            out.append(Finding("superstructure", "zeta1",
                               f"stage 2's first-mode damping ratio {z:.2%} refitted on the release tests to "
                               f"{g * z:.2%} (x{g:.3f}): the 2-s window of stage 2 reads it within about a tenth "
                               "of itself; the error after includes the refit, later effects are judged with it"))
    return out


def default_library(train: Sequence[IsolationData], n_floors: int) -> tuple[ReleaseEffect, ...]:
    """The candidates of a diagnosis when none are given: :func:`release_library` of the channels
    compared on the first training test, for ``n_floors`` floors and the largest push of ``train``."""
    return release_library(compared_channels(train[0]), n_floors, max(abs(d.u0) for d in train))


def diagnose_release_data(
    base: BaseModel,
    train: Sequence[IsolationData],
    validate: Sequence[IsolationData] = (),
    start: Mapping[str, IsolationParameters] | None = None,
    *,
    library: Sequence[ReleaseEffect] | None = None,
    settings: ReleaseSettings = ReleaseSettings(),
    findings: Sequence[Finding] = (),
    effects: Sequence[AppliedEffect] = (),
    progress=None,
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
    settings : ReleaseSettings
    findings : sequence of Finding
        Findings of the identification the loop starts from (reported with its own).
    effects : sequence of AppliedEffect
        Effects the base model holds from the start, refitted with it from their values (the
        sensor effects a diagnosis found before its records were corrected and re-identified,
        :func:`diagnose_release`); reported among the added effects.
    progress : callable, optional
        ``progress(text)`` called at every step (probe, refit, polish).

    Returns
    -------
    Diagnosis
    """
    t0 = _time.perf_counter()
    say = progress or (lambda text: None)
    if not train:
        raise ConfigError("diagnosis: no training test")
    start = dict(start or {})
    missing = [d.test_id for d in (*train, *validate) if d.test_id not in start]
    if missing:
        raise ConfigError(f"diagnosis: no stage-1 start for test(s) {missing}")
    st = settings
    library = tuple(library if library is not None else default_library(train, base.superstructure.n_floors))
    neutral = (AppliedEffect(superstructure_scale(), {"scale": 1.0}), *effects)
    found = list(findings) + _base_findings(base, start)
    if not validate:
        found.append(Finding("split", "no held-out test", "no validation test: a candidate is accepted on "
                             "the BIC of the training fit alone, which a wrong family that lowers the "
                             "training misfit can pass; a second test of the building, held out, decides"))
    say("identified model")
    identified = {d.test_id: fit_model(base, [d], neutral, start, max_evaluations=0).errors[d.test_id]
                  for d in (*train, *validate)}
    start = {t: dataclasses.replace(p, zeta=0.0) for t, p in start.items()}  # SEARCHED: ζ held at 0
    say("base refit")
    base_fit = fit_model(base, train, neutral, start, max_evaluations=st.fit_evaluations, seed=st.seed,
                         scheduler=st.scheduler)
    problem = ReleaseProblem(base, train, validate, start, library, st, base_fit)
    held_base, held_iso_base = problem.heldout_detail(base_fit) if validate else ({}, {})
    workers = 1 if st.scheduler is not None else st.workers

    def map_fits(fn, items):
        return fork_map(fn, items, workers)

    rounds = run_rounds(problem, base_fit, rule=st.rule, top_k=st.top_k, min_score=st.min_score,
                        max_rounds=st.max_rounds, progress=say, map_fits=map_fits)
    final = rounds.final
    held_final, held_iso = problem.heldout_detail(final) if validate else ({}, {})
    if validate and any(a.effect.family == "rubber.stiffening" for a in final.added):
        say("stiffening shapes")
        shape = shape_finding(st.rule, _mean_error(held_base), _stiffening_shapes(problem, final, map_fits))
        found += [shape] if shape else []
    force_after = _force_residuals(base, final, train)
    say("pointer")
    pointer = point_at_residual(train, {d.test_id: model for d, _, model in problem.channels(final)}, force_after)
    every = {**final.isolation, **held_iso}
    u0 = {d.test_id: abs(d.u0) for d in (*train, *validate)}
    ids = sorted(every, key=lambda t: u0[t])
    slope = None
    if len({u0[t] for t in ids}) > 1:
        slope = float(np.polyfit(np.log([u0[t] for t in ids]), np.log([every[t].k0_m for t in ids]), 1)[0])
    amplitude = {"tests": ids, "u0_m": [u0[t] for t in ids], "k0_m": [every[t].k0_m for t in ids],
                 "slope_log_k0_log_u0": slope, "family": "rubber.amplitude"}
    return Diagnosis(
        base=base_fit, final=final, candidates=rounds.records,
        error_before=base_fit.error, error_after=final.error,
        heldout_error_before=_mean_error(held_base), heldout_error_after=_mean_error(held_final),
        heldout_before=held_base, heldout_after=held_final, heldout_isolation=held_iso,
        heldout_isolation_before=held_iso_base, base_model=base, identified=identified,
        force_residual_before=_force_residuals(base, base_fit, train), force_residual_after=force_after,
        ambiguities=rounds.ambiguities, runner_up=rounds.runner_up,
        findings=tuple(found + bound_findings(final) + refinement_findings(base, final)), pointer=pointer,
        amplitude=amplitude, wall_time_s=_time.perf_counter() - t0,
    )



#: Building mass [t] a diagnosis assumes when no test has a push force and none is given
#: (:func:`identify_base`): the start mass of stage 1's default search, whose stiffness and
#: strength bounds it then divides into ratio bounds. A release test fixes force-to-mass ratios only.
NOMINAL_MASS_T = float(DEFAULT_SEARCH["x0"]["m"])


def identify_base(records, *, runs: int = 1, superstructure_runs: int = 6, seed: int = 1, scheduler=None,
                  mass_t: float | None = None
                  ) -> tuple[BaseModel, dict[str, IsolationParameters], tuple[Finding, ...]]:
    """The identified model the loop starts from: the identification pipeline
    (:func:`hbis.identify.pipeline.identify_building`) on the first record, stage 1 on the others;
    every test's stage 1 refined on the flexible model (:func:`hbis.identify.synthesis.refine_isolation`):
    on a building whose floors move much, the rigid stage 1 is a start the loop's warm refits
    cannot leave (docs/loop_release.md, The whole chain on other buildings).

    Parameters
    ----------
    records : sequence of ProcessedRecord
        The first is used for the superstructure (a training test).
    runs : int
        IPOP-CMA-ES runs of stage 1 (only a warm start: the loop refits the isolation); a test
        whose stage 1 ends with a parameter other than ζ on a bound is repeated with
        :data:`RETRY_RUNS` runs (reported as a finding).
    superstructure_runs : int
        IPOP-CMA-ES runs of stage 2 (docs/loop_release.md: fewer runs can leave the third mode
        on its bound).
    scheduler
        Dask scheduler of the searches (None: serial).
    mass_t : float, optional
        Building mass [t] of the tests without a push force (load cell); without it they take
        the mass of the first test that has one, and if none has, :data:`NOMINAL_MASS_T`. Each
        case is a finding; a test with a push force takes its mass from it.

    Returns
    -------
    (BaseModel, {test id: IsolationParameters}, findings of the identification, but none on the
    stage-1 parameters the loop does not use, :data:`UNUSED`)
    """
    found: list[Finding] = []
    start: dict[str, IsolationParameters] = {}

    def stage1(pr, m: float | None) -> IsolationParameters:
        d = isolation_data(pr)
        r1 = _retrying(lambda n: identify_isolation(d.disp, d.vel, d.dt, d.u0, push_force_kN=d.push_force_kN,
                                                    mass_t=m, runs=n, seed=seed, scheduler=scheduler,
                                                    progress=False),
                       lambda r: r.on_bound, d.test_id, runs, found)
        found.extend(Finding("isolation", name, f"test {d.test_id}: stage 1's {name} ended on its {side} bound")
                     for name, side in r1.on_bound.items() if name not in UNUSED)
        return r1.parameters

    pushed = [pr for pr in records if isolation_data(pr).push_force_kN is not None]
    has_push = {pr.test_id for pr in pushed}
    unpushed = [pr.test_id for pr in records if pr.test_id not in has_push]
    mass = mass_t
    if mass is None and pushed and records[0].test_id not in has_push:  # another test's mass, identified first
        start[pushed[0].test_id] = stage1(pushed[0], None)
        mass = start[pushed[0].test_id].m
    if unpushed:
        how = (f"the given {mass_t:.1f} t" if mass_t is not None else
               f"the mass of test {pushed[0].test_id}'s push force" if pushed else
               f"an assumed {NOMINAL_MASS_T:.0f} t (stage 1's default start mass): no test has one, and every mass "
               "and force of the diagnosis scales with it; give the mass with --mass")
        found.append(Finding("isolation", "push_force", f"test(s) {', '.join(unpushed)} without a push force "
                             f"(load cell): the mass is {how}"))
    first_mass = None if records[0].test_id in has_push else (mass if mass is not None else NOMINAL_MASS_T)
    first = _retrying(lambda n: identify_building(records[0], isolation_runs=n, superstructure_runs=superstructure_runs,
                                                  refine=True, seed=seed, scheduler=scheduler, progress=False,
                                                  mass_t=first_mass),
                      lambda r: r.isolation.on_bound, records[0].test_id, runs, found)
    start[first.test_id] = first.isolation_final.parameters
    found += [f for f in first.findings if not (f.stage == "isolation" and f.what in UNUSED)]
    if mass is None:
        mass = first.isolation_final.parameters.m
    superstructure, lam = first.superstructure.model, first.synthesis.lam

    def refined(pr, iso: IsolationParameters) -> IsolationParameters:
        d = isolation_data(pr)
        try:
            return refine_isolation(iso, superstructure, lam, disp=d.disp, vel=d.vel, dt=d.dt, u0=d.u0,
                                    push_force_kN=d.push_force_kN, seed=seed, scheduler=scheduler).parameters
        except HbisError as exc:
            found.append(Finding("refinement", "isolation", f"test {pr.test_id}: the flexible refit failed ({exc}); "
                                 "its rigid stage 1 is kept"))
            return iso

    for pr in records[1:]:
        rigid = start.get(pr.test_id) or stage1(pr, None if pr.test_id in has_push else mass)
        start[pr.test_id] = refined(pr, rigid)
    start = {pr.test_id: start[pr.test_id] for pr in records}  # in the records' order
    return BaseModel(superstructure, lam), start, tuple(found)


#: IPOP-CMA-ES runs of stage 1 when the loop's first runs end with a parameter other than ζ on a
#: bound of the search (ζ at zero is a common optimum): such a warm start is a local optimum that
#: the loop's warm refits cannot leave (a 250-Hz record: k0, Q and m on their bounds, misfit 0.72
#: against 0.017; docs/loop_release.md).
RETRY_RUNS = 4


def _retrying(search, on_bound, test_id: str, runs: int, found: list):
    """``search(runs)``, repeated with :data:`RETRY_RUNS` runs (a finding appended to ``found``)
    when ``on_bound(result)`` holds a stage-1 parameter the loop uses (not one of :data:`UNUSED`)."""
    result = search(runs)
    bounds = on_bound(result)
    if runs < RETRY_RUNS and set(bounds) - UNUSED:
        where = ", ".join(f"{k} ({side})" for k, side in bounds.items())
        found.append(Finding("isolation", "restart", f"test {test_id}: stage 1 with {runs} run(s) ended on "
                                                     f"the bounds of {where}; repeated with {RETRY_RUNS} runs, "
                                                     "the best kept"))
        result = search(RETRY_RUNS)
    return result


def default_split(u0: Mapping[str, float], train: Sequence[str] | None,
                  validate: Sequence[str] | None) -> tuple[list[str], list[str]]:
    """Training and validation ids (:func:`hbis.loop.core.split_tests`): by default the largest
    push trains, the next validates."""
    def by_push(ids: list[str]) -> tuple[list[str], list[str]]:
        order = sorted(ids, key=lambda t: -abs(u0[t]))
        return order[:1], order[1:2]

    return split_tests(list(u0), train, validate, by_push)


def sensor_hypotheses(d: Diagnosis, library: Sequence[ReleaseEffect], raw_channels
                      ) -> list[tuple[AppliedEffect, ...]]:
    """Sets of sensor effects on raw record channels (``raw_channels``) to correct the records for
    before they are identified again (:func:`diagnose_release`): those ``d`` added, and the sensor
    candidate that passed the acceptance rule but was not added (``runner-up``) with the lowest
    held-out error, at its refitted values. A gain on a floor channel distorts stage 2, which fits
    that channel: judged on the distorted superstructure the right candidate can lose to an effect
    that frees the modes (a DOF), or be added after it at a fraction of its size; only the records
    corrected and identified again show what each is worth (docs/loop_release.md, A sensor found)."""
    out = []
    added = tuple(a for a in d.effects if a.effect.sense is not None and a.effect.channel in raw_channels)
    if added:
        out.append(added)
    by_name = {e.name: e for e in library}
    rivals = [c for c in d.candidates if c.status == "runner-up" and c.name in by_name
              and by_name[c.name].sense is not None and by_name[c.name].channel in raw_channels
              and c.heldout_error is not None]
    if rivals:
        best = min(rivals, key=lambda c: c.heldout_error)
        out.append((AppliedEffect(by_name[best.name], dict(best.parameters)),))
    return out


def reidentified(first: Diagnosis, second: Diagnosis, sensors: Sequence[SensorEffect]) -> Diagnosis:
    """The diagnosis after a re-identification (:func:`diagnose_release`): ``second`` (the loop
    again, on the stages identified from the records corrected for ``sensors``, the sensor effects
    of ``first`` held in its base) with the errors before, the candidates and the findings of
    ``first`` before its own, when its final error is the lower (held-out, or training without
    held-out tests); otherwise ``first`` with that measured as a finding."""
    def final(d: Diagnosis) -> float:
        return d.heldout_error_after if d.heldout_error_after is not None else d.error_after

    which = ", ".join(f"{s.channel} (gain {s.gain:.4g}, lag {1e3 * s.lag_s:.3g} ms, offset {s.offset:.3g})"
                      for s in sensors)
    kind = "held-out" if first.heldout_error_after is not None else "training"
    if not final(second) < final(first):
        return dataclasses.replace(first, findings=first.findings + (Finding(
            "identification", "reidentified", f"the records corrected for {which} and identified again: the "
            f"loop on them ends at a {kind} error of {final(second):.2f} % against {final(first):.2f} %; not kept"),))
    last = max((c.round for c in first.candidates), default=0)
    return dataclasses.replace(
        second, base=first.base, error_before=first.error_before, heldout_error_before=first.heldout_error_before,
        heldout_before=first.heldout_before, heldout_isolation_before=first.heldout_isolation_before,
        identified=first.identified, force_residual_before=first.force_residual_before,
        candidates=first.candidates + tuple(dataclasses.replace(c, round=c.round + last) for c in second.candidates),
        ambiguities=first.ambiguities + second.ambiguities, runner_up=first.runner_up + second.runner_up,
        findings=first.findings + (Finding(
            "identification", "reidentified", f"the records corrected for {which} and identified again, the "
            f"sensor effects held in the base: {kind} error {final(first):.2f} → {final(second):.2f} % "
            f"(rounds from {last + 1} on)"),) + second.findings,
        base_model_before=first.base_model)


def diagnose_release(dataset: str | Path, train: Sequence[str] | None = None, validate: Sequence[str] | None = None,
                     *, seed: int = 1, runs: int = 1, superstructure_runs: int = 6, scheduler=None,
                     progress: bool | None = None, settings: ReleaseSettings | None = None,
                     mass_t: float | None = None, **options) -> Diagnosis:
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
    scheduler
        Dask scheduler of the identification's searches and of the loop's refits (None: serial,
        in this process; ``"local"``: the identification in this process too, whose one-run
        searches are too small for Dask's threads to pay, and the loop's probes and refits in
        forked processes, one per CPU (:attr:`ReleaseSettings.workers`); an address or
        ``"processes"``: both on that cluster).
    progress : bool, optional
        A progress bar on stderr (None: when stderr is a terminal).
    settings : ReleaseSettings, optional
        Budgets and decisions (default :class:`ReleaseSettings` with ``seed``).
    mass_t : float, optional
        Building mass [t] of the tests without a push force (:func:`identify_base`).
    **options
        Passed to :func:`diagnose_release_data`.

    Returns
    -------
    Diagnosis
    """
    from tqdm.auto import tqdm

    t0 = _time.perf_counter()
    records = {pr.test_id: pr for pr in load_processed(dataset)}
    train, validate = default_split({t: pr.record.u0_m for t, pr in records.items()}, train, validate)
    bar = tqdm(desc="hbis diagnose", unit="step", disable=None if progress is None else not progress, leave=False)

    def say(text: str) -> None:
        bar.set_postfix_str(text, refresh=False)
        bar.update()

    try:
        say("identification")
        loop_scheduler = None if scheduler in (None, "local") else scheduler
        settings = settings or ReleaseSettings(seed=seed, scheduler=loop_scheduler,
                                               workers=None if scheduler == "local" else 1)

        def diagnose(identified_from: Mapping[str, Any], effects: Sequence[AppliedEffect] = ()) -> Diagnosis:
            """The loop on the raw records from the base identified on ``identified_from``."""
            base, start, found = identify_base([identified_from[t] for t in (*train, *validate)], runs=runs,
                                               superstructure_runs=superstructure_runs, seed=seed,
                                               scheduler=loop_scheduler, mass_t=mass_t)
            return diagnose_release_data(base, [isolation_data(records[t]) for t in train],
                                         [isolation_data(records[t]) for t in validate], start, settings=settings,
                                         findings=found, effects=effects, progress=say, **options)

        d = diagnose(records)
        library = options.get("library")
        if library is None:  # the candidates diagnose_release_data took
            library = default_library([isolation_data(records[t]) for t in train], d.base_model.superstructure.n_floors)
        for held in sensor_hypotheses(d, library, records[train[0]].record.data):
            sensors = sensor_model(held)
            say("re-identification")
            try:
                d2 = diagnose({t: corrected(pr, [s for s in sensors if s.channel in pr.record.data])
                               for t, pr in records.items()}, held)
            except HbisError as exc:  # the first diagnosis stands; what stopped the second is a finding
                d = dataclasses.replace(d, findings=d.findings + (Finding(
                    "identification", "reidentified", f"the records corrected for the sensor effects found could "
                    f"not be identified again: {exc}"),))
            else:
                d = reidentified(d, d2, sensors)
    finally:
        bar.close()
    return dataclasses.replace(d, wall_time_s=_time.perf_counter() - t0)
