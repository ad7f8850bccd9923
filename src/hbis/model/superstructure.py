"""Linear fixed-base superstructure: floor masses and the stiffness and damping
matrices acting on the floor displacements relative to the base (Eqs 3.21–3.23)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hbis.errors import ModelError
from hbis.model import _validate as check

__all__ = ["Superstructure"]


@dataclass(frozen=True)
class Superstructure:
    """Superstructure of N floors above the base slab.

    Parameters
    ----------
    masses : array_like, shape (N,)
        Floor masses, t.
    K : array_like, shape (N, N)
        Stiffness matrix on the floor displacements relative to the base, kN/m.
    C : array_like, shape (N, N)
        Damping matrix on the same coordinates, kN·s/m.
    """

    masses: np.ndarray
    K: np.ndarray
    C: np.ndarray

    def __post_init__(self):
        name = type(self).__name__
        m = check.array(name, "masses", self.masses, (None,))
        n = m.size
        if n == 0:
            raise ModelError(f"{name}.masses must hold at least one floor, got {self.masses!r}")
        for i, mi in enumerate(m):
            if mi <= 0:
                raise ModelError(f"{name}.masses[{i}] must be > 0, got {mi!r}")
        K = check.array(name, "K", self.K, (n, n))
        C = check.array(name, "C", self.C, (n, n))
        for field, A in (("K", K), ("C", C)):
            # np.allclose(A, A.T, rtol=1e-10, atol=1e-12 max|A|) written out: this check runs
            # for every candidate building of the loop, where allclose's overhead dominated
            if not np.all(np.abs(A - A.T) <= 1e-12 * np.abs(A).max() + 1e-10 * np.abs(A.T)):
                raise ModelError(f"{name}.{field} must be symmetric")
            if np.linalg.eigvalsh(A).min() < -1e-9 * max(np.abs(A).max(), 1e-300):
                raise ModelError(f"{name}.{field} must be positive semi-definite")
        object.__setattr__(self, "masses", m)
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "C", C)

    @property
    def n_floors(self) -> int:
        """Number of floors N."""
        return self.masses.size

    @classmethod
    def from_modal(cls, masses, frequencies_hz, damping_ratios, mode_shapes) -> "Superstructure":
        """Build K and C by modal superposition (Eqs 3.21, 3.23, 4.38).

        .. math::
            K_{ss} = M_{ss}\\Big(\\sum_n \\frac{\\omega_n^2}{M_n}\\phi_n\\phi_n^T\\Big)M_{ss},\\quad
            C_{ss} = M_{ss}\\Big(\\sum_n \\frac{2\\zeta_n\\omega_n}{M_n}\\phi_n\\phi_n^T\\Big)M_{ss}

        with the modal masses :math:`M_n = \\phi_n^T M_{ss} \\phi_n`, so that the mode
        shapes may be given with any normalisation (the thesis normalises the roof
        to 1).  For M-orthogonal modes this equals :math:`(\\Phi^T)^{-1}\\Omega^2\\Phi^{-1}`;
        for rounded (slightly non-orthogonal) modes the two differ by the rounding.

        Parameters
        ----------
        masses : array_like, shape (N,)
            Floor masses, t.
        frequencies_hz : array_like, shape (N,)
            Fixed-base natural frequencies, Hz.
        damping_ratios : array_like, shape (N,)
            Modal damping ratios (fractions).
        mode_shapes : array_like, shape (N, N)
            Mode shapes as columns (rows = floors, bottom first).
        """
        name = cls.__name__
        m = check.array(name, "masses", masses, (None,))
        n = m.size
        f = check.array(name, "frequencies_hz", frequencies_hz, (n,))
        z = check.array(name, "damping_ratios", damping_ratios, (n,))
        phi = check.array(name, "mode_shapes", mode_shapes, (n, n))
        for i in range(n):
            if f[i] <= 0:
                raise ModelError(f"{name}.frequencies_hz[{i}] must be > 0, got {f[i]!r}")
            if z[i] < 0:
                raise ModelError(f"{name}.damping_ratios[{i}] must be >= 0, got {z[i]!r}")
        if abs(np.linalg.det(phi)) < 1e-12 * np.abs(phi).max() ** n:
            raise ModelError(f"{name}.mode_shapes must be linearly independent")
        Mn = np.einsum("in,i,in->n", phi, m, phi)
        w = 2.0 * np.pi * f
        return cls(m, _superposed(m, phi, w**2 / Mn), _superposed(m, phi, 2.0 * z * w / Mn))

    def scaled(self, factor: float) -> "Superstructure":
        """Return the superstructure with masses, K and C scaled by ``factor``.

        Frequencies and modes are unchanged (Eq 4.39a); used to calibrate the
        superstructure mass scale λ (Sec 4.7.1).
        """
        lam = check.positive(type(self).__name__, "factor", factor)
        return _derived(self.masses * lam, self.K * lam, self.C * lam)

    def retuned(self, frequency_factors, damping_factors=None) -> "Superstructure":
        """Return the superstructure with each fixed-base modal frequency times a factor and,
        optionally, each modal damping ratio times another; masses and mode shapes kept (without
        damping factors the modal damping ratios are kept too).

        With the mass-normalised modes Φ (ΦᵀMΦ = I, ω² from K φ = ω² M φ) and the modal damping
        coefficients c_n = φ_nᵀCφ_n = 2ζ_nω_n, K' = MΦ diag(f² ω²) ΦᵀM and
        C' = MΦ diag(f g c) ΦᵀM: the ratio c'_n/(2ω'_n) = g_n ζ_n.

        Parameters
        ----------
        frequency_factors : array_like, shape (N,)
            Factor > 0 on the frequency of each mode, lowest mode first.
        damping_factors : array_like, shape (N,), optional
            Factor >= 0 on the damping ratio of each mode (default 1).
        """
        name = type(self).__name__
        f = check.array(name, "frequency_factors", frequency_factors, (self.n_floors,))
        if np.any(f <= 0):
            raise ModelError(f"{name}.frequency_factors must be > 0, got {f!r}")
        g = np.ones(self.n_floors) if damping_factors is None else check.array(
            name, "damping_factors", damping_factors, (self.n_floors,))
        if np.any(g < 0):
            raise ModelError(f"{name}.damping_factors must be >= 0, got {g!r}")
        s = 1.0 / np.sqrt(self.masses)
        w2, v = np.linalg.eigh(s[:, None] * self.K * s)  # the symmetric form of K φ = ω² M φ
        phi = s[:, None] * v
        c_modal = np.einsum("in,ij,jn->n", phi, self.C, phi)
        return _derived(self.masses, _superposed(self.masses, phi, np.maximum(w2, 0.0) * f**2),
                        _superposed(self.masses, phi, np.maximum(c_modal, 0.0) * f * g))

    def with_node(self, level: int, mass: float, k: float, c: float) -> "Superstructure":
        """Return the superstructure with one more DOF of ``mass`` [t] linked to floor ``level``
        (1..N; 0 = the base slab, the origin of these relative coordinates) by a spring ``k``
        [kN/m] and a dashpot ``c`` [kN·s/m]; the mass is taken from that floor (level 0: the
        caller takes it from the base). The new DOF is the last one."""
        name = type(self).__name__
        n = self.n_floors
        if not 0 <= level <= n:
            raise ModelError(f"{name}.with_node: level {level} outside 0..{n}")
        mass = check.positive(name, "with_node mass", mass)
        k, c = check.non_negative(name, "with_node k", k), check.non_negative(name, "with_node c", c)
        masses = np.append(self.masses, mass)
        link = np.zeros(n + 1)  # the node against the level
        link[n] = 1.0
        if level > 0:
            masses[level - 1] -= mass
            if not masses[level - 1] > 0:
                raise ModelError(f"an added DOF of {mass:.1f} t exceeds the mass of level {level}")
            link[level - 1] = -1.0
        K, C = np.zeros((n + 1, n + 1)), np.zeros((n + 1, n + 1))
        K[:n, :n], C[:n, :n] = self.K, self.C
        return _derived(masses, K + k * np.outer(link, link), C + c * np.outer(link, link))


def _superposed(masses: np.ndarray, phi: np.ndarray, coefficients: np.ndarray) -> np.ndarray:
    """M Φ diag(coefficients) Φᵀ M, symmetrised (the modal superposition of Eqs 3.21/3.23)."""
    Mss = np.diag(masses)
    A = Mss @ (phi * coefficients) @ phi.T @ Mss
    return 0.5 * (A + A.T)


def _derived(masses: np.ndarray, K: np.ndarray, C: np.ndarray) -> Superstructure:
    """A superstructure derived from a checked one by an operation that keeps it valid (positive
    masses, symmetric positive semi-definite K and C by construction), built without the
    constructor's checks: the loop derives one for every candidate building."""
    out = object.__new__(Superstructure)
    for name, value in (("masses", masses), ("K", K), ("C", C)):
        value.setflags(write=False)  # frozen like the arrays the checked constructor stores
        object.__setattr__(out, name, value)
    return out
