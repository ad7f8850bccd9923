"""The loop on device tests (stroke imposed, force measured), through the rounds of :mod:`hbis.loop.core`.

:class:`DeviceProblem` is the device implementation of :class:`hbis.loop.core.Problem`:

* **fit**: IPOP-CMA-ES (:func:`hbis.identify.cmaes.minimize`) of the pooled normalised squared
  force error over the fitted samples of the training records;
* **probe** of a candidate effect: the current fit with the effect at its *null* value (the
  model unchanged), then the effect's new parameters searched with the others fixed — two
  stages of 32 Sobol points (the box, then a box a quarter as wide around the best), the null
  start among them, so that a probe cannot end above the current fit; its score is the fraction
  of the training misfit it removes (:func:`hbis.loop.core.probe_score`);
* **refit** of a leader: the full CMA-ES fit warm-started at the current parameters and the
  probe's, then its **leave-one-record-out cross-validation** (:func:`loo_cv`): each training
  record in turn is left out, the model refitted on the others (Levenberg–Marquardt from the full
  fit, :func:`local_refit`), the left-out record's initial state estimated from its first
  :data:`STATE_WINDOW_FRACTION` (:func:`estimate_initial_state`) and its NRMSE taken over the
  whole record. The mean is the held-out error the acceptance rule compares; the BIC is counted
  with the effective number of independent residual samples (:func:`effective_samples`).

Cores are chosen in the round that replaces the Coulomb slider (each core at its null value is
the slider to within the stroke resolution); later rounds probe only effects nested in the
chosen model (:meth:`hbis.loop.effects.DeviceModel.accepts`), so every probe starts at the
current optimum exactly. After the rounds, the first round's accepted runners-up of another core
are re-tried with the later effects in place (:func:`_rechoose_core`), cross-validated and
accepted by the same rule: the core and the backlash interact, and the greedy order must not
decide between them. The validation records (other tests) never enter a decision; they give
``heldout_error_before`` / ``heldout_error_after``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy.stats import qmc

from hbis.errors import ConfigError
from hbis.identify.cmaes import ParameterSpace, minimize
from hbis.identify.pipeline import Finding
from hbis.loop import core as loop_core
from hbis.loop.device_models import DeviceInput, device_input
from hbis.loop.effects import DataScales, DeviceModel, Effect, device_library

__all__ = [
    "DeviceCase",
    "device_case",
    "holdout_mask",
    "Fit",
    "fit_device_model",
    "local_refit",
    "case_errors",
    "force_residual",
    "STATE_WINDOW_FRACTION",
    "estimate_initial_state",
    "loo_cv",
    "Validation",
    "validate_fit",
    "probe_effect",
    "DeviceProblem",
    "information_criteria",
    "effective_samples",
    "OUTSIDE_NRMSE",
    "record_findings",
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
        Samples the fits may use (the others are scored only, with ``which='all'``); the cases
        :func:`device_case` makes fit every sample.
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


def device_case(record, aux_channels: Sequence[str] = ()) -> DeviceCase:
    """DeviceCase of a :class:`hbis.io.records.DeviceTestRecord`, every sample fitted (the loop
    cross-validates over records)."""
    inp = device_input(record, tuple(aux_channels))
    return DeviceCase(record.test_id, inp, record.force_kN, np.ones(inp.n, dtype=bool))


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
    """Squared error summed over the cases' ``which`` samples ('fit' or 'all'), and the energy."""
    sse, energy = 0.0, 0.0
    for c in cases:
        m = c.fit_mask if which == "fit" else slice(None)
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
    fit_error : float
        Pooled NRMSE [%] over the fitted samples of the training records.
    sse_fit : float
        Squared error over the fitted windows [kN²].
    n_fit : int
        Number of fitted samples.
    evaluations : int
    cv_errors, cv_states, cv_params : dict or None
        Leave-one-record-out NRMSE [%] of each training record, the initial state estimated for it
        and the parameters it was scored with, refitted without it (:func:`loo_cv`); None until
        computed.
    """

    model: DeviceModel
    params: dict[str, float]
    fit_error: float
    sse_fit: float
    n_fit: int
    evaluations: int
    cv_errors: dict[str, float] | None = None
    cv_states: dict[str, dict[str, float]] | None = None
    cv_params: dict[str, dict[str, float]] | None = None

    @property
    def cv_error(self) -> float | None:
        """Mean leave-one-record-out NRMSE [%], None without cross-validation."""
        return None if not self.cv_errors else float(np.mean(list(self.cv_errors.values())))

    @property
    def k(self) -> int:
        return len(self.params)


class _Objective:
    """Pooled normalised squared error on the fitted windows, ``fixed`` parameters held (picklable)."""

    def __init__(self, model: DeviceModel, cases: Sequence[DeviceCase], names: Sequence[str],
                 fixed: Mapping[str, float] | None = None):
        self.model, self.cases, self.names = model, tuple(cases), tuple(names)
        self.fixed = dict(fixed or {})
        self.energy = sum(float(np.sum(c.force[c.fit_mask] ** 2)) for c in self.cases)

    def __call__(self, X: np.ndarray) -> np.ndarray:
        x = _rows(self.names, X)
        x.update({n: np.full(len(X), v) for n, v in self.fixed.items()})
        return _sse(self.model, x, self.cases, "fit")[0] / self.energy


def _finish(model: DeviceModel, params: dict[str, float], cases: Sequence[DeviceCase], evaluations: int) -> Fit:
    x = {n: np.array([v]) for n, v in params.items()}
    sse_fit, e_fit = _sse(model, x, cases, "fit")
    n_fit = int(sum(c.fit_mask.sum() for c in cases))
    return Fit(model, params, 100 * float(np.sqrt(sse_fit[0] / e_fit)), float(sse_fit[0]), n_fit, evaluations)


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
    objective = _Objective(model, cases, space.names)
    res = minimize(objective, space, runs=runs, seed=seed, scheduler=None, progress=False,
                   options={"maxfevals": max_evaluations, "tolfun": 1e-9, "tolx": 1e-6})
    params = dict(zip(space.names, (float(v) for v in res.best_x)))
    if start is not None and set(start) >= set(model.names):  # never end above the warm start
        x0 = {n: float(np.clip(start[n], *model_bounds(model, scales)[n])) for n in model.names}
        if objective(np.array([[x0[n] for n in space.names]]))[0] < objective(
                np.array([[params[n] for n in space.names]]))[0]:
            params = x0
    return _finish(model, params, cases, res.evaluations)


def model_bounds(model: DeviceModel, scales: DataScales) -> dict[str, tuple[float, float]]:
    """(lower, upper) of every parameter of ``model`` [its unit]."""
    return {p.name: p.bounds(scales)[:2] for p in model.parameters}


def _to_unit(p, v, lo, hi):
    return (np.log(v / lo) / np.log(hi / lo)) if p.log else (v - lo) / (hi - lo)


def _from_unit(p, y, lo, hi):
    y = np.clip(y, 0.0, 1.0)
    return lo * np.exp(y * np.log(hi / lo)) if p.log else lo + y * (hi - lo)


def local_refit(fit: Fit, cases: Sequence[DeviceCase], scales: DataScales, *, iterations: int = 4,
                step: float = 1e-3) -> Fit:
    """``fit`` refitted to ``cases`` by a few Levenberg–Marquardt steps from its parameters.

    Coordinates: each parameter mapped to [0, 1] of its bounds (log for log-scaled ones);
    Jacobian by forward differences of ``step``; per iteration one batch of k + 1 simulations for
    the Jacobian and one of four damping values (λ = 10⁻³…1 times the diagonal), the best kept if
    it lowers the error. Used for the leave-one-record-out refits, whose optimum lies near the full
    fit's: a cheap, deterministic replacement of a CMA-ES run per left-out record.
    """
    model = fit.model
    ps = model.parameters
    lohi = [p.bounds(scales)[:2] for p in ps]
    y = np.array([_to_unit(p, fit.params[p.name], lo, hi) for p, (lo, hi) in zip(ps, lohi)], dtype=float)
    y = np.clip(y, 0.0, 1.0)
    energy = sum(float(np.sum(c.force[c.fit_mask] ** 2)) for c in cases)

    def residuals(Y: np.ndarray) -> np.ndarray:
        x = {p.name: _from_unit(p, Y[:, j], lo, hi) for j, (p, (lo, hi)) in enumerate(zip(ps, lohi))}
        return np.concatenate([(model.simulate(x, c.inp) - c.force)[:, c.fit_mask] for c in cases], axis=1) \
            / np.sqrt(energy)

    r0 = residuals(y[None, :])[0]
    f0 = float(r0 @ r0)
    for _ in range(iterations):
        h = np.where(y + step <= 1.0, step, -step)
        Y = np.vstack([y + np.diag(h)])
        J = (residuals(Y) - r0) / h[:, None]
        A = J @ J.T
        g = J @ r0
        d = np.diag(A).copy()
        d[d <= 0] = 1.0
        trials = []
        for lam in (1e-3, 1e-2, 1e-1, 1.0):
            try:
                trials.append(np.clip(y - np.linalg.solve(A + lam * np.diag(d), g), 0.0, 1.0))
            except np.linalg.LinAlgError:
                continue
        if not trials:
            break
        R = residuals(np.array(trials))
        f = np.einsum("ij,ij->i", R, R)
        best = int(np.argmin(f))
        if not f[best] < f0 * (1 - 1e-9):
            break
        y, r0, f0 = trials[best], R[best], float(f[best])
    params = {p.name: float(_from_unit(p, y[j], lo, hi)) for j, (p, (lo, hi)) in enumerate(zip(ps, lohi))}
    return _finish(model, params, cases, fit.evaluations)


def case_errors(model: DeviceModel, params: Mapping[str, float], cases: Sequence[DeviceCase],
                which: str = "all", states: Mapping[str, Mapping[str, float]] | None = None
                ) -> dict[str, float]:
    """NRMSE [%] of the force, per case, over its ``which`` samples ('all' or 'fit').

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
    hysteretic variable ``z0`` in [−1, 1], and behind a backlash the engagement coordinate ``s0``
    in [−2, 2] (:func:`hbis.loop.device_models.backlash_state`). It is found by a grid search (401 points, then 201
    around the best) minimising the force error over the window only, the device parameters
    fixed. The Coulomb slider has no such state and returns ``{}``.
    """
    name = model.state_parameter
    if name is None:
        return {}
    n_w = _state_window(case, window_fraction)
    inp = DeviceInput(case.inp.u[:n_w], case.inp.dt, {k: v[:n_w] for k, v in case.inp.aux.items()})
    span = half_range_m if name == "p0_m" else 2.0 if name == "s0" else 1.0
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


def loo_cv(fit: Fit, cases: Sequence[DeviceCase], scales: DataScales) -> Fit:
    """``fit`` with its leave-one-record-out errors: each case left out in turn, the model refitted
    on the others (:func:`local_refit` from ``fit``), the left-out case's initial state estimated
    from its first :data:`STATE_WINDOW_FRACTION` and its NRMSE [%] taken over the whole record.

    The left-out record's force enters only its own state estimate and its score, never the
    parameters it is scored with. With a single case there is nothing to leave out: None.
    """
    if len(cases) < 2:
        return replace(fit, cv_errors=None, cv_states=None, cv_params=None)
    errors, states, params = {}, {}, {}
    for c in cases:
        others = [o for o in cases if o is not c]
        f = local_refit(fit, others, scales)
        st = estimate_initial_state(f.model, f.params, c, scales.stroke_m)
        errors[c.name] = case_errors(f.model, f.params, [c], states={c.name: st})[c.name]
        states[c.name], params[c.name] = st, f.params
    return replace(fit, cv_errors=errors, cv_states=states, cv_params=params)


def probe_effect(fit: Fit, effect: Effect, cases: Sequence[DeviceCase], scales: DataScales, *,
                 n_points: int = 32, seed: int = 0) -> tuple[float, dict[str, float]]:
    """(sse [kN²] over the fitted samples, new parameter values) of ``effect`` probed on ``fit``.

    The new parameters start at their null values (the model unchanged when the effect nests) and
    are searched with every other parameter fixed at ``fit``: ``n_points`` Sobol points over
    their box, then as many over a box a quarter as wide around the best; the start is kept if
    nothing beats it.
    """
    aug = fit.model.with_effect(effect)
    new = [p for p in aug.parameters if p.name not in fit.params]
    fixed = {n: v for n, v in fit.params.items() if n in aug.names}
    obj = _Objective(aug, cases, [p.name for p in new], fixed)
    obj.energy = 1.0  # sse in kN², comparable with Fit.sse_fit
    if not new:
        return float(obj(np.zeros((1, 0)))[0]), {}
    lohi = [p.bounds(scales)[:2] for p in new]
    y0 = np.array([_to_unit(p, p.probe_start(scales), lo, hi) for p, (lo, hi) in zip(new, lohi)])
    sobol = qmc.Sobol(len(new), scramble=True, seed=seed)
    best_y, best_f = y0, None
    width = 1.0
    for stage in range(2):
        U = sobol.random(n_points)
        Y = np.clip(best_y + (U - 0.5) * width, 0.0, 1.0) if stage else U
        Y = np.vstack([best_y[None, :], Y])
        X = np.column_stack([_from_unit(p, Y[:, j], lo, hi) for j, (p, (lo, hi)) in enumerate(zip(new, lohi))])
        f = obj(X)
        i = int(np.argmin(f))
        if best_f is None or f[i] < best_f:
            best_y, best_f = Y[i], float(f[i])
        width = 0.25
    return best_f, {p.name: float(_from_unit(p, best_y[j], lo, hi)) for j, (p, (lo, hi)) in enumerate(zip(new, lohi))}


class DeviceProblem:
    """The device tests as a :class:`hbis.loop.core.Problem` (module notes).

    Parameters
    ----------
    train : sequence of DeviceCase
    scales : DataScales
    library : sequence of Effect
    seed, runs, max_evaluations :
        CMA-ES settings of the refits.
    """

    def __init__(self, train: Sequence[DeviceCase], scales: DataScales, library: Sequence[Effect], *,
                 seed: int = 1, runs: int = 1, max_evaluations: int = 1500):
        self.train, self.scales, self.library = tuple(train), scales, tuple(library)
        self.seed, self.runs, self.max_evaluations = seed, runs, max_evaluations
        self._round = 0
        self._n_eff: dict[int, tuple[Fit, float]] = {}  # id -> (the fit, kept alive; its n_eff)
        self.accepted: list[Fit] = []

    def base(self, model: DeviceModel | None = None) -> Fit:
        """The fitted base (Coulomb slider unless ``model``), cross-validated."""
        fit = fit_device_model((model or DeviceModel()).for_scales(self.scales), self.train, self.scales,
                               seed=self.seed, runs=self.runs,
                               max_evaluations=self.max_evaluations)
        return loo_cv(fit, self.train, self.scales)

    def candidates(self, current: Fit) -> list[Effect]:
        self._round += 1
        return [e for e in self.library if current.model.accepts(e)]

    def probe(self, current: Fit, effect: Effect):
        sse, values = probe_effect(current, effect, self.train, self.scales, seed=self.seed + self._round)
        return sse, None, values

    def sse(self, fit: Fit) -> float:
        return fit.sse_fit

    def explainable(self, fit: Fit) -> float:
        """The whole misfit: the device records' force noise is not subtracted."""
        return fit.sse_fit

    def signature(self, current: Fit, effect: Effect, values) -> None:
        """No signature check on device records (every effect acts on the one force channel)."""
        return None

    def refit(self, current: Fit, effect: Effect, values: Mapping[str, float], probe) -> Fit:
        model = current.model.with_effect(effect)
        start = {n: v for n, v in {**current.params, **values}.items() if n in model.names}
        fit = fit_device_model(model, self.train, self.scales, start=start, seed=self.seed + self._round,
                               runs=self.runs, max_evaluations=self.max_evaluations, sigma0=0.1)
        return loo_cv(fit, self.train, self.scales)

    def heldout(self, fit: Fit) -> float | None:
        return fit.cv_error

    def heldout_without(self, fit: Fit, effect: Effect) -> float | None:
        """Not measured: the held-out error is the leave-one-record-out cross-validation, whose
        folds refit every parameter, the effect's with them; no parameter fitted with the effect
        reaches a left-out record unrefitted."""
        return None

    def train_error(self, fit: Fit) -> float:
        return float(np.mean(list(case_errors(fit.model, fit.params, self.train, "fit").values())))

    def train_without(self, fit: Fit, effect: Effect) -> float | None:
        """Not measured, as :meth:`heldout_without`."""
        return None

    def n_eff(self, fit: Fit) -> float:
        """Independent residual samples: per record n over the residual's correlation length (records
        are independent, so theirs add), times its fitted fraction; computed once per fit (every
        candidate of a round is judged against the same current fit)."""
        key = id(fit)
        if key not in self._n_eff:
            self._n_eff[key] = (fit, sum(effective_samples(force_residual(fit.model, fit.params, c))
                                         * c.fit_mask.mean() for c in self.train))
        return self._n_eff[key][1]

    def n_parameters(self, fit: Fit) -> int:
        return fit.k

    def delta_bic(self, current: Fit, fit: Fit) -> float:
        n_eff = self.n_eff(current)
        _, b0 = information_criteria(current.sse_fit, current.n_fit, current.k, n_eff)
        _, b1 = information_criteria(fit.sse_fit, fit.n_fit, fit.k, n_eff)
        return b1 - b0

    def polish(self, fit: Fit) -> Fit:
        """The refit is already a warm-started full fit: kept as it is (its CV stays valid); the
        accepted fits are remembered in ``accepted``."""
        self.accepted.append(fit)
        return fit

    def values(self, fit: Fit) -> dict[str, float]:
        last = fit.model.effects[-1] if fit.model.effects else fit.model.base
        return {n: fit.params[n] for n in last.parameter_names if n in fit.params}

    def readings(self, fit: Fit, effect: Effect) -> dict[str, str]:
        """None in the device library: each form reads as its families whatever its values."""
        return {}


