"""The loop: residual → candidate ranking → augmented model → held-out error, repeated.

Device-test datasets (stroke imposed, force measured). One round:

1. **Residual** of the current model on the fitted windows of the training records.
2. **Ranking.** Every candidate effect of the library not yet in the model is probed: the model
   with the effect at ``n_probes`` points of its parameter box (a Sobol sample plus its start
   value), the other parameters at their current values. The *feature* of a probe is the change
   of the model force it causes; the candidate's score is the largest fraction of the residual
   variance a regression of the residual on one feature explains (the squared correlation).
3. **Fit** of the ``top_k`` leading candidates: CMA-ES (:func:`hbis.identify.cmaes.minimize`)
   warm-started at the current parameters and the best probe.
4. **Decision.** A candidate is accepted only if the error on held-out data — time windows of
   the training records that the fit never saw — drops by more than ``margin`` (relative) *and*
   the BIC, computed with the effective number of independent samples of the residual, drops
   too; of several such candidates the one with the lowest held-out error wins (a wrong family
   can lower the error a little too). The loop repeats until no candidate is accepted.

The validation records (another test) are never used in these decisions: they give
``heldout_error_before`` / ``heldout_error_after``. Finally the residual left is regressed
sparsely (STLSQ) on generic state features (:func:`hbis.loop.residuals.generic_features`), to
point at structure no candidate explains, and correlated with the measured auxiliary inputs.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import qmc

from hbis.errors import ConfigError
from hbis.identify.cmaes import ParameterSpace, minimize
from hbis.loop.device_models import DeviceInput, device_input
from hbis.loop.effects import DataScales, DeviceModel, Effect, device_library
from hbis.loop.residuals import aux_correlation, generic_features, reversal_state

__all__ = [
    "DeviceCase",
    "device_case",
    "holdout_mask",
    "Fit",
    "fit_device_model",
    "case_errors",
    "force_residual",
    "STATE_WINDOW_FRACTION",
    "estimate_initial_state",
    "Validation",
    "validate_fit",
    "baselines",
    "CandidateScore",
    "score_candidates",
    "information_criteria",
    "effective_samples",
    "SparseStructure",
    "sparse_structure",
    "CandidateRecord",
    "Diagnosis",
    "diagnose_device",
]


@dataclass(frozen=True)
class DeviceCase:
    """One device record prepared for the loop.

    Attributes
    ----------
    name : str
    inp : DeviceInput
    force : ndarray, shape (n,)
        Measured force [kN].
    fit_mask : ndarray of bool, shape (n,)
        Samples the fit may use; the others are the held-out windows of the decisions.
    """

    name: str
    inp: DeviceInput
    force: np.ndarray
    fit_mask: np.ndarray

    def __post_init__(self) -> None:
        f = np.asarray(self.force, dtype=float)
        if f.shape != self.inp.u.shape or not np.all(np.isfinite(f)):
            raise ConfigError(f"DeviceCase {self.name!r}: force must be finite with the stroke's shape "
                              f"{self.inp.u.shape}, got {f.shape}")
        m = np.asarray(self.fit_mask, dtype=bool)
        if m.shape != f.shape:
            raise ConfigError(f"DeviceCase {self.name!r}: fit_mask shape {m.shape} != {f.shape}")
        object.__setattr__(self, "force", f)
        object.__setattr__(self, "fit_mask", m)


def holdout_mask(n: int, n_blocks: int = 6, held: Sequence[int] = (1, 4)) -> np.ndarray:
    """Fit mask that holds out contiguous blocks ``held`` of ``n_blocks`` equal blocks (True = fit)."""
    if n_blocks < 2 or any(not 0 <= b < n_blocks for b in held):
        raise ConfigError(f"holdout_mask: blocks {held} not in 0..{n_blocks - 1}")
    block = np.minimum(np.arange(n) * n_blocks // n, n_blocks - 1)
    return ~np.isin(block, list(held))


def device_case(record, aux_channels: Sequence[str] = (), *, hold_out: bool = True) -> DeviceCase:
    """DeviceCase of a :class:`hbis.io.records.DeviceTestRecord`; windows held out if ``hold_out``."""
    inp = device_input(record, tuple(aux_channels))
    mask = holdout_mask(inp.n) if hold_out else np.ones(inp.n, dtype=bool)
    return DeviceCase(record.test_id, inp, record.force_kN, mask)


def _rows(names: Sequence[str], X: np.ndarray) -> dict[str, np.ndarray]:
    return {n: X[:, i] for i, n in enumerate(names)}


def _space(model: DeviceModel, scales: DataScales, start: Mapping[str, float] | None, sigma0: float
           ) -> ParameterSpace:
    lo, hi, x0, logs, units = [], [], [], [], []
    for p in model.parameters:
        a, b, s = p.bounds(scales)
        s = float(np.clip((start or {}).get(p.name, s), a, b))
        lo.append(a), hi.append(b), x0.append(s), logs.append(p.log), units.append(p.unit)
    return ParameterSpace(model.names, x0, lo, hi, sigma0=sigma0, units=tuple(units), log_scale=tuple(logs))


def _sse(model: DeviceModel, x: Mapping[str, np.ndarray], cases: Sequence[DeviceCase], which: str
         ) -> tuple[np.ndarray, float]:
    """Squared error summed over the cases' ``which`` samples ('fit', 'held', 'all'), and the energy."""
    sse, energy = 0.0, 0.0
    for c in cases:
        m = c.fit_mask if which == "fit" else ~c.fit_mask if which == "held" else slice(None)
        F = model.simulate(x, c.inp)
        sse = sse + np.sum((F[:, m] - c.force[m]) ** 2, axis=1)
        energy += float(np.sum(c.force[m] ** 2))
    return np.asarray(sse), energy


