"""One-stage identification of the whole isolated building (Sec 3.4's rejected option).

All isolation and superstructure parameters at once, each candidate simulated with the full
MLF model — the thesis estimated a working week per run for this (Sec 3.4); the batched
release-test simulation (:func:`hbis.engine.batch.simulate_release`) runs a whole CMA-ES population
per call.

Parameters (N floors), scale-free as in stage 1 (free vibration fixes only force-to-mass
ratios; the push force then fixes m)::

    k0/m, k1/m, Q/m, muN/m, zeta          isolation ratios of stage 1 (1/s², 1/s², m/s², m/s², -)
    r1..rN                                floor masses as fractions of the building mass (-)
    T1..TN                                fixed-base periods (s)
    zeta1..zetaN                          modal damping ratios (-)
    phi1..phi(N-1)                        first mode, roof = 1 (-)

The modes 2..N complete the first one M-orthonormally (:func:`~hbis.identify.stage2.complete_modes`,
Eq 3.17 generalised), K_ss and C_ss follow from Eqs 3.21–3.23.

Fitness, on every channel — the absolute displacements and velocities of all levels (Eq 3.6's
channels) and the floor velocities and accelerations relative to the base (Eq 3.18's), over the
whole processed record — is the sum of the logs of the channel-normalised squared errors
(:func:`log_channel_errors`), not their sum: even at the truth the absolute channels leave
orders of magnitude less of their energy unexplained than the relative ones, so a plain sum
lets the relative channels — the least accurate signals — set the isolation parameters
(figures: docs/one_stage.md).
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass
from typing import Any

import numpy as np

from hbis.engine import Release
from hbis.engine.batch import simulate_release
from hbis.errors import ModelError
from hbis.identify.cmaes import IdentificationResult, ParameterSpace, minimize
from hbis.identify.datasets import IsolationData, SuperstructureData
from hbis.identify.fitness import nrmse
from hbis.identify.stage1 import RATIO_NAMES, isolation_building, mass_from_push, ratio_space
from hbis.identify.stage2 import complete_modes
from hbis.model import Superstructure

__all__ = ["WARM_START_RUNS", "WARM_STEP", "full_names", "full_space", "start_from_stages", "full_buildings",
           "FullFitness", "log_channel_errors", "FullIdentification", "identify_full"]

_WALL = 1e3

#: IPOP runs of the stage fits of the warm start (the two-stage result): stage 1 keeps its ten
#: (the exact rigid solver is cheap); stage 2 six, because IPOP's tenth population is 5,632
#: (ten runs take far longer) and four leave its third mode on a bound for some seeds
#: (timings: docs/one_stage.md).
WARM_START_RUNS = {"isolation": 10, "superstructure": 6}
#: Initial step of the joint fit from the warm start, as a fraction of each start value: the
#: two-stage parameters are within a few per cent of the truth (docs/one_stage.md).
WARM_STEP = 0.02


def full_names(n_floors: int) -> tuple[str, ...]:
    """Parameter names of the one-stage search for ``n_floors`` floors."""
    return (RATIO_NAMES + tuple(f"r{i}" for i in range(1, n_floors + 1))
            + tuple(f"T{i}" for i in range(1, n_floors + 1)) + tuple(f"zeta{i}" for i in range(1, n_floors + 1))
            + tuple(f"phi{i}" for i in range(1, n_floors)))


def full_space(n_floors: int, sigma0: float = 0.25, start: dict | None = None,
               step: float | None = None) -> ParameterSpace:
    """The one-stage search space.

    Bounds: stage 1's ratio space (Table 3.3 widened, :func:`~hbis.identify.stage1.ratio_space`)
    and, for the floors, mass fractions in [0.03, 0.5], periods in [0.02, 1] s (Table 3.5's
    range), damping in [0, 0.1] and the first mode in [0, 1]. The strictly positive parameters
    (k0/m, k1/m, Q/m, mass fractions, periods) are searched in log coordinates, so that a step
    is relative everywhere in ranges that span 5–50× (stage 2 does the same for the periods).

    Parameters
    ----------
    n_floors : int
    sigma0 : float
        Initial step as a fraction of each (log) range (cold start).
    start : dict, optional
        Start values by name (e.g. the two-stage result, :func:`start_from_stages`); the others
        from Table 3.3 (ratios of its start) and Table 3.5 (equal floors, periods 0.15/(k+1) s,
        1 % damping, a linear first mode).
    step : float, optional
        Warm start: the initial step as a fraction of each start value instead of ``sigma0``
        (of the range), e.g. 0.02 around a two-stage result that is within a few per cent; a
        parameter starting near zero gets ``step`` of 1 % of its range.
    """
    iso = ratio_space({}, {}, {})
    n = n_floors
    x0 = list(iso.x0) + [0.6 / (n + 1)] * n + [0.15 / (k + 1) for k in range(n)] + [0.01] * n \
        + [(i + 1) / n for i in range(n - 1)]
    names = full_names(n)
    for k, name in enumerate(names):
        if start and name in start:
            x0[k] = float(start[name])
    lo = np.array(list(iso.lower) + [0.03] * n + [0.02] * n + [0.0] * n + [0.0] * (n - 1))
    hi = np.array(list(iso.upper) + [0.5] * n + [1.0] * n + [0.1] * n + [1.0] * (n - 1))
    log = np.array([True, True, True, False, False] + [True] * (2 * n) + [False] * (2 * n - 1))
    units = tuple(iso.units) + ("",) * n + ("s",) * n + ("",) * n + ("",) * (n - 1)
    x0 = np.clip(x0, lo + 1e-9 * (hi - lo), hi - 1e-9 * (hi - lo))
    sigma: float | tuple[float, ...] = sigma0
    if step is not None:
        span = hi - lo
        linear = step * np.maximum(np.abs(x0), 0.01 * span) / span
        logs = np.log1p(step) / np.log(np.where(log, hi, np.e) / np.where(log, lo, 1.0))
        sigma = tuple(np.minimum(np.where(log, logs, linear), 1.0).tolist())
    return ParameterSpace(names, tuple(x0.tolist()), tuple(lo.tolist()), tuple(hi.tolist()), sigma0=sigma,
                          units=units, log_scale=tuple(log.tolist()))


def start_from_stages(isolation_ratios, masses_t, periods_s, damping, phi1, building_mass_t: float) -> dict:
    """Start point of the one-stage search from the two-stage result: stage-1 ratios
    (``IsolationParameters.ratios``), stage-2 floor masses (t), periods (s), damping ratios and
    first mode (roof = 1), with the floor masses as fractions of ``building_mass_t``."""
    n = len(masses_t)
    out = dict(zip(RATIO_NAMES, map(float, isolation_ratios)))
    out.update({f"r{i + 1}": float(masses_t[i]) / building_mass_t for i in range(n)})
    out.update({f"T{i + 1}": float(periods_s[i]) for i in range(n)})
    out.update({f"zeta{i + 1}": float(damping[i]) for i in range(n)})
    out.update({f"phi{i + 1}": float(phi1[i]) / float(phi1[-1]) for i in range(n - 1)})
    return out


def _superstructure(x: np.ndarray, n: int) -> Superstructure | None:
    r = x[5:5 + n]
    T = x[5 + n:5 + 2 * n]
    z = x[5 + 2 * n:5 + 3 * n]
    phi1 = np.append(x[5 + 3 * n:5 + 4 * n - 1], 1.0)
    if r.sum() >= 0.95 or np.any(np.diff(T) >= 0) or x[1] >= x[0]:
        return None  # base mass fraction too small, periods not decreasing, or k1 >= k0
    modes = complete_modes(r, phi1)
    return Superstructure.from_modal(r, 1.0 / T, z, modes)


def full_buildings(X: np.ndarray, n_floors: int, n_bearings: int = 16):
    """Buildings per unit mass of a batch of full parameter vectors; None where a candidate
    is not physical (k1 ≥ k0, periods not decreasing, floors weighing ≥ 95 % of the building)."""
    out = []
    for x in np.atleast_2d(X):
        ss = _superstructure(x, n_floors)
        out.append(None if ss is None else isolation_building(1.0, *x[:5], n_bearings, ss))
    return out


@dataclass(frozen=True)
class FullFitness:
    """Batched one-stage fitness of a release test (callable on X of shape (pop, n_params)).

    Attributes
    ----------
    iso : IsolationData
        Absolute displacements, velocities, accelerations of all levels.
    sup : SuperstructureData
        Relative floor response.
    ramp_s : float
        Release ramp, s.
    n_bearings : int
    """

    iso: IsolationData
    sup: SuperstructureData
    ramp_s: float = 0.02
    n_bearings: int = 16

    @property
    def n_floors(self) -> int:
        """Floors above the base."""
        return self.iso.disp.shape[0] - 1

    def response(self, X: np.ndarray):
        """Model u, v, a_abs (pop, levels, samples) at the record's samples from t1, and a mask
        of the physical candidates."""
        X = np.atleast_2d(X)
        n_s = self.iso.disp.shape[1]
        buildings = full_buildings(X, self.n_floors, self.n_bearings)
        ok = np.array([b is not None for b in buildings])
        levels = self.n_floors + 1
        u = np.zeros((X.shape[0], levels, n_s))
        v, a = np.zeros_like(u), np.zeros_like(u)
        if not ok.any():
            return u, v, a, ok
        idx = np.flatnonzero(ok)
        res = simulate_release([buildings[i] for i in idx], Release(self.iso.u0, self.ramp_s), self.iso.dt, n_s)
        ok[idx] = res.ok
        u[idx], v[idx], a[idx] = res.u, res.v, res.a_abs
        return u, v, a, ok

    def __call__(self, X: np.ndarray) -> np.ndarray:
        u, v, a, ok = self.response(X)
        f = (log_channel_errors(self.iso.disp, u) + log_channel_errors(self.iso.vel, v)
             + log_channel_errors(self.sup.rel_vel, v[:, 1:] - v[:, :1])
             + log_channel_errors(self.sup.rel_acc, a[:, 1:] - a[:, :1]))
        return np.where(ok, f, _WALL)


def log_channel_errors(measured: np.ndarray, model: np.ndarray) -> np.ndarray:
    r"""Sum over channels of the log of the channel-normalised squared error,

    .. math:: \sum_i \ln \frac{(x^i_{exp} - x^i)^T (x^i_{exp} - x^i)}{(x^i_{exp})^T x^i_{exp}},

    i.e. −2/n × the Gaussian log-likelihood of the records with one unknown noise variance per
    channel, maximised over the variances (up to a constant). Every channel weighs by its own
    misfit: a 1 % smaller error counts the same on any channel, so the absolute displacements,
    whose errors are a far smaller fraction of their energy, are not drowned by the relative
    accelerations.

    Parameters
    ----------
    measured : ndarray, shape (n_channels, n_samples)
    model : ndarray, shape (n_candidates, n_channels, n_samples)

    Returns
    -------
    ndarray, shape (n_candidates,)
    """
    err = np.einsum("...ct,...ct->...c", model - measured, model - measured)
    return np.sum(np.log(err / np.einsum("ct,ct->c", measured, measured)), axis=-1)


@dataclass(frozen=True)
class FullIdentification:
    """Result of :func:`identify_full`.

    Attributes
    ----------
    identification : IdentificationResult
    parameters : dict
        Best parameters by name (ratios, fractions, periods, damping, first mode).
    m : float or None
        Building mass from the push force, t.
    nrmse : dict
        NRMSE (%) per channel group: absolute displacement and velocity per level, relative
        velocity and acceleration per floor.
    wall_s : float
    """

    identification: IdentificationResult
    parameters: dict
    m: float | None
    nrmse: dict
    wall_s: float

    @property
    def evaluations_per_s(self) -> float:
        """Candidate simulations per second."""
        return self.identification.evaluations / self.wall_s

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        ident = self.identification
        return {"parameters": self.parameters, "m": self.m, "error": ident.best_f, "repeat": str(ident.repeat),
                "on_bound": ident.bound_hits, "nrmse": self.nrmse, "evaluations": ident.evaluations,
                "wall_s": self.wall_s, "evaluations_per_s": self.evaluations_per_s}


def identify_full(iso: IsolationData, sup: SuperstructureData, *, space: ParameterSpace | None = None,
                  runs: int = 3, seed: int = 1, popsize: int | None = None, scheduler: Any = None,
                  progress: bool | None = None, ramp_s: float = 0.02, n_bearings: int = 16,
                  N: float = 13_900.0, **options) -> FullIdentification:
    """One-stage CMA-ES identification of the whole building from one release test.

    Parameters
    ----------
    iso, sup : IsolationData, SuperstructureData
        The processed test (:mod:`hbis.identify.datasets`).
    space : ParameterSpace, optional
        Default :func:`full_space` (cold: Table 3.3's and 3.5's starts, steps of a quarter of
        each range; a run can end in the minimum with the third mode switched off, so a cold
        start needs several IPOP runs, docs/one_stage.md). ``hbis
        identify --stage full`` starts from the two-stage result instead
        (``full_space(n, start=start_from_stages(...), step=WARM_STEP)``).
    runs, seed, popsize, scheduler, progress
        As :func:`hbis.identify.cmaes.minimize` (in-process by default: the batched kernel
        uses the cores itself).
    ramp_s, n_bearings, N
        Release ramp [s], number of rubber bearings, slider axial load [kN] (for μ).
    **options
        pycma options (``maxfevals``, ``tolfun``, ...).
    """
    n = iso.disp.shape[0] - 1
    if n < 1:
        raise ModelError(f"test {iso.test_id}: the one-stage identification needs floors above the base")
    space = space or full_space(n)
    fit = FullFitness(iso, sup, ramp_s, n_bearings)
    t0 = _time.perf_counter()
    res = minimize(fit, space, runs=runs, seed=seed, popsize=popsize, scheduler=scheduler, progress=progress,
                   options=options or None)
    wall = _time.perf_counter() - t0
    x = np.asarray(res.best_x)
    params = dict(zip(space.names, map(float, x)))
    # the scale from the push force, as stage 1 does (the first five parameters are its ratios)
    m = mass_from_push(x[:5], iso.u0, ramp_s, n_bearings, iso.push_force_kN)
    if m is not None:
        params.update({"m": m, "k0": float(x[0] * m), "k1": float(x[1] * m), "Q": float(x[2] * m),
                       "mu": float(x[3] * m / N)})
    u, v, a, _ = fit.response(x[None, :])
    err = {"disp": nrmse(iso.disp, u[0]).tolist(), "vel": nrmse(iso.vel, v[0]).tolist(),
           "rel_vel": nrmse(sup.rel_vel, v[0, 1:] - v[0, :1]).tolist(),
           "rel_acc": nrmse(sup.rel_acc, a[0, 1:] - a[0, :1]).tolist()}
    return FullIdentification(res, params, m, err, wall)