#: NRMSE [%] from which a scored record is outside the model: predicted no better than by zero force.
OUTSIDE_NRMSE = 100.0


def record_findings(model: DeviceModel, errors: Mapping[str, float], cases: Sequence[DeviceCase],
                    params: Mapping[str, Mapping[str, float]], states: Mapping[str, Mapping[str, float]],
                    kind: str) -> list[Finding]:
    """A finding for each of ``cases`` whose NRMSE in ``errors`` is at least :data:`OUTSIDE_NRMSE`.

    Such a record is not the device the model was fitted to under the same conditions: the finding
    gives its force as a multiple of the model's (least-squares gain of ``model`` at the record's
    ``params`` and initial state ``states``, those it was scored with), the mark of another normal
    force, band tension or temperature. ``kind`` names the error ('leave-one-record-out', 'held-out').
    """
    out = []
    for c in cases:
        e = errors.get(c.name)
        if e is None or not e >= OUTSIDE_NRMSE:
            continue
        x = {n: np.array([v]) for n, v in {**params[c.name], **states.get(c.name, {})}.items()}
        F = model.simulate(x, c.inp)[0]
        gain = float(F @ c.force / (F @ F)) if F @ F > 0 else float("nan")
        out.append(Finding("records", c.name, (
            f"record {c.name}: {kind} NRMSE {e:.0f} %, no better than zero force; its force is {gain:.2f} times "
            f"the model's (least squares): another operating condition (normal force, band tension, "
            f"temperature) than the other records; fit records of one condition, or model the condition")))
    return out