@dataclass(frozen=True)
class Fit:
    """A device model fitted to training records.

    Attributes
    ----------
    model : DeviceModel
    params : dict[str, float]
    fit_error, held_error : float
        Pooled NRMSE [%] over the fitted and over the held-out windows of the training records.
    sse_fit : float
        Squared error over the fitted windows [kN²].
    n_fit : int
        Number of fitted samples.
    evaluations : int
    """

    model: DeviceModel
    params: dict[str, float]
    fit_error: float
    held_error: float
    sse_fit: float
    n_fit: int
    evaluations: int

    @property
    def k(self) -> int:
        return len(self.params)


class _Objective:
    """Pooled normalised squared error on the fitted windows (picklable for a Dask scheduler)."""

    def __init__(self, model: DeviceModel, cases: Sequence[DeviceCase]):
        self.model, self.cases = model, tuple(cases)
        self.energy = _sse(model, {n: np.array([p.start]) for n, p in
                                   zip(model.names, model.parameters)}, self.cases, "fit")[1]

    def __call__(self, X: np.ndarray) -> np.ndarray:
        return _sse(self.model, _rows(self.model.names, X), self.cases, "fit")[0] / self.energy


def fit_device_model(model: DeviceModel, cases: Sequence[DeviceCase], scales: DataScales, *,
                     start: Mapping[str, float] | None = None, seed: int = 1, runs: int = 2,
                     max_evaluations: int = 3000, sigma0: float = 0.2) -> Fit:
    """Fit ``model`` to the fitted windows of ``cases`` with IPOP-CMA-ES.

    Parameters
    ----------
    start : mapping, optional
        Warm start (values outside the bounds are clipped in); the effects' start values otherwise.
    runs, max_evaluations, sigma0 :
        IPOP runs, evaluation budget per run, initial step as a fraction of each bound range.
    """
    if not cases:
        raise ConfigError("fit_device_model: no training case")
    space = _space(model, scales, start, sigma0)
    objective = _Objective(model, cases)
    res = minimize(objective, space, runs=runs, seed=seed, scheduler=None, progress=False,
                   options={"maxfevals": max_evaluations, "tolfun": 1e-9, "tolx": 1e-6})
    params = dict(zip(space.names, (float(v) for v in res.best_x)))
    x = {n: np.array([v]) for n, v in params.items()}
    sse_fit, e_fit = _sse(model, x, cases, "fit")
    sse_held, e_held = _sse(model, x, cases, "held")
    n_fit = int(sum(c.fit_mask.sum() for c in cases))
    held = 100 * float(np.sqrt(sse_held[0] / e_held)) if e_held > 0 else float("nan")
    return Fit(model, params, 100 * float(np.sqrt(sse_fit[0] / e_fit)), held, float(sse_fit[0]), n_fit,
               res.evaluations)


