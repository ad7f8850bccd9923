"""Global assembly of the isolated building (Eqs 4.1–4.8).

Degrees of freedom: ``u = (u_b, u_1, ..., u_N)`` relative to the ground, base first.
The superstructure matrices act on the displacements relative to the base,
``u_s,rel = T_s u`` with ``T_s = (-1, I)`` (Eq 4.4b); the isolation's linear parts
(viscous dampers) act on ``u_b = T_b u`` with ``T_b = (1, 0)`` (Eq 4.4a), so

    K = T_bᵀ k_b T_b + T_sᵀ K_ss T_s,   C = T_bᵀ c_b T_b + T_sᵀ C_ss T_s   (Eqs 4.6, 4.8).

Non-linear devices are collected into *lumped groups*: devices that act on the
same DOF with the same kinematics are summed.  For Coulomb sliders this is
required, not only convenient: sliders on one rigid DOF have identical slip
rates, so only the sum of their forces is determined and the MLF matrix D would be
singular (DESIGN.md).  Rubber bearings are lumped when they also share the yield
displacement and the ratio k1/k0 (then their sum is again one bilinear bearing);
otherwise they stay separate groups, which keeps D positive definite through
their elastic compliance.  Stiffening springs are elastic forces the step applies
explicitly (no unknown of the box QP), one row each.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from hbis.errors import ModelError
from hbis.model import _validate as check
from hbis.model.devices import (BilinearBearing, CoulombSliders, StiffeningSpring, VelocityDependentSliders,
                                ViscousDamper, stiffening_force)
from hbis.model.superstructure import Superstructure

__all__ = ["Building", "Assembly", "RubberGroups", "FrictionGroups", "spring_forces"]


@dataclass(frozen=True)
class RubberGroups:
    """Lumped bilinear rubber groups (one column each).

    Attributes
    ----------
    B : ndarray, shape (n_dof, R)
        Device map B_e: column r is the unit vector of the group's DOF.
    k_e, k_h, F_y : ndarray, shape (R,)
        Series spring (kN/m), hardening spring (kN/m) and plastic strength (kN).
    """

    B: np.ndarray
    k_e: np.ndarray
    k_h: np.ndarray
    F_y: np.ndarray

    @property
    def k1(self) -> np.ndarray:
        """Post-yield stiffness k_e·k_h/(k_e + k_h), kN/m."""
        return self.k_e * self.k_h / (self.k_e + self.k_h)


@dataclass(frozen=True)
class FrictionGroups:
    """Lumped friction groups, one per DOF that carries sliders.

    The capacity of group j at slip speed |v| is the sum over its member slider
    groups k of N_k·(μmax_k − (μmax_k − μmin_k)·exp(−|v|/vref_k)); a stuck group
    holds up to Σ N_k·μs_k.  For Coulomb sliders μmin = μmax = μs.

    Attributes
    ----------
    B : ndarray, shape (n_dof, F)
        Device map B_f.
    F_f0 : ndarray, shape (F,)
        Largest force of each group, kN (its sliding force for Coulomb sliders).
    laws : ndarray, shape (K, 6)
        Member laws: group index, N·count (kN), μ_min, μ_max, v_ref (m/s), μ_static.
    """

    B: np.ndarray
    F_f0: np.ndarray
    laws: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))

    def __post_init__(self):
        if self.laws.shape[0] == 0 and self.F_f0.size:
            # Coulomb groups given by their force alone
            laws = np.array([[j, f, 1.0, 1.0, 1.0, 1.0] for j, f in enumerate(self.F_f0)], dtype=float)
            object.__setattr__(self, "laws", laws.reshape(-1, 6))

    @property
    def F_static(self) -> np.ndarray:
        """Breakaway force of each group, kN."""
        out = np.zeros(self.F_f0.size)
        np.add.at(out, self.laws[:, 0].astype(int), self.laws[:, 1] * self.laws[:, 5])
        return out


@dataclass(frozen=True)
class Assembly:
    """Global matrices and device maps of a building.

    Attributes
    ----------
    M : ndarray, shape (n, n)
        Mass matrix, t (diagonal).
    C : ndarray, shape (n, n)
        Damping matrix, kN·s/m.
    K : ndarray, shape (n, n)
        Stiffness matrix, kN/m.
    rubber : RubberGroups
    friction : FrictionGroups
    springs : ndarray, shape (S, 4)
        Stiffening springs, one row each: DOF, count·k (kN/m), onset u_s (m), exponent
        (:func:`hbis.model.devices.stiffening_force`).
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    rubber: RubberGroups
    friction: FrictionGroups
    springs: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))

    @property
    def n_dof(self) -> int:
        """Number of degrees of freedom (base + floors)."""
        return self.M.shape[0]

    def spring_forces(self, u) -> np.ndarray:
        """Forces of the stiffening springs on the DOFs at displacements ``u`` (..., n) [m], kN."""
        return spring_forces(self.springs, u)


