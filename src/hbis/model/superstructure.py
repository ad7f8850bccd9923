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
            if not np.allclose(A, A.T, rtol=1e-10, atol=1e-12 * np.abs(A).max()):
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
        Mss = np.diag(m)
        Mn = np.einsum("in,i,in->n", phi, m, phi)
        w = 2.0 * np.pi * f
        K = Mss @ (phi * (w**2 / Mn)) @ phi.T @ Mss
        C = Mss @ (phi * (2.0 * z * w / Mn)) @ phi.T @ Mss
        return cls(m, 0.5 * (K + K.T), 0.5 * (C + C.T))

    def scaled(self, factor: float) -> "Superstructure":
        """Return the superstructure with masses, K and C scaled by ``factor``.

        Frequencies and modes are unchanged (Eq 4.39a); used to calibrate the
        superstructure mass scale λ (Sec 4.7.1).
        """
        lam = check.positive(type(self).__name__, "factor", factor)
        # a positive multiple of a valid superstructure is valid: no new checks (hot in the loop)
        out = object.__new__(Superstructure)
        for name, value in (("masses", self.masses * lam), ("K", self.K * lam), ("C", self.C * lam)):
            value.setflags(write=False)  # frozen like the arrays the checked constructor stores
            object.__setattr__(out, name, value)
        return out