def case_errors(model: DeviceModel, params: Mapping[str, float], cases: Sequence[DeviceCase],
                which: str = "all", states: Mapping[str, Mapping[str, float]] | None = None
                ) -> dict[str, float]:
    """NRMSE [%] of the force, per case, over its ``which`` samples ('all', 'fit' or 'held').

    ``states[case.name]`` optionally gives the initial state (:data:`STATE_PARAMETERS`) of a case.
    """
    out = {}
    for c in cases:
        x = {n: np.array([v]) for n, v in {**params, **(states or {}).get(c.name, {})}.items()}
        sse, energy = _sse(model, x, [c], which)
        out[c.name] = 100 * float(np.sqrt(sse[0] / energy))
    return out


#: Fraction of a validation record, from its start, that fixes the initial internal state.
STATE_WINDOW_FRACTION = 0.1


def _state_window(case: DeviceCase, window_fraction: float = STATE_WINDOW_FRACTION) -> int:
    return max(int(window_fraction * case.inp.n), 3)


def estimate_initial_state(model: DeviceModel, params: Mapping[str, float], case: DeviceCase,
                           half_range_m: float, window_fraction: float = STATE_WINDOW_FRACTION
                           ) -> dict[str, float]:
    """Initial internal state of a record from the first ``window_fraction`` of its samples.

    For the element core (backlash, elasto-plastic elements) the state is the initial slider
    position ``p0_m``: where in its backlash and how loaded the device sits when the record
    starts, searched over ±``half_range_m``; for Bouc–Wen, LuGre and Dahl it is the normalised
    hysteretic variable ``z0`` in [−1, 1]. It is found by a grid search (401 points, then 201
    around the best) minimising the force error over the window only, the device parameters
    fixed. The Coulomb slider has no such state and returns ``{}``.
    """
    name = model.state_parameter
    if name is None:
        return {}
    n_w = _state_window(case, window_fraction)
    inp = DeviceInput(case.inp.u[:n_w], case.inp.dt, {k: v[:n_w] for k, v in case.inp.aux.items()})
    span = half_range_m if name == "p0_m" else 1.0
    grid = np.linspace(-span, span, 401)
    for _ in range(2):
        x = {n: np.full(grid.size, v) for n, v in params.items()}
        x[name] = grid
        err = np.sum((model.simulate(x, inp) - case.force[:n_w]) ** 2, axis=1)
        best = float(grid[int(np.argmin(err))])
        step = grid[1] - grid[0]
        grid = np.clip(np.linspace(best - step, best + step, 201), -span, span)
    return {name: best}


@dataclass(frozen=True)
class Validation:
    """Errors of a fitted model on validation records.

    Attributes
    ----------
    states : dict[str, dict[str, float]]
        Per record, the initial state estimated from its first window (empty: none to estimate).
    errors, errors_unloaded : dict[str, float]
        Per record, NRMSE [%] over the whole record, from the estimated and the unloaded state.
    errors_after_window : dict[str, float]
        Per record, NRMSE [%] from the estimated state over the samples after the window that
        fixed it (data the state estimate never saw).
    """

    states: dict[str, dict[str, float]]
    errors: dict[str, float]
    errors_unloaded: dict[str, float]
    errors_after_window: dict[str, float]


