"""Isolation devices: what each contributes to the mixed Lagrangian formulation.

A device acts between the ground and one degree of freedom (``dof``; 0 is the base
slab).  Its kinematics is therefore the DOF's displacement, and its column of the
device map B (Eq 4.2b) is the unit vector of that DOF.

Units: stiffness kN/m, force kN, damping kN·s/m, per device; ``count`` identical
devices act in parallel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hbis.model import _validate as check

__all__ = [
    "BilinearBearing",
    "CoulombSliders",
    "VelocityDependentSliders",
    "ViscousDamper",
    "StiffeningSpring",
    "friction_coefficient",
    "plastic_slip",
    "stiffening_energy",
    "stiffening_force",
]


def plastic_slip(u, up, k_e, k_h, F_y):
    """Return map of the bilinear element: the plastic slip after a step to displacement ``u``.

    The element (Fig 4.2) is a series spring ``k_e`` [kN/m] and a hardening spring ``k_h``
    [kN/m] in parallel with a plastic slider of strength ``F_y`` [kN]; ``up`` [m] is the slip
    before the step. With the trial slider force ``ξ = k_e (u − up) − k_h up``, the slider
    holds while ``|ξ| ≤ F_y``; otherwise it slips until ``|ξ| = F_y``:
    ``up' = (k_e u − sign(ξ) F_y)/(k_e + k_h)``. Exact for a displacement monotonic over the
    step; the element force is then ``k_e (u − up')``. Plain arithmetic on scalars, so that
    compiled loops (numba) call the same law as the array code.
    """
    xi = k_e * (u - up) - k_h * up
    if xi > F_y:
        return (k_e * u - F_y) / (k_e + k_h)
    if xi < -F_y:
        return (k_e * u + F_y) / (k_e + k_h)
    return up


def friction_coefficient(speed, mu_min, mu_max, v_ref):
    """Friction coefficient of a PTFE–steel slider at slip speed ``speed`` = |v| [m/s].

    ``μ(v) = μ_max − (μ_max − μ_min)·exp(−|v|/v_ref)`` with ``v_ref`` [m/s] the transition
    speed; ``μ_min = μ_max`` is Coulomb. Works on scalars (compiled loops) and arrays.
    """
    return mu_max - (mu_max - mu_min) * np.exp(-speed / v_ref)


def stiffening_force(u, k, u_s, exponent):
    """Force of a stiffening spring at displacement ``u`` [m], kN.

    ``F = sign(u)·k·u_s·max(|u|/u_s − 1, 0)^exponent``: nothing up to the onset displacement
    ``u_s`` [m], then a force growing with the excess strain; ``k`` [kN/m] is the secant
    stiffness of the excess at |u| = 2 u_s, and the tangent there is ``exponent·k``. Works on
    scalars (compiled loops) and arrays.
    """
    return np.sign(u) * k * u_s * np.maximum(np.abs(u) / u_s - 1.0, 0.0) ** exponent


def stiffening_energy(u, k, u_s, exponent):
    """Elastic energy of a stiffening spring at displacement ``u`` [m], kN·m: the integral of
    :func:`stiffening_force`, ``k·u_s²·x^(n+1)/(n+1)`` with ``x = max(|u|/u_s − 1, 0)``. Works on
    scalars (compiled loops) and arrays."""
    return k * u_s * u_s * np.maximum(np.abs(u) / u_s - 1.0, 0.0) ** (exponent + 1.0) / (exponent + 1.0)


@dataclass(frozen=True)
class BilinearBearing:
    """High-damping rubber bearing with bilinear kinematic hardening (Sec 4.2.2).

    The bearing is a spring ``k_e = k0`` in series with a spring ``k_h`` in
    parallel with a plastic slider of strength ``F_y`` (Fig 4.2):

    .. math:: k_h = \\frac{k_0 k_1}{k_0 - k_1}, \\qquad F_y = \\frac{Q k_0}{k_0 - k_1}

    so that the force-displacement loop has initial slope ``k0``, post-yield slope
    ``k1`` and intercept ``Q`` at zero displacement.

    Parameters
    ----------
    k0 : float
        Initial (elastic) stiffness of one bearing, kN/m.
    k1 : float
        Post-yield stiffness of one bearing, kN/m; ``0 < k1 < k0``.
    Q : float
        Characteristic strength of one bearing, kN; ``Q >= 0``.
    count : int
        Number of identical bearings.
    dof : int
        Index of the degree of freedom the bearings carry (0 = base).
    """

    k0: float
    k1: float
    Q: float
    count: int = 1
    dof: int = 0

    def __post_init__(self):
        name = type(self).__name__
        k0 = check.positive(name, "k0", self.k0)
        k1 = check.positive(name, "k1", self.k1)
        if not k1 < k0:
            raise check.ModelError(f"{name}: k1 must be < k0, got k0={self.k0!r}, k1={self.k1!r}")
        object.__setattr__(self, "k0", k0)
        object.__setattr__(self, "k1", k1)
        object.__setattr__(self, "Q", check.non_negative(name, "Q", self.Q))
        object.__setattr__(self, "count", check.count(name, "count", self.count))
        object.__setattr__(self, "dof", _dof(name, self.dof))
        check.derived(name, "count·k0·k1/(k0 − k1) (k_h)", self.k_h)
        check.derived(name, "count·Q·k0/(k0 − k1) (F_y)", self.F_y)

    @property
    def k_e(self) -> float:
        """Series (elastic) spring of all ``count`` bearings, kN/m."""
        return self.count * self.k0

    @property
    def k_h(self) -> float:
        """Hardening spring of all ``count`` bearings, kN/m."""
        return self.count * self.k0 * self.k1 / (self.k0 - self.k1)

    @property
    def F_y(self) -> float:
        """Plastic-slider strength of all ``count`` bearings, kN."""
        return self.count * self.Q * self.k0 / (self.k0 - self.k1)

    @property
    def u_y(self) -> float:
        """Yield displacement, m (independent of ``count``)."""
        return self.Q / (self.k0 - self.k1)

    def loading_force(self, u):
        """Force of all ``count`` bearings at ``u`` [m] on the monotonic loading branch from
        zero, kN: ``k0 u`` while ``|u| ≤ u_y``, else ``sign(u)(Q + k1|u|)`` (Eq 3.1) times
        ``count``. Broadcasts over ``u``."""
        a = np.abs(np.asarray(u, dtype=float))
        return self.count * np.sign(u) * np.where(a <= self.u_y, self.k0 * a, self.Q + self.k1 * a)

    def force_history(self, u, u_start: float = 0.0):
        """Force of all ``count`` bearings along a displacement history ``u`` [m] → kN.

        The bearings are at the end of a monotonic loading branch from zero to ``u_start``
        [m] (undeformed for 0), then follow the return map :func:`plastic_slip`, exact for a
        displacement linear between samples.
        """
        u = np.asarray(u, dtype=float)
        ke, kh, Fy = self.k_e, self.k_h, self.F_y
        up = plastic_slip(u_start, 0.0, ke, kh, Fy)
        out = np.empty_like(u)
        for i, ui in enumerate(u.flat):
            up = plastic_slip(ui, up, ke, kh, Fy)
            out.flat[i] = ke * (ui - up)
        return out


@dataclass(frozen=True)
class CoulombSliders:
    """A group of flat sliders with Coulomb friction (Eq 4.13b).

    Parameters
    ----------
    mu : float
        Friction coefficient (fraction, not percent); ``mu >= 0``.
    axial_load_kN : float
        Axial load on one slider, kN.
    count : int
        Number of sliders of this group.
    dof : int
        Index of the degree of freedom the sliders carry (0 = base).
    """

    mu: float
    axial_load_kN: float
    count: int = 1
    dof: int = 0

    def __post_init__(self):
        name = type(self).__name__
        object.__setattr__(self, "mu", check.non_negative(name, "mu", self.mu))
        object.__setattr__(
            self, "axial_load_kN", check.non_negative(name, "axial_load_kN", self.axial_load_kN)
        )
        object.__setattr__(self, "count", check.count(name, "count", self.count))
        object.__setattr__(self, "dof", _dof(name, self.dof))
        check.derived(name, "mu·axial_load_kN·count", self.F_f0)

    @property
    def F_f0(self) -> float:
        """Sliding (friction) force of the whole group, kN: ``mu * N * count``."""
        return self.mu * self.axial_load_kN * self.count

    @property
    def law(self) -> tuple[float, float, float, float, float]:
        """Friction law of the group: (N·count kN, μ_min, μ_max, v_ref m/s, μ_static)."""
        return (self.axial_load_kN * self.count, self.mu, self.mu, 1.0, self.mu)

    def capacity(self, v):
        """Sliding force of the group at velocity ``v`` [m/s], kN: μN·count at every speed."""
        return np.full(np.shape(v), self.F_f0)


@dataclass(frozen=True)
class VelocityDependentSliders:
    r"""A group of flat sliders whose friction coefficient depends on the slip speed.

    .. math:: \mu(v) = \mu_{max} - (\mu_{max} - \mu_{min})\,e^{-|v|/v_{ref}}

    (the usual law of PTFE–steel sliders), with a breakaway (static) coefficient
    ``mu_static`` that holds a stuck slider.  ``mu_min = mu_max`` is Coulomb.
    The engine applies the capacity of the slip speed at the start of each step
    (explicit in the speed; the force itself is still implicit in the QP).

    Parameters
    ----------
    mu_min, mu_max : float
        Friction coefficients at low and high slip speed (fractions).
    v_ref_mps : float
        Transition speed, m/s.
    axial_load_kN : float
        Axial load on one slider, kN.
    count : int
        Number of sliders.
    dof : int
        Degree of freedom (0 = base).
    mu_static : float, optional
        Breakaway coefficient; default ``mu_min``.
    """

    mu_min: float
    mu_max: float
    v_ref_mps: float
    axial_load_kN: float
    count: int = 1
    dof: int = 0
    mu_static: float | None = None

    def __post_init__(self):
        name = type(self).__name__
        for fld in ("mu_min", "mu_max", "axial_load_kN"):
            object.__setattr__(self, fld, check.non_negative(name, fld, getattr(self, fld)))
        object.__setattr__(self, "v_ref_mps", check.positive(name, "v_ref_mps", self.v_ref_mps))
        mus = self.mu_min if self.mu_static is None else self.mu_static
        object.__setattr__(self, "mu_static", check.non_negative(name, "mu_static", mus))
        object.__setattr__(self, "count", check.count(name, "count", self.count))
        object.__setattr__(self, "dof", _dof(name, self.dof))
        check.derived(name, "max(mu_min, mu_max, mu_static)·axial_load_kN·count", self.F_f0)

    @property
    def F_f0(self) -> float:
        """Largest friction force of the group, kN (the normalising capacity)."""
        return max(self.mu_min, self.mu_max, self.mu_static) * self.axial_load_kN * self.count

    @property
    def law(self) -> tuple[float, float, float, float, float]:
        """Friction law of the group: (N·count kN, μ_min, μ_max, v_ref m/s, μ_static)."""
        return (self.axial_load_kN * self.count, self.mu_min, self.mu_max, self.v_ref_mps, self.mu_static)

    def capacity(self, v):
        """Sliding force of the group at velocity ``v`` [m/s], kN:
        ``N·count·μ(|v|)`` (:func:`friction_coefficient`)."""
        return self.axial_load_kN * self.count * friction_coefficient(
            np.abs(np.asarray(v, dtype=float)), self.mu_min, self.mu_max, self.v_ref_mps)


@dataclass(frozen=True)
class ViscousDamper:
    """Linear viscous damper between the ground and a DOF.

    Parameters
    ----------
    c : float
        Damping coefficient of one damper, kN·s/m; ``c >= 0``.
    count : int
        Number of identical dampers.
    dof : int
        Index of the degree of freedom (0 = base).
    """

    c: float
    count: int = 1
    dof: int = 0

    def __post_init__(self):
        name = type(self).__name__
        object.__setattr__(self, "c", check.non_negative(name, "c", self.c))
        object.__setattr__(self, "count", check.count(name, "count", self.count))
        object.__setattr__(self, "dof", _dof(name, self.dof))
        check.derived(name, "c·count", self.c * self.count)


@dataclass(frozen=True)
class StiffeningSpring:
    r"""The large-strain stiffening of rubber bearings: a nonlinear elastic spring beside the
    bearings that engages beyond an onset displacement.

    .. math:: F(u) = \mathrm{count}\cdot k\,u_s\,\mathrm{sign}(u)\,\max(|u|/u_s - 1, 0)^{n}

    (:func:`stiffening_force`). High-damping rubber stiffens above shear strains of about
    150–250 % as its chains reach their extension limit; ``n = 1`` is the trilinear backbone
    of design codes, ``n > 1`` a gradual onset. The force is elastic (no dissipation); the
    engine applies it explicitly, at the displacement extrapolated to the middle of each step
    (docs/engine.md, Stiffening springs).

    Parameters
    ----------
    k : float
        Stiffness of one spring, kN/m: secant stiffness of the excess at |u| = 2 u_s; ``k >= 0``.
    u_s_m : float
        Onset displacement, m; ``u_s_m > 0``.
    exponent : float
        Shape n of the onset, ``1 <= n <= 4``.
    count : int
        Number of identical springs (bearings).
    dof : int
        Index of the degree of freedom (0 = base).
    """

    k: float
    u_s_m: float
    exponent: float = 1.0
    count: int = 1
    dof: int = 0

    def __post_init__(self):
        name = type(self).__name__
        object.__setattr__(self, "k", check.non_negative(name, "k", self.k))
        object.__setattr__(self, "u_s_m", check.positive(name, "u_s_m", self.u_s_m))
        n = check.positive(name, "exponent", self.exponent)
        if not 1.0 <= n <= 4.0:
            raise check.ModelError(f"{name}: exponent must be within [1, 4], got {self.exponent!r}")
        object.__setattr__(self, "exponent", n)
        object.__setattr__(self, "count", check.count(name, "count", self.count))
        object.__setattr__(self, "dof", _dof(name, self.dof))
        check.derived(name, "k·count", self.k * self.count)

    def force(self, u):
        """Force of all ``count`` springs at displacement ``u`` [m], kN (broadcasts)."""
        return stiffening_force(np.asarray(u, dtype=float), self.k * self.count, self.u_s_m, self.exponent)


def _dof(owner: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise check.ModelError(f"{owner}.dof must be an integer >= 0, got {value!r}")
    return value
