"""Synthesis: the full isolated building from the two stages, with the mass scale λ (Sec 4.7.1).

Stage 1 gives the isolation system and the total mass m (rigid model, Eq 3.3); stage 2 gives the
fixed-base superstructure up to its mass scale (floor-mass ratios, frequencies, damping, modes:
``(λM_ss, λK_ss, λC_ss)`` has the same frequencies and modes for every λ, Eq 4.39). Combined,

    base mass = m − λ Σ m_i,   superstructure = λ·(M_ss, K_ss, C_ss),

and λ is the one number the two stages leave open: it sets how much of the building moves with
the base and how much rides on the superstructure's flexibility. It is calibrated by a bounded
1-D search (:func:`scipy.optimize.minimize_scalar`) on Eq 3.18 — the relative floor velocities and
accelerations over the first ``window_s`` seconds — of the 4-DOF model simulated by the engine,
and the result is compared with every record channel (NRMSE per channel).

The simulated release starts at the start of the push-load ramp and is sampled from the slip
onset (:func:`hbis.engine.batch.simulate_release`), the time origin of the processed records
(docs/signal.md).

Refinement (:func:`refine_isolation`). Stage 1 fits the isolation on a rigid superstructure and
carries that model's bias (on m, k, μ) into the synthesis. Once stage 2 and λ are
known, stage 1 is repeated with the flexible (1 + N)-DOF model — the identified superstructure at
scale λ on the isolation, each floor against its own record — warm-started from the rigid
result, and λ is calibrated again. One pass is enough: a second one leaves λ practically
unchanged (cost and effect of a pass: docs/identification.md, Synthesis).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from hbis.engine import Release
from hbis.engine.batch import ReleaseResponse, simulate_release
from hbis.errors import ConfigError
from hbis.identify.fitness import nrmse, superstructure_fitness
from hbis.identify.stage1 import (DEFAULT_SEARCH, PHYSICAL_NAMES, IsolationIdentification, IsolationParameters,
                                  identify_isolation, per_unit_mass)
from hbis.identify.stage2 import ModalSuperstructure
from hbis.model import BilinearBearing, Building, CoulombSliders, Superstructure, ViscousDamper

__all__ = ["Synthesis", "full_building", "refine_isolation", "synthesize"]


def full_building(isolation: IsolationParameters, superstructure: ModalSuperstructure | Superstructure, lam: float,
                  n_bearings: int = 16) -> Building:
    """The 4-DOF (1 + N) building of the two stages with superstructure mass scale ``lam``.

    Parameters
    ----------
    isolation : IsolationParameters
        Stage-1 result with a known mass (``isolation.m`` not None).
    superstructure : ModalSuperstructure or Superstructure
        Stage-2 result (or its superstructure, at λ = 1).
    lam : float
        Superstructure scale λ: floor masses, K_ss and C_ss multiplied by λ.
    n_bearings : int

    Raises
    ------
    ConfigError
        No mass scale from stage 1, or ``lam`` leaves no mass for the base.
    """
    ph = isolation.physical()
    if ph is None:
        raise ConfigError("synthesis needs the building mass: stage 1 had no push force and no given mass")
    ss = (superstructure.superstructure if isinstance(superstructure, ModalSuperstructure) else superstructure
          ).scaled(lam)
    base = ph["m"] - float(ss.masses.sum())
    if not base > 0:
        raise ConfigError(f"synthesis: λ = {lam} puts {ss.masses.sum():.1f} t on the floors, "
                          f"more than the building mass {ph['m']:.1f} t")
    c = 2 * ph["zeta"] * math.sqrt(n_bearings * ph["k0"] * ph["m"])
    return Building(
        base, ss,
        bearings=(BilinearBearing(ph["k0"], ph["k1"], ph["Q"], count=n_bearings),),
        sliders=(CoulombSliders(ph["mu"], isolation.N),),
        dampers=(ViscousDamper(c),) if c > 0 else (),
    )


@dataclass(frozen=True)
class Synthesis:
    """Result of :func:`synthesize`.

    Attributes
    ----------
    building : Building
        The calibrated full model.
    lam : float
        Calibrated superstructure mass scale λ.
    superstructure_mass : float
        λ Σ m_i [t].
    base_mass : float
        m − λ Σ m_i [t].
    lambda_on_bound : str or None
        ``"lower"``/``"upper"`` when λ ended within 0.1 % of a bound of its search.
    fitness : float
        Eq 3.18 at λ over the calibration window.
    response : ReleaseResponse
        The model's release test on the records' samples (one candidate: index 0).
    nrmse : dict of str → tuple of float
        NRMSE [%] per channel over the whole record: ``disp``, ``vel``, ``acc`` per level,
        ``rel_vel``, ``rel_acc``, ``rel_disp`` per floor.
    nrmse_window : dict of str → tuple of float
        ``rel_vel``, ``rel_acc`` per floor over the calibration window (stage 2's window).
    """

    building: Building
    lam: float
    superstructure_mass: float
    base_mass: float
    lambda_on_bound: str | None
    fitness: float
    response: ReleaseResponse
    nrmse: dict[str, tuple[float, ...]]
    nrmse_window: dict[str, tuple[float, ...]]


def synthesize(isolation: IsolationParameters, superstructure: ModalSuperstructure, *, disp: np.ndarray,
               vel: np.ndarray, acc: np.ndarray, dt: float, u0: float, ramp_s: float = 0.02,
               window_s: float = 2.0, lam_bounds: tuple[float, float] = (0.5, 2.0),
               n_bearings: int = 16) -> Synthesis:
    """Combine the stages, calibrate λ, simulate, and compare with the records.

    Parameters
    ----------
    isolation : IsolationParameters
        Stage 1 (with its mass).
    superstructure : ModalSuperstructure
        Stage 2.
    disp, vel, acc : ndarray, shape (n_levels, n_samples)
        Processed absolute displacement [m], velocity [m/s], acceleration [m/s²] of every level
        from t1 (``ProcessedTest.disp``, ``.vel``, ``.acc``); relative quantities are formed
        from them.
    dt : float
        Sampling interval [s].
    u0 : float
        Push displacement [m].
    ramp_s : float
        Release ramp [s].
    window_s : float
        Calibration window from t1 [s] (stage 2's 2 s).
    lam_bounds : (float, float)
        Search interval of λ; its upper end is cut so that the base keeps 1 % of the mass.

    Returns
    -------
    Synthesis
    """
    disp, vel, acc = (np.asarray(x, dtype=float) for x in (disp, vel, acc))
    n_lev = superstructure.n_floors + 1
    for name, x in (("disp", disp), ("vel", vel), ("acc", acc)):
        if x.ndim != 2 or x.shape[0] != n_lev or x.shape != disp.shape:
            raise ConfigError(f"synthesis: {name} has shape {x.shape}; expected ({n_lev}, n_samples) like disp")
    ph = isolation.physical()
    if ph is None:
        raise ConfigError("synthesis needs the building mass: stage 1 had no push force and no given mass")
    lo, hi = (float(b) for b in lam_bounds)
    hi = min(hi, 0.99 * ph["m"] / float(superstructure.masses.sum()))
    if not 0 < lo < hi:
        raise ConfigError(f"synthesis: λ bounds {lam_bounds} leave no admissible interval (upper end cut to {hi:.4g} "
                          "so that the base keeps 1 % of the mass)")
    n = disp.shape[1]
    n_w = min(n, int(round(window_s / dt)) + 1)
    if n_w < 2:
        raise ConfigError(f"synthesis: window_s = {window_s} s holds fewer than 2 samples")
    rel_v, rel_a, rel_u = vel[1:] - vel[0], acc[1:] - acc[0], disp[1:] - disp[0]

    def run(building: Building, n_samples: int) -> ReleaseResponse:
        return simulate_release([building], Release(u0, ramp_s), dt, n_samples)

    def objective(lam: float) -> float:
        r = run(full_building(isolation, superstructure, lam, n_bearings), n_w)
        return float(superstructure_fitness(rel_v[:, :n_w], rel_a[:, :n_w], r.v[0, 1:] - r.v[0, :1],
                                            r.a_abs[0, 1:] - r.a_abs[0, :1]))

    opt = minimize_scalar(objective, bounds=(lo, hi), method="bounded", options={"xatol": 1e-4 * (hi - lo)})
    lam = float(opt.x)
    z = (lam - lo) / (hi - lo)
    on_bound = "lower" if z <= 1e-3 else "upper" if z >= 1 - 1e-3 else None
    building = full_building(isolation, superstructure, lam, n_bearings)
    resp = run(building, n)
    u, v, a = resp.u[0], resp.v[0], resp.a_abs[0]
    errors = {
        "disp": nrmse(disp, u), "vel": nrmse(vel, v), "acc": nrmse(acc, a),
        "rel_disp": nrmse(rel_u, u[1:] - u[0]), "rel_vel": nrmse(rel_v, v[1:] - v[0]),
        "rel_acc": nrmse(rel_a, a[1:] - a[0]),
    }
    window = {"rel_vel": nrmse(rel_v[:, :n_w], v[1:, :n_w] - v[0, :n_w]),
              "rel_acc": nrmse(rel_a[:, :n_w], a[1:, :n_w] - a[0, :n_w])}
    return Synthesis(
        building=building,
        lam=lam,
        superstructure_mass=float(building.superstructure.masses.sum()),
        base_mass=building.base_mass,
        lambda_on_bound=on_bound,
        fitness=float(opt.fun),
        response=resp,
        nrmse={k: tuple(v.tolist()) for k, v in errors.items()},
        nrmse_window={k: tuple(v.tolist()) for k, v in window.items()},
    )


def refine_isolation(isolation: IsolationParameters, superstructure: ModalSuperstructure, lam: float, *,
                     disp: np.ndarray, vel: np.ndarray, dt: float, u0: float, push_force_kN: float | None,
                     ramp_s: float = 0.02, n_bearings: int = 16, runs: int = 1, seed: int = 1,
                     sigma0: float = 0.05, scheduler=None) -> IsolationIdentification:
    """Stage 1 again on the flexible model of the synthesis (module notes), warm-started.

    Parameters
    ----------
    isolation : IsolationParameters
        The rigid stage-1 result (with its mass): start point.
    superstructure : ModalSuperstructure
        Stage 2.
    lam : float
        The synthesis' superstructure scale λ.
    disp, vel : ndarray, shape (n_levels, n_samples)
        Absolute displacements [m] and velocities [m/s] of every level from t1.
    dt, u0, push_force_kN, ramp_s, n_bearings
        As for :func:`hbis.identify.stage1.identify_isolation` (the mass comes from the push force
        again, or is kept when there is none).
    runs, seed, sigma0, scheduler
        CMA-ES settings of the refit (a warm start: one run with small steps).

    Returns
    -------
    IsolationIdentification
        With ``model == "flexible"``.
    """
    ph = isolation.physical()
    if ph is None:
        raise ConfigError("synthesis needs the building mass: stage 1 had no push force and no given mass")
    floors = per_unit_mass(superstructure.superstructure.scaled(lam), ph["m"])
    # stage 1 searched ratios, so the rigid result can lie outside the physical default bounds (a
    # k0/m inside its ratio range at another mass): such a bound moves to half or twice the start
    lo, hi = DEFAULT_SEARCH["lower"], DEFAULT_SEARCH["upper"]
    lower = {k: lo[k] if ph[k] >= lo[k] else ph[k] / 2 for k in PHYSICAL_NAMES}
    upper = {k: hi[k] if ph[k] <= hi[k] else ph[k] * 2 for k in PHYSICAL_NAMES}
    return identify_isolation(disp, vel, dt, u0, push_force_kN=push_force_kN,
                              mass_t=None if push_force_kN is not None else ph["m"],
                              x0={k: ph[k] for k in PHYSICAL_NAMES}, lower=lower, upper=upper, sigma0=sigma0,
                              ramp_s=ramp_s, N=isolation.N,
                              n_bearings=n_bearings, runs=runs, seed=seed, scheduler=scheduler, progress=False,
                              superstructure=floors)