@dataclass(frozen=True)
class Diagnosis:
    """Outcome of :func:`diagnose_device`.

    Attributes
    ----------
    base, final : Fit
        Both with their leave-one-record-out errors (``cv_errors``).
    history : tuple of Fit
        The accepted models in order (base first).
    candidates : tuple of hbis.loop.core.CandidateRecord
    ambiguities : tuple of hbis.loop.core.Ambiguity
    error_before, error_after : float
        Mean NRMSE [%] of the force over the whole training records, base and final model.
    cv_error_before, cv_error_after : float or None
        Mean leave-one-record-out NRMSE [%] over the training records (the decisions' held-out error).
    heldout_error_before, heldout_error_after : float or None
        Mean NRMSE [%] over the whole validation records (None without validation records), each
        record started from the initial state :func:`estimate_initial_state` finds in its first
        :data:`STATE_WINDOW_FRACTION` (models without an internal state start unloaded).
    train_errors, validate_errors : dict[str, dict[str, float]]
        Per model label, per record (validation: initial state estimated as above).
    validate_errors_unloaded, validate_errors_after_window, validate_states :
        The same started unloaded; from the estimated state over the samples after the window that
        fixed it; the estimated states.
    scales : DataScales
    wall_time_s : float
    findings : tuple of hbis.identify.pipeline.Finding
        Records the final model predicts no better than zero force (:func:`record_findings`).
    """

    base: Fit
    final: Fit
    history: tuple[Fit, ...]
    candidates: tuple[loop_core.CandidateRecord, ...]
    ambiguities: tuple[loop_core.Ambiguity, ...]
    error_before: float
    error_after: float
    cv_error_before: float | None
    cv_error_after: float | None
    heldout_error_before: float | None
    heldout_error_after: float | None
    train_errors: dict[str, dict[str, float]]
    validate_errors: dict[str, dict[str, float]]
    validate_errors_unloaded: dict[str, dict[str, float]]
    validate_errors_after_window: dict[str, dict[str, float]]
    validate_states: dict[str, dict[str, dict[str, float]]]
    scales: DataScales
    wall_time_s: float
    findings: tuple[Finding, ...] = ()

    @property
    def effects(self) -> tuple[Effect, ...]:
        return self.final.model.effects