def validate_fit(fit: "Fit", cases: Sequence[DeviceCase], scales: DataScales) -> Validation:
    """Errors of ``fit`` on ``cases`` (other tests), initial state estimated and unloaded."""
    states = {c.name: estimate_initial_state(fit.model, fit.params, c, scales.stroke_m) for c in cases}
    after = {}
    for c in cases:
        n_w = _state_window(c)
        x = {n: np.array([v]) for n, v in {**fit.params, **states[c.name]}.items()}
        F = fit.model.simulate(x, c.inp)[0]
        after[c.name] = 100 * float(np.sqrt(np.mean((F[n_w:] - c.force[n_w:]) ** 2) / np.mean(c.force[n_w:] ** 2)))
    return Validation(states, case_errors(fit.model, fit.params, cases, states=states),
                      case_errors(fit.model, fit.params, cases), after)


def force_residual(model: DeviceModel, params: Mapping[str, float], case: DeviceCase) -> np.ndarray:
    """Measured minus model force [kN] over the whole case."""
    x = {n: np.array([params[n]]) for n in model.names}
    return case.force - model.simulate(x, case.inp)[0]


@dataclass(frozen=True)
class CandidateScore:
    """How much of the residual a candidate can explain.

    Attributes
    ----------
    effect : Effect
    score : float
        Largest squared correlation of the residual with the force change of one probe, in [0, 1].
    probe : dict[str, float]
        The new parameters of that probe (warm start of the fit).
    """

    effect: Effect
    score: float
    probe: dict[str, float]


def score_candidates(model: DeviceModel, params: Mapping[str, float], cases: Sequence[DeviceCase],
                     scales: DataScales, library: Sequence[Effect], *, n_probes: int = 16, seed: int = 0
                     ) -> list[CandidateScore]:
    """Score every candidate of ``library`` not already in ``model``, best first (see module doc)."""
    r = np.concatenate([force_residual(model, params, c)[c.fit_mask] for c in cases])
    base = np.concatenate([c.force[c.fit_mask] for c in cases]) - r
    rr = float(r @ r)
    out = []
    for effect in library:
        if model.has(effect):
            continue
        aug = model.with_effect(effect)
        new = [p for p in aug.parameters if p.name not in params]
        if not new:
            continue
        unit = qmc.Sobol(len(new), scramble=True, seed=seed).random(n_probes)
        probes = np.empty((n_probes + 1, len(new)))
        for j, p in enumerate(new):
            lo, hi, st = p.bounds(scales)
            probes[0, j] = st
            probes[1:, j] = (np.exp(np.log(lo) + unit[:, j] * np.log(hi / lo)) if p.log
                             else lo + unit[:, j] * (hi - lo))
        x = {n: np.full(len(probes), v) for n, v in params.items() if n in aug.names}
        x.update({p.name: probes[:, j] for j, p in enumerate(new)})
        for p in aug.parameters:  # parameters of the model that the new core does not reuse
            x.setdefault(p.name, np.full(len(probes), p.bounds(scales)[2]))
        Fa = np.concatenate([aug.simulate(x, c.inp)[:, c.fit_mask] for c in cases], axis=1)
        feat = Fa - base[None, :]
        ff = np.einsum("ij,ij->i", feat, feat)
        with np.errstate(invalid="ignore", divide="ignore"):
            r2 = np.where(ff > 0, (feat @ r) ** 2 / (ff * rr), 0.0)
            r2 = np.where(feat @ r > 0, r2, 0.0)  # the effect must move the force toward the data
        best = int(np.argmax(r2))
        out.append(CandidateScore(effect, float(r2[best]), {p.name: float(probes[best, j])
                                                             for j, p in enumerate(new)}))
    return sorted(out, key=lambda s: -s.score)