def spring_forces(springs: np.ndarray, u) -> np.ndarray:
    """Forces on the DOFs (..., n) of stiffening springs ``springs`` ((S, 4) rows of
    :class:`Assembly`, or (..., S, 4) for a batch) at displacements ``u`` (..., n) [m], kN."""
    u = np.asarray(u, dtype=float)
    out = np.zeros(u.shape)
    springs = np.asarray(springs, dtype=float)
    for s in range(springs.shape[-2]):
        row = springs[..., s, :]
        d = int(np.ravel(row[..., 0])[0])  # one topology: the same DOF for every candidate
        out[..., d] += stiffening_force(u[..., d], row[..., 1], row[..., 2], row[..., 3])
    return out


@dataclass(frozen=True)
class Building:
    """A base-isolated building: base slab, superstructure and isolation devices.

    Parameters
    ----------
    base_mass : float
        Mass of the base slab just above the isolation, t (for a rigid
        superstructure, the whole building mass).
    superstructure : Superstructure or None
        The floors above the base; ``None`` for the rigid-superstructure model
        of Eq 3.3 (one DOF).
    bearings : tuple of BilinearBearing
    sliders : tuple of CoulombSliders or VelocityDependentSliders
    dampers : tuple of ViscousDamper
    springs : tuple of StiffeningSpring
    """

    base_mass: float
    superstructure: Superstructure | None = None
    bearings: tuple[BilinearBearing, ...] = field(default=())
    sliders: tuple[CoulombSliders, ...] = field(default=())
    dampers: tuple[ViscousDamper, ...] = field(default=())
    springs: tuple[StiffeningSpring, ...] = field(default=())

    def __post_init__(self):
        name = type(self).__name__
        object.__setattr__(self, "base_mass", check.positive(name, "base_mass", self.base_mass))
        if self.superstructure is not None and not isinstance(self.superstructure, Superstructure):
            raise ModelError(f"{name}.superstructure must be a Superstructure, got {self.superstructure!r}")
        for fld, kind in (("bearings", BilinearBearing), ("sliders", (CoulombSliders, VelocityDependentSliders)),
                          ("dampers", ViscousDamper), ("springs", StiffeningSpring)):
            items = tuple(getattr(self, fld))
            for i, d in enumerate(items):
                if not isinstance(d, kind):
                    raise ModelError(f"{name}.{fld}[{i}] must be a device of kind {fld}, got {d!r}")
                if d.dof >= self.n_dof:
                    raise ModelError(f"{name}.{fld}[{i}].dof must be < {self.n_dof}, got {d.dof}")
            object.__setattr__(self, fld, items)

    @property
    def n_dof(self) -> int:
        """Number of degrees of freedom: base + floors."""
        return 1 + (self.superstructure.n_floors if self.superstructure is not None else 0)

    @property
    def total_mass(self) -> float:
        """Base plus floor masses, t."""
        return self.base_mass + (float(self.superstructure.masses.sum()) if self.superstructure else 0.0)

    def assemble(self) -> Assembly:
        """Return the global M, C, K (Eqs 4.6–4.8) and the lumped device groups (computed once
        per building: the description is frozen)."""
        return self._assembly

    @functools.cached_property
    def _assembly(self) -> Assembly:
        n = self.n_dof
        ss = self.superstructure
        M = np.diag(np.concatenate([[self.base_mass], ss.masses if ss is not None else []]))
        K, C = np.zeros((n, n)), np.zeros((n, n))
        if ss is not None:
            Ts = np.hstack([-np.ones((n - 1, 1)), np.eye(n - 1)])
            K = Ts.T @ ss.K @ Ts
            C = Ts.T @ ss.C @ Ts
        for d in self.dampers:
            C[d.dof, d.dof] += d.c * d.count
        springs = np.array([[s.dof, s.k * s.count, s.u_s_m, s.exponent] for s in self.springs],
                           dtype=float).reshape(-1, 4)
        return Assembly(M, C, K, _lump_rubber(self.bearings, n), _lump_friction(self.sliders, n), springs)


def _lump_rubber(bearings, n: int) -> RubberGroups:
    groups: dict[tuple, list[float]] = {}
    for b in bearings:
        key = (b.dof, round(b.u_y, 12), round(b.k1 / b.k0, 12))
        g = groups.setdefault(key, [0.0, 0.0, 0.0])
        g[0] += b.k_e
        g[1] += b.k_h
        g[2] += b.F_y
    keys = sorted(groups)
    B = np.zeros((n, len(keys)))
    for j, key in enumerate(keys):
        B[key[0], j] = 1.0
    vals = np.array([groups[k] for k in keys]).reshape(len(keys), 3)
    return RubberGroups(B, vals[:, 0].copy(), vals[:, 1].copy(), vals[:, 2].copy())


def _lump_friction(sliders, n: int) -> FrictionGroups:
    force: dict[int, float] = {}
    for s in sliders:
        force[s.dof] = force.get(s.dof, 0.0) + s.F_f0
    dofs = sorted(force)
    B = np.zeros((n, len(dofs)))
    for j, d in enumerate(dofs):
        B[d, j] = 1.0
    laws = np.array([[dofs.index(s.dof), *s.law] for s in sliders], dtype=float).reshape(-1, 6)
    return FrictionGroups(B, np.array([force[d] for d in dofs], dtype=float), laws)