def _mean(d: Mapping[str, float]) -> float:
    return float(np.mean(list(d.values())))


def _rechoose_core(problem: DeviceProblem, fit: Fit, records: list, history: list, rule: loop_core.AcceptanceRule,
                   say: Callable[[str], None]) -> Fit:
    """The core chosen in the first round, re-tried against that round's accepted runners-up with the
    later effects in place (the core and e.g. a backlash interact: the greedy order must not decide).

    Each runner-up core replaces the final model's core, keeping its other effects; the model is
    refitted (warm start: the shared parameters) and cross-validated like any candidate, and
    accepted by the same rule. The records get one more round.
    """
    core = fit.model.core
    if core is None or not records:
        return fit
    rnd = max(r.round for r in records) + 1
    by_name = {e.name: e for e in problem.library}
    rivals = [r for r in records if r.round == 1 and r.status == "runner-up" and r.name in by_name
              and by_name[r.name].core not in (None, core)]
    best = fit
    for r in rivals:
        e = by_name[r.name]
        say(f"round {rnd}: core {e.name} with {', '.join(x.name for x in fit.model.effects if x.core is None) or 'no other effect'}")
        model = DeviceModel(tuple(x for x in fit.model.effects if x.core is None) + (e,), fit.model.base,
                            fit.model.simulate_fn, fit.model.rigid_transition_m)
        start = {n: v for n, v in {**r.parameters, **fit.params}.items() if n in model.names}
        cand = fit_device_model(model, problem.train, problem.scales, start=start, seed=problem.seed + rnd,
                                runs=problem.runs, max_evaluations=problem.max_evaluations, sigma0=0.1)
        cand = loo_cv(cand, problem.train, problem.scales)
        dbic = problem.delta_bic(best, cand)
        ok, why = rule.verdict(best.cv_error, cand.cv_error, dbic)
        records.append(loop_core.CandidateRecord(
            e.name, e.family, rnd, None, "accepted" if ok else "rejected",
            f"replaces the core {', '.join(x.name for x in best.model.effects if x.core)}: " + why,
            problem.train_error(cand), cand.cv_error, dbic, problem.values(cand)))
        if ok:
            best = cand
            history.append(cand)
    return best