def effective_samples(residual: np.ndarray) -> float:
    """Number of independent samples of a residual: n divided by its autocorrelation length.

    The length is the first lag at which the autocorrelation (FFT estimate) falls below zero.
    """
    r = np.asarray(residual, dtype=float) - np.mean(residual)
    n = r.size
    spec = np.fft.rfft(r, 2 * n)
    acf = np.fft.irfft(spec * np.conj(spec))[:n]
    if acf[0] <= 0:
        return float(n)
    neg = np.flatnonzero(acf <= 0)
    lag = int(neg[0]) if neg.size else n
    return max(float(n) / max(lag, 1), 1.0)


def information_criteria(sse: float, n: int, k: int, n_eff: float) -> tuple[float, float]:
    """AIC and BIC of a Gaussian residual, counted with ``n_eff`` independent samples.

    ``AIC = n_eff ln(SSE/n) + 2k``, ``BIC = n_eff ln(SSE/n) + k ln n_eff``.
    """
    ll = n_eff * np.log(sse / n)
    return float(ll + 2 * k), float(ll + k * np.log(n_eff))


@dataclass(frozen=True)
class SparseStructure:
    """Sparse regression of a residual on generic state features (STLSQ).

    Attributes
    ----------
    terms : dict[str, float]
        Non-zero coefficients [kN per unit-RMS feature], largest first.
    explained : float
        Fraction of the residual variance the terms explain.
    """

    terms: dict[str, float]
    explained: float


def sparse_structure(names: Sequence[str], Theta: np.ndarray, residual: np.ndarray, *,
                     threshold: float = 0.1, iterations: int = 10) -> SparseStructure:
    """Sequentially thresholded least squares (the SINDy regression) of ``residual`` on ``Theta``.

    Coefficients below ``threshold`` times the residual's RMS are dropped and the rest refitted,
    until the support stops changing. Columns of ``Theta`` should have unit RMS.
    """
    r = np.asarray(residual, dtype=float)
    scale = float(np.sqrt(np.mean(r**2))) or 1.0
    active = np.ones(Theta.shape[1], dtype=bool)
    coef = np.zeros(Theta.shape[1])
    for _ in range(iterations):
        coef[:] = 0.0
        if not active.any():
            break
        coef[active] = np.linalg.lstsq(Theta[:, active], r, rcond=None)[0]
        keep = np.abs(coef) >= threshold * scale
        if np.array_equal(keep, active):
            break
        active = keep
    coef[~active] = 0.0
    left = r - Theta @ coef
    order = np.argsort(-np.abs(coef))
    terms = {names[i]: float(coef[i]) for i in order if coef[i] != 0}
    return SparseStructure(terms, float(1 - (left @ left) / (r @ r)) if r @ r > 0 else 0.0)


@dataclass(frozen=True)
class CandidateRecord:
    """What the loop did with one candidate in one round.

    Attributes
    ----------
    name : str
    round : int
    score : float
    decision : str
        'accepted', 'rejected: ...' (with the numbers), or 'not fitted: ...'.
    held_error : float or None
        Held-out-window NRMSE [%] of the model with the candidate, if fitted.
    delta_bic : float or None
    params : dict[str, float]
    """

    name: str
    round: int
    score: float
    decision: str
    held_error: float | None = None
    delta_bic: float | None = None
    params: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Diagnosis:
    """Outcome of :func:`diagnose_device`.

    Attributes
    ----------
    base, final : Fit
    history : tuple of Fit
        The accepted models in order (base first).
    candidates : tuple of CandidateRecord
    error_before, error_after : float
        Mean NRMSE [%] of the force over the whole training records, base and final model.
    heldout_error_before, heldout_error_after : float or None
        Mean NRMSE [%] over the whole validation records (None without validation records), each
        record started from the initial state :func:`estimate_initial_state` finds in its first
        :data:`STATE_WINDOW_FRACTION` (models without an internal state start unloaded).
    train_errors, validate_errors : dict[str, dict[str, float]]
        Per model label, per record (validation: initial state estimated as above).
    validate_errors_unloaded : dict[str, dict[str, float]]
        The same with every record started unloaded (p0 = 0, z0 = 0).
    validate_errors_after_window : dict[str, dict[str, float]]
        The same from the estimated state, over the samples after the window that fixed it.
    validate_states : dict[str, dict[str, dict[str, float]]]
        Per model label, per validation record, the estimated initial state.
    sparse : SparseStructure
        Structure left in the final training residual.
    aux_correlation : dict[str, dict[str, float]]
        Correlation of the base and of the final residual with each measured input.
    scales : DataScales
        Scales of the training data (the effects' bounds).
    wall_time_s : float
    """

    base: Fit
    final: Fit
    history: tuple[Fit, ...]
    candidates: tuple[CandidateRecord, ...]
    error_before: float
    error_after: float
    heldout_error_before: float | None
    heldout_error_after: float | None
    train_errors: dict[str, dict[str, float]]
    validate_errors: dict[str, dict[str, float]]
    validate_errors_unloaded: dict[str, dict[str, float]]
    validate_errors_after_window: dict[str, dict[str, float]]
    validate_states: dict[str, dict[str, dict[str, float]]]
    sparse: SparseStructure
    aux_correlation: dict[str, dict[str, float]]
    scales: DataScales
    wall_time_s: float

    @property
    def effects(self) -> tuple[Effect, ...]:
        return self.final.model.effects


