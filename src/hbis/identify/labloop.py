"""Bilinear bearing parameters from a measured force–displacement loop (Sec 3.2–3.3).

The bearing is driven in *device-test mode*: the stroke u(t) is imposed and the force comes out.
The bilinear law with kinematic hardening (Fig 3.7a) is a spring ``k_e = k0`` in series with a
spring ``k_h = k0 k1/(k0 − k1)`` in parallel with a plastic slider of strength
``F_y = Q k0/(k0 − k1)``; its loading branch is ``F = Q + k1 u`` beyond ``u_y = Q/(k0 − k1)``.
:func:`bilinear_force` integrates it by return mapping, which is exact for a stroke that is
linear between samples (each step is monotonic).

The fit (Eq 3.2) matches the area and the second moments of area of one measured cycle of the
loop in the (u, F) plane, with CMA-ES over (k0, k1, Q). Candidates outside the physical domain
``k0 > k1, k0 > 0, Q > 0`` are not simulated but given :data:`NONPHYSICAL_FITNESS` plus their
distance to it; :func:`bilinear_issues` names what is wrong with a solution (the non-physical
local minima of Table 3.2, a parameter on its bound, a loop that never yields).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from hbis.errors import ConfigError
from hbis.identify.cmaes import IdentificationResult, ParameterSpace, minimize
from hbis.model.devices import plastic_slip

__all__ = [
    "NONPHYSICAL_FITNESS",
    "bilinear_force",
    "LoopProperties",
    "loop_properties",
    "cycle_bounds",
    "loop_fitness",
    "bilinear_issues",
    "BilinearLoopFitness",
    "LabLoopResult",
    "identify_bilinear_loop",
]

#: Fitness of a candidate outside k0 > k1, k0 > 0, Q > 0 (Eq 3.2 of a sensible fit is ≪ 1).
NONPHYSICAL_FITNESS = 1e3
_NAMES = ("k0", "k1", "Q")


#: The bilinear return map of the model layer, compiled for the candidate loop.
_slip = numba.njit(cache=True)(plastic_slip)


@numba.njit(cache=True)
def _return_mapping(u, k_e, k_h, F_y, F):  # pragma: no cover - compiled
    n_c, n_t = F.shape
    for c in range(n_c):
        ke, kh, fy = k_e[c], k_h[c], F_y[c]
        up = 0.0
        for k in range(n_t):
            up = _slip(u[k], up, ke, kh, fy)
            F[c, k] = ke * (u[k] - up)


def bilinear_force(u: np.ndarray, k0: Any, k1: Any, Q: Any) -> np.ndarray:
    """Force history of a bilinear (kinematic hardening) bearing under an imposed stroke.

    Parameters
    ----------
    u : ndarray, shape (n_samples,)
        Imposed displacement [m]. The bearing starts undeformed at u = 0; the first step goes
        from 0 to ``u[0]``.
    k0, k1 : float or ndarray, shape (...)
        Elastic and post-elastic stiffness [kN/m], ``k0 > k1``, ``k0 > 0``.
    Q : float or ndarray, shape (...)
        Characteristic strength [kN], > 0.

    Returns
    -------
    ndarray, shape (..., n_samples)
        Force [kN]; exact for a stroke linear between samples.
    """
    u = np.ascontiguousarray(u, dtype=float)
    if u.ndim != 1 or not np.all(np.isfinite(u)):
        raise ConfigError(f"bilinear_force: stroke must be a finite 1-D array, got shape {u.shape}")
    k0, k1, Q = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (k0, k1, Q)))
    if np.any(~(k0 > k1)) or np.any(~(k0 > 0)) or np.any(~(Q > 0)):
        raise ConfigError(f"bilinear_force: need k0 > k1, k0 > 0, Q > 0; got k0={k0}, k1={k1}, Q={Q}")
    shape = k0.shape
    ke = k0.ravel()
    kh = (k0 * k1 / (k0 - k1)).ravel()
    fy = (Q * k0 / (k0 - k1)).ravel()
    F = np.empty((ke.size, u.size))
    _return_mapping(u, ke, kh, fy, F)
    return F.reshape(shape + (u.size,))


@dataclass(frozen=True)
class LoopProperties:
    """Area and second moments of area of a closed loop in the (u, F) plane (Eq 3.2).

    Attributes
    ----------
    area : float or ndarray
        ∮ enclosed area [kN·m] = energy dissipated in the cycle.
    I_uu : float or ndarray
        ∫∫ u² dA [m³·kN].
    I_ff : float or ndarray
        ∫∫ F² dA [kN³·m].
    I_uf : float or ndarray
        ∫∫ u F dA [m²·kN²].

    Moments are about the origin (u = 0, F = 0), signs taken for a positive area whatever
    the direction the loop is traversed.
    """

    area: np.ndarray
    I_uu: np.ndarray
    I_ff: np.ndarray
    I_uf: np.ndarray

    def as_array(self) -> np.ndarray:
        """Stack (area, I_uu, I_ff, I_uf) on a last axis."""
        return np.stack([self.area, self.I_uu, self.I_ff, self.I_uf], axis=-1)


def loop_properties(u: np.ndarray, F: np.ndarray) -> LoopProperties:
    """Area and second moments of the polygon (u_i, F_i), closed from the last to the first point.

    Parameters
    ----------
    u : ndarray, shape (..., n)
    F : ndarray, shape (..., n)
        Broadcast against each other (one stroke, many candidate forces).

    Returns
    -------
    LoopProperties
        Green's-theorem polygon formulas, exact for the polygon.
    """
    u, F = np.broadcast_arrays(np.asarray(u, dtype=float), np.asarray(F, dtype=float))
    if u.shape[-1] < 3:
        raise ConfigError(f"loop_properties: a loop needs at least 3 points, got {u.shape[-1]}")
    x0, y0 = u, F
    x1, y1 = np.roll(u, -1, axis=-1), np.roll(F, -1, axis=-1)
    cross = x0 * y1 - x1 * y0
    area = 0.5 * cross.sum(axis=-1)
    i_ff = (cross * (y0**2 + y0 * y1 + y1**2)).sum(axis=-1) / 12
    i_uu = (cross * (x0**2 + x0 * x1 + x1**2)).sum(axis=-1) / 12
    i_uf = (cross * (x0 * y1 + 2 * x0 * y0 + 2 * x1 * y1 + x1 * y0)).sum(axis=-1) / 24
    sign = np.where(area < 0, -1.0, 1.0)
    return LoopProperties(area=sign * area, I_uu=sign * i_uu, I_ff=sign * i_ff, I_uf=sign * i_uf)


def cycle_bounds(u: np.ndarray, which: int = -1) -> tuple[int, int]:
    """Sample range ``(start, stop)`` of one full cycle between upward crossings of the mean.

    Parameters
    ----------
    u : ndarray, shape (n_samples,)
        Stroke of a cyclic test.
    which : int
        Index of the cycle among the complete ones (−1: the last, 2: the third).
    """
    u = np.asarray(u, dtype=float)
    c = u - 0.5 * (u.max() + u.min())
    up = np.flatnonzero((c[:-1] < 0) & (c[1:] >= 0)) + 1
    if c.size > 1 and c[0] == 0 and c[1] > 0:  # a stroke that starts on an upward crossing
        up = np.concatenate([[0], up])
    if up.size < 2:
        raise ConfigError(f"cycle_bounds: the stroke holds {max(up.size - 1, 0)} complete cycles")
    n_cycles = up.size - 1
    if not -n_cycles <= which < n_cycles:
        raise ConfigError(f"cycle_bounds: cycle {which} requested, the stroke holds {n_cycles}")
    i = which % n_cycles
    return int(up[i]), int(up[i + 1])


def loop_fitness(measured: LoopProperties, model: LoopProperties) -> np.ndarray:
    """Eq 3.2: sum of squared relative differences of area and the three second moments."""
    e = measured.as_array()
    if np.any(e == 0):
        raise ConfigError(f"loop_fitness: a measured loop property is zero ({e}); Eq 3.2 cannot normalise it")
    return np.sum(((model.as_array() - e) / e) ** 2, axis=-1)


def bilinear_issues(
    k0: float, k1: float, Q: float, *, amplitude: float | None = None, space: ParameterSpace | None = None
) -> tuple[str, ...]:
    """What is non-physical or unidentified about a bilinear solution (Table 3.2).

    Parameters
    ----------
    k0, k1 : float
        [kN/m].
    Q : float
        [kN].
    amplitude : float, optional
        Stroke amplitude of the fitted cycle [m]; flags a loop that never yields (u_y ≥ amplitude:
        k0 and Q are then not separately identified).
    space : ParameterSpace, optional
        Flags parameters that ended within 0.1 % of the range of a bound.

    Returns
    -------
    tuple of str
        Empty for a physical, interior solution.
    """
    issues = []
    if not k0 > 0:
        issues.append(f"k0 = {k0:.4g} kN/m is not positive")
    if not k1 < k0:
        issues.append(f"k1 = {k1:.4g} kN/m is not below k0 = {k0:.4g} kN/m (no post-elastic branch)")
    if not k1 >= 0:
        issues.append(f"k1 = {k1:.4g} kN/m is negative (softening)")
    if not Q > 0:
        issues.append(f"Q = {Q:.4g} kN is not positive")
    if not issues and amplitude is not None and Q / (k0 - k1) >= amplitude:
        issues.append(f"u_y = {Q / (k0 - k1):.4g} m >= stroke amplitude {amplitude:.4g} m: the loop never yields")
    if space is not None:
        for name, side in zip(space.names, space.on_bound(np.array([k0, k1, Q]))):
            if side is not None:
                issues.append(f"{name} on its {side} bound")
    return tuple(issues)


@dataclass(frozen=True)
class BilinearLoopFitness:
    """Batched Eq 3.2 fitness of (k0, k1, Q) candidates for one measured loop.

    Parameters
    ----------
    stroke : ndarray, shape (n_samples,)
        Imposed displacement [m] from the start of the test (the model is driven from rest).
    measured : LoopProperties
        Properties of the measured cycle ``stroke[start:stop]``, ``force[start:stop]``.
    start, stop : int
        The cycle compared.
    """

    stroke: np.ndarray
    measured: LoopProperties
    start: int
    stop: int

    def __call__(self, X: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, dtype=float))
        k0, k1, Q = X[:, 0], X[:, 1], X[:, 2]
        violation = np.maximum(k1 - k0, 0) / np.abs(k0).clip(1e-300) + np.maximum(-k0, 0) + np.maximum(-Q, 0)
        ok = (k0 > k1) & (k0 > 0) & (Q > 0)
        f = NONPHYSICAL_FITNESS * (1 + violation)
        if np.any(ok):
            F = bilinear_force(self.stroke[: self.stop], k0[ok], k1[ok], Q[ok])[:, self.start:]
            f[ok] = loop_fitness(self.measured, loop_properties(self.stroke[self.start:self.stop], F))
        return f


@dataclass(frozen=True)
class LabLoopResult:
    """Result of :func:`identify_bilinear_loop`.

    Attributes
    ----------
    k0, k1 : float
        [kN/m] of the best run without issues (or of the best run if every run has issues).
    Q : float
        [kN].
    fitness : float
        Eq 3.2 of that solution.
    physical : bool
        False if every run ended with an issue (then ``k0, k1, Q`` carry ``run_issues``).
    run_issues : tuple of tuple of str
        :func:`bilinear_issues` of every run (IPOP order).
    identification : IdentificationResult
    cycle : tuple of int
        ``(start, stop)`` samples of the fitted cycle.
    """

    k0: float
    k1: float
    Q: float
    fitness: float
    physical: bool
    run_issues: tuple[tuple[str, ...], ...]
    identification: IdentificationResult
    cycle: tuple[int, int]


def identify_bilinear_loop(
    stroke: np.ndarray,
    force: np.ndarray,
    space: ParameterSpace,
    *,
    cycle: tuple[int, int] | None = None,
    runs: int = 10,
    seed: int = 1,
    popsize: int | None = None,
    options: Mapping[str, Any] | None = None,
    scheduler: Any = "local",
    checkpoint: Any = None,
    progress: bool | None = None,
    tol_x: float = 0.005,
    tol_f: float = 0.01,
) -> LabLoopResult:
    """Fit (k0, k1, Q) of a bilinear bearing to a measured loop by Eq 3.2 (Sec 3.3.2).

    Parameters
    ----------
    stroke : ndarray, shape (n_samples,)
        Imposed displacement [m], from the start of the test (the bearing undeformed at u = 0).
    force : ndarray, shape (n_samples,)
        Measured force of *one* bearing [kN] (halve a double-shear pair's force).
    space : ParameterSpace
        Names exactly ``("k0", "k1", "Q")``, units kN/m, kN/m, kN.
    cycle : (int, int), optional
        Samples ``(start, stop)`` of the cycle to match; default the last complete cycle
        (:func:`cycle_bounds`); the thesis uses the third.
    runs, seed, popsize, options, scheduler, checkpoint, progress, tol_x, tol_f
        Passed to :func:`hbis.identify.cmaes.minimize`.

    Returns
    -------
    LabLoopResult
    """
    u = np.asarray(stroke, dtype=float)
    F = np.asarray(force, dtype=float)
    if u.ndim != 1 or u.shape != F.shape:
        raise ConfigError(f"identify_bilinear_loop: stroke {u.shape} and force {F.shape} must be equal 1-D arrays")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(F))):
        raise ConfigError("identify_bilinear_loop: stroke or force contains non-finite samples")
    if tuple(space.names) != _NAMES:
        raise ConfigError(f"identify_bilinear_loop: parameters must be {_NAMES}, got {space.names}")
    start, stop = cycle_bounds(u) if cycle is None else (int(cycle[0]), int(cycle[1]))
    if not 0 <= start < stop <= u.size or stop - start < 3:
        raise ConfigError(f"identify_bilinear_loop: cycle {(start, stop)} is not a range of >= 3 samples in 0..{u.size}")
    measured = loop_properties(u[start:stop], F[start:stop])
    fitness = BilinearLoopFitness(stroke=u, measured=measured, start=start, stop=stop)
    result = minimize(
        fitness, space, runs=runs, seed=seed, popsize=popsize, options=options, scheduler=scheduler,
        checkpoint=checkpoint, progress=progress, tol_x=tol_x, tol_f=tol_f,
    )
    amplitude = 0.5 * (u[start:stop].max() - u[start:stop].min())
    issues = tuple(bilinear_issues(*r.x, amplitude=amplitude, space=space) for r in result.runs)
    clean = [i for i, iss in enumerate(issues) if not iss]
    pick = min(clean, key=lambda i: result.runs[i].f) if clean else int(np.argmin([r.f for r in result.runs]))
    k0, k1, Q = result.runs[pick].x
    return LabLoopResult(
        k0=k0, k1=k1, Q=Q, fitness=result.runs[pick].f, physical=bool(clean), run_issues=issues,
        identification=result, cycle=(start, stop),
    )