def diagnose_device(train: Sequence[DeviceCase], validate: Sequence[DeviceCase] = (), *,
                    library: Sequence[Effect] | None = None, top_k: int = 3, max_rounds: int = 4,
                    rule: loop_core.AcceptanceRule = loop_core.AcceptanceRule(), min_score: float = 0.02,
                    seed: int = 1, max_evaluations: int = 1500, runs: int = 1,
                    progress: Callable[[str], None] | None = None) -> Diagnosis:
    """Run the rounds of :func:`hbis.loop.core.run_rounds` on device records (module notes).

    Parameters
    ----------
    train : sequence of DeviceCase
        Fitted on their ``fit_mask`` samples; the decisions use their leave-one-record-out errors.
    validate : sequence of DeviceCase
        Other tests, used only for the reported held-out errors.
    library : sequence of Effect, optional
        Candidates; :func:`hbis.loop.effects.device_library` (stroke only) by default.
    top_k, max_rounds, rule, min_score :
        As for :func:`hbis.loop.core.run_rounds`.
    """
    t0 = time.perf_counter()
    if not train:
        raise ConfigError("diagnose_device: no training record")
    library = tuple(device_library() if library is None else library)
    scales = DataScales.of([c.inp for c in train], [c.force for c in train])
    problem = DeviceProblem(train, scales, library, seed=seed, runs=runs, max_evaluations=max_evaluations)
    say = progress or (lambda text: None)
    say("fit the base model")
    base = problem.base()
    rounds = loop_core.run_rounds(problem, base, rule=rule, top_k=top_k, min_score=min_score,
                                  max_rounds=max_rounds, progress=progress)
    fit = rounds.final
    history = [base, *problem.accepted]
    records = list(rounds.records)
    fit = _rechoose_core(problem, fit, records, history, rule, say)
    say("validate")
    train_errors = {f.model.label(): case_errors(f.model, f.params, train) for f in history}
    checks = {f.model.label(): validate_fit(f, validate, scales) for f in history} if validate else {}
    final = checks.get(fit.model.label())
    findings = record_findings(fit.model, fit.cv_errors or {}, train, fit.cv_params or {}, fit.cv_states or {},
                               "leave-one-record-out")
    if final is not None:
        findings += record_findings(fit.model, final.errors, validate, {c.name: fit.params for c in validate},
                                    final.states, "held-out")
    return Diagnosis(
        base=base, final=fit, history=tuple(history), candidates=tuple(records), ambiguities=rounds.ambiguities,
        error_before=_mean(train_errors[base.model.label()]), error_after=_mean(train_errors[fit.model.label()]),
        cv_error_before=base.cv_error, cv_error_after=fit.cv_error,
        heldout_error_before=_mean(checks[base.model.label()].errors) if validate else None,
        heldout_error_after=_mean(checks[fit.model.label()].errors) if validate else None,
        train_errors=train_errors, validate_errors={k: v.errors for k, v in checks.items()},
        validate_errors_unloaded={k: v.errors_unloaded for k, v in checks.items()},
        validate_errors_after_window={k: v.errors_after_window for k, v in checks.items()},
        validate_states={k: v.states for k, v in checks.items()},
        scales=scales, wall_time_s=time.perf_counter() - t0, findings=tuple(findings),
    )