def baselines(train: Sequence[DeviceCase], validate: Sequence[DeviceCase], scales: DataScales,
              effects: Sequence[Sequence[Effect]], *, seed: int = 1, runs: int = 2,
              max_evaluations: int = 3000) -> list[tuple[Fit, Validation]]:
    """Fit the models a user tries first (base + each effect tuple) and validate each one."""
    out = []
    for effs in effects:
        f = fit_device_model(DeviceModel(tuple(effs)), train, scales, seed=seed, runs=runs,
                             max_evaluations=max_evaluations)
        out.append((f, validate_fit(f, validate, scales)))
    return out


def _mean(d: Mapping[str, float]) -> float:
    return float(np.mean(list(d.values())))


def _residual_all(fit: Fit, cases: Sequence[DeviceCase]) -> np.ndarray:
    return np.concatenate([force_residual(fit.model, fit.params, c) for c in cases])


def _decide(current: Fit, cand: Fit, n_eff: float, margin: float) -> tuple[bool, float, str]:
    _, bic0 = information_criteria(current.sse_fit, current.n_fit, current.k, n_eff)
    _, bic1 = information_criteria(cand.sse_fit, cand.n_fit, cand.k, n_eff)
    dbic = bic1 - bic0
    drop = 1 - cand.held_error / current.held_error
    if drop <= margin:
        return False, dbic, (f"rejected: held-out {current.held_error:.2f} -> {cand.held_error:.2f} % "
                             f"({100 * drop:.1f} % drop <= {100 * margin:.0f} % margin)")
    if dbic >= 0:
        return False, dbic, f"rejected: BIC rises by {dbic:.1f}"
    return True, dbic, (f"accepted: held-out {current.held_error:.2f} -> {cand.held_error:.2f} %, "
                        f"BIC {dbic:+.1f}")


