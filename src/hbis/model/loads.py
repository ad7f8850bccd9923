"""Loads and initial states of a simulation: model-layer descriptions (numpy only).

The engine (:mod:`hbis.engine`) runs them; a config's ``[load]`` table gives one of them.
A load says two things: the external force history P(t) on the DOFs (kN), and the
state the building starts from.  Three kinds cover the method:

* :class:`Release` — push-and-release test (Sec 4.7.2, Fig 4.5): every DOF at the
  push displacement ``u0`` (the superstructure undeformed and at rest), the
  rubber at the end of a monotonic loading branch from zero, friction sliding in
  the push direction, and the push load ``P0 = B_e F_e + B_f F_f + F_s`` (F_s the
  stiffening springs) on the isolation DOFs falling linearly to zero over ``ramp_s``.
* :class:`GroundAcceleration` — P = −M·1·ü_g (relative coordinates), at rest.
* :class:`ForceHistory` — any sampled P(t), at rest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from hbis.errors import ConfigError, ModelError
from hbis.model.assembly import Assembly, Building, spring_forces

__all__ = ["Release", "GroundAcceleration", "ForceHistory", "InitialState"]


class InitialState(NamedTuple):
    """State at t = 0: displacements and velocities (m, m/s), rubber plastic
    slips (m) and friction forces (kN)."""

    u: np.ndarray
    v: np.ndarray
    up: np.ndarray
    Ff: np.ndarray


def _at_rest(asm: Assembly) -> InitialState:
    n = asm.n_dof
    return InitialState(np.zeros(n), np.zeros(n), np.zeros(asm.rubber.k_e.size),
                        np.zeros(asm.friction.F_f0.size))


def _interp(dt: float, samples: np.ndarray, time: np.ndarray) -> np.ndarray:
    """Linear interpolation of uniformly sampled rows; zero beyond the record."""
    t = np.arange(samples.shape[0]) * dt
    out = np.empty((time.size,) + samples.shape[1:])
    if samples.ndim == 1:
        out[:] = np.interp(time, t, samples, left=0.0, right=0.0)
    else:
        for k in range(samples.shape[1]):
            out[:, k] = np.interp(time, t, samples[:, k], left=0.0, right=0.0)
    return out


@dataclass(frozen=True)
class Release:
    """Push-and-release test load.

    Parameters
    ----------
    u0_m : float
        Push displacement of every DOF at release, m.
    ramp_s : float
        Duration of the linear release of the push load, s (0 = sudden).
    """

    u0_m: float
    ramp_s: float = 0.02

    def __post_init__(self):
        if not np.isfinite(self.u0_m):
            raise ConfigError(f"Release.u0_m must be finite, got {self.u0_m!r}")
        if not (np.isfinite(self.ramp_s) and self.ramp_s >= 0):
            raise ConfigError(f"Release.ramp_s must be >= 0, got {self.ramp_s!r}")

    def initial_state(self, asm: Assembly) -> InitialState:
        """State at the end of a monotonic push from zero to ``u0``."""
        rb, fr = asm.rubber, asm.friction
        u, up, Ff, _ = self.pushed_state(asm.n_dof, rb.B, rb.k_e, rb.k_h, rb.F_y, fr.B, fr.F_static, asm.springs)
        return InitialState(u, np.zeros(asm.n_dof), up, Ff)

    def pushed_state(self, n, Br, ke, kh, Fy, Bf, Ff0, springs=None):
        """Displacements, plastic slips, friction forces and push load P0 at
        release, for device parameters of any leading (batch) shape.

        Parameters: ``n`` DOFs; ``Br`` (n, R), ``Bf`` (n, F) device maps;
        ``ke, kh, Fy`` (..., R) and ``Ff0`` (..., F), the friction held at
        release (the breakaway capacity: the push is quasi-static); ``springs``
        (..., S, 4), the stiffening springs (rows of :class:`~hbis.model.Assembly`).
        Returns u (..., n), up (..., R), Ff (..., F), P0 (..., n).  The superstructure
        is undeformed, so K·u = 0 and P0 = B_e F_e + B_f F_f + F_s(u).
        """
        ke = np.asarray(ke, dtype=float)
        u = np.full(ke.shape[:-1] + (n,), float(self.u0_m))
        bu = u @ Br
        # monotonic loading: elastic while |k_e u| <= F_y, then on the yield branch
        Fp = np.clip(ke * bu, -Fy, Fy)
        up = (ke * bu - Fp) / (ke + kh)
        Ff = np.asarray(Ff0, dtype=float) * np.sign(self.u0_m)
        P0 = (ke * (bu - up)) @ Br.T + Ff @ Bf.T
        if springs is not None:
            P0 = P0 + spring_forces(springs, u)
        return u, up, Ff, P0

    def push_force(self, building: Building) -> float:
        """Jack force at release, |P0| [kN]: the quasi-static push holds the rubber at the end
        of its loading branch to ``u0``, the stiffening springs at ``u0`` and the friction at its
        breakaway capacity F_s, |P0| = |Σ F_e(u0) + Σ F_stiff(u0)| + F_s (:meth:`pushed_state`)."""
        asm = building.assemble()
        rb, fr = asm.rubber, asm.friction
        return float(abs(self.pushed_state(asm.n_dof, rb.B, rb.k_e, rb.k_h, rb.F_y, fr.B, fr.F_static,
                                           asm.springs)[3].sum()))

    def slip_delay(self, building: Building) -> float:
        """Time from the start of the release ramp to the slip onset [s].

        While the push load falls the sliders unload and reverse with the base at rest; the
        base slips once the load has fallen by 2 F_s, so Δt = 2 F_s/|P0| · ``ramp_s``
        (:meth:`push_force`; docs/signal.md). Zero without friction or push."""
        return float(self.delay(self.push_force(building), building.assemble().friction.F_static.sum()))

    def delay(self, push_force_kN, friction_kN):
        """Δt = 2 F_s/|P0| · ``ramp_s`` [s] of push forces |P0| and held friction forces F_s [kN]
        (broadcasts over candidates; 0 where there is no push)."""
        P0 = np.abs(np.asarray(push_force_kN, dtype=float))
        return np.where(P0 > 0, 2.0 * np.asarray(friction_kN, dtype=float) / np.where(P0 > 0, P0, 1.0), 0.0) \
            * self.ramp_s

    def mass_scale(self, building: Building, push_force_kN: float) -> float:
        """Factor on every mass and device force of ``building`` that makes its push force at
        release equal the measured |``push_force_kN``| [kN]. Free vibration fixes only
        force-to-mass ratios; the load-cell reading fixes the scale (shared/DATA_FORMAT.md)."""
        P0 = self.push_force(building)
        if not (math.isfinite(push_force_kN) and push_force_kN != 0 and P0 > 0):
            raise ModelError(f"mass from the push force: measured {push_force_kN!r} kN, model {P0!r} kN; "
                             "both must be finite and non-zero")
        return abs(push_force_kN) / P0

    def time_function(self, time: np.ndarray) -> np.ndarray:
        """Fraction of the push load acting at each time: 1 falling linearly to 0."""
        if self.ramp_s > 0:
            return np.clip(1.0 - time / self.ramp_s, 0.0, 1.0)
        return (time <= 0).astype(float)

    def forces(self, asm: Assembly, time: np.ndarray) -> np.ndarray:
        """P(t): the push load holding the initial state, released linearly."""
        rb, fr = asm.rubber, asm.friction
        P0 = self.pushed_state(asm.n_dof, rb.B, rb.k_e, rb.k_h, rb.F_y, fr.B, fr.F_static, asm.springs)[3]
        return self.time_function(time)[:, None] * P0[None, :]

    def ground_acceleration(self, time: np.ndarray) -> np.ndarray:
        """Ground acceleration ü_g(t), m/s² (zero: the foundation does not move)."""
        return np.zeros_like(time)


@dataclass(frozen=True)
class GroundAcceleration:
    """Ground acceleration record; the building starts at rest, undeformed.

    Parameters
    ----------
    dt : float
        Sampling step of the record, s.
    acc : array_like, shape (n_samples,)
        Ground acceleration, m/s² (linearly interpolated between samples; zero
        after the end of the record).
    scale : float
        Factor applied to the record.
    """

    dt: float
    acc: np.ndarray
    scale: float = 1.0

    def __post_init__(self):
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ConfigError(f"GroundAcceleration.dt must be > 0, got {self.dt!r}")
        acc = np.asarray(self.acc, dtype=float)
        if acc.ndim != 1 or acc.size < 2:
            raise ConfigError("GroundAcceleration.acc must be a 1-D record of at least 2 samples")
        bad = np.flatnonzero(~np.isfinite(acc))
        if bad.size:
            raise ConfigError(f"GroundAcceleration.acc has a non-finite sample at index {bad[0]}")
        if not np.isfinite(self.scale):
            raise ConfigError(f"GroundAcceleration.scale must be finite, got {self.scale!r}")
        acc.setflags(write=False)
        object.__setattr__(self, "acc", acc)

    @property
    def duration(self) -> float:
        """Record length, s."""
        return (self.acc.size - 1) * self.dt

    def initial_state(self, asm: Assembly) -> InitialState:
        """At rest, undeformed."""
        return _at_rest(asm)

    def ground_acceleration(self, time: np.ndarray) -> np.ndarray:
        """ü_g on the simulation grid, m/s²."""
        return self.scale * _interp(self.dt, self.acc, time)

    def forces(self, asm: Assembly, time: np.ndarray) -> np.ndarray:
        """P(t) = −M·1·ü_g(t), kN."""
        ug = self.ground_acceleration(time)
        return -ug[:, None] * np.diag(asm.M)[None, :]


@dataclass(frozen=True)
class ForceHistory:
    """Sampled external forces on the DOFs; the building starts at rest.

    Parameters
    ----------
    dt : float
        Sampling step, s.
    P : array_like, shape (n_samples, n_dof)
        Forces, kN (linearly interpolated; zero after the record).
    """

    dt: float
    P: np.ndarray

    def __post_init__(self):
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ConfigError(f"ForceHistory.dt must be > 0, got {self.dt!r}")
        P = np.asarray(self.P, dtype=float)
        if P.ndim != 2 or not np.all(np.isfinite(P)):
            raise ConfigError("ForceHistory.P must be a finite 2-D array (samples × DOFs)")
        P.setflags(write=False)
        object.__setattr__(self, "P", P)

    def initial_state(self, asm: Assembly) -> InitialState:
        """At rest, undeformed."""
        if self.P.shape[1] != asm.n_dof:
            raise ConfigError(
                f"ForceHistory.P has {self.P.shape[1]} columns, the model has {asm.n_dof} DOFs"
            )
        return _at_rest(asm)

    def ground_acceleration(self, time: np.ndarray) -> np.ndarray:
        """Zero: forces act on a fixed foundation."""
        return np.zeros_like(time)

    def forces(self, asm: Assembly, time: np.ndarray) -> np.ndarray:
        """P on the simulation grid, kN."""
        return _interp(self.dt, self.P, time)