def diagnose_device(train: Sequence[DeviceCase], validate: Sequence[DeviceCase] = (), *,
                    library: Sequence[Effect] | None = None, top_k: int = 4, margin: float = 0.05,
                    max_rounds: int = 6, seed: int = 1, max_evaluations: int = 3000, runs: int = 2
                    ) -> Diagnosis:
    """Run the loop on device records (see the module docstring).

    Parameters
    ----------
    train : sequence of DeviceCase
        Fitted on their ``fit_mask`` samples; decisions on the other samples.
    validate : sequence of DeviceCase
        Other tests, used only for the reported held-out errors.
    library : sequence of Effect, optional
        Candidates; :func:`hbis.loop.effects.device_library` (stroke only) by default.
    top_k : int
        Leading candidates fitted per round.
    margin : float
        Relative drop of the held-out-window error a candidate must exceed.
    """
    t0 = time.perf_counter()
    if not train:
        raise ConfigError("diagnose_device: no training record")
    library = tuple(device_library() if library is None else library)
    scales = DataScales.of([c.inp for c in train], [c.force for c in train])
    fit = fit_device_model(DeviceModel(), train, scales, seed=seed, runs=runs, max_evaluations=max_evaluations)
    base, history, records = fit, [fit], []
    for rnd in range(1, max_rounds + 1):
        # records are independent: their effective samples add (a concatenated residual would
        # correlate across record boundaries); each counts its fitted fraction
        n_eff = sum(effective_samples(force_residual(fit.model, fit.params, c)) * c.fit_mask.mean()
                    for c in train)
        ranked = score_candidates(fit.model, fit.params, train, scales, library, seed=seed + rnd)
        tried = []
        for i, cs in enumerate(ranked):
            if i >= top_k or cs.score <= 0:
                records.append(CandidateRecord(cs.effect.name, rnd, cs.score,
                                               f"not fitted: rank {i + 1} (top {top_k} fitted)"
                                               if cs.score > 0 else "not fitted: explains nothing"))
                continue
            aug = fit.model.with_effect(cs.effect)
            cand = fit_device_model(aug, train, scales, start={**fit.params, **cs.probe}, seed=seed + rnd,
                                    runs=runs, max_evaluations=max_evaluations)
            ok, dbic, why = _decide(fit, cand, n_eff, margin)
            dropped = [e.name for e in fit.model.effects if e not in aug.effects]
            if dropped:
                why += f" (replaces the core {', '.join(dropped)})"
            tried.append((ok, cand, cs, dbic, why))
        accepted = [t for t in tried if t[0]]
        winner = min(accepted, key=lambda t: t[1].held_error) if accepted else None
        for ok, cand, cs, dbic, why in tried:
            if ok and cand is not winner[1]:
                why = f"rejected: held-out {cand.held_error:.2f} % > {winner[1].held_error:.2f} % of {winner[2].effect.name}"
            records.append(CandidateRecord(cs.effect.name, rnd, cs.score, why, cand.held_error, dbic, cand.params))
        if winner is None:
            break
        fit = winner[1]
        history.append(fit)
    train_errors = {f.model.label(): case_errors(f.model, f.params, train) for f in history}
    checks = {f.model.label(): validate_fit(f, validate, scales) for f in history}
    validate_errors = {k: v.errors for k, v in checks.items()} if validate else {}
    unloaded = {k: v.errors_unloaded for k, v in checks.items()} if validate else {}
    after_window = {k: v.errors_after_window for k, v in checks.items()} if validate else {}
    states = {k: v.states for k, v in checks.items()} if validate else {}
    r_final = _residual_all(fit, train)
    state = [reversal_state(c.inp.u, c.inp.dt) for c in train]
    names, Theta = generic_features(state[0])
    Theta = np.concatenate([generic_features(s)[1] for s in state])
    aux_names = sorted(set().union(*(c.inp.aux for c in train)))
    aux_corr = {}
    for label, f in (("base", base), ("final", fit)):
        r = _residual_all(f, train)
        aux = {a: np.concatenate([c.inp.aux[a] for c in train]) for a in aux_names
               if all(a in c.inp.aux for c in train)}
        aux_corr[label] = aux_correlation(r, aux)
    return Diagnosis(
        base=base, final=fit, history=tuple(history), candidates=tuple(records),
        error_before=_mean(train_errors[base.model.label()]), error_after=_mean(train_errors[fit.model.label()]),
        heldout_error_before=_mean(validate_errors[base.model.label()]) if validate else None,
        heldout_error_after=_mean(validate_errors[fit.model.label()]) if validate else None,
        train_errors=train_errors, validate_errors=validate_errors, validate_errors_unloaded=unloaded,
        validate_errors_after_window=after_window,
        validate_states=states,
        sparse=sparse_structure(names, Theta, r_final), aux_correlation=aux_corr, scales=scales,
        wall_time_s=time.perf_counter() - t0,
    )
