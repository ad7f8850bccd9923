"""Energy bookkeeping of a simulation (Eqs 4.33–4.37).

The dissipated energies come from the constitutive laws, not from the balance:
the rubber's plastic work is F_y·|Δu_p| per group and step, the sliders' work
(capacity of the step)·|Δu_f| (slip of the group's DOF; F_f0 for Coulomb sliders), the viscous work the trapezoidal
∫ vᵀ C v dt.  The stored energies are ½ uᵀKu (superstructure), ½ F_e²/k_e +
½ F_h²/k_h (rubber springs; Eq 4.36b lacks the ½ of the second term) plus the
stiffening springs' energy (:func:`hbis.model.devices.stiffening_energy`), and ½ vᵀMv.
The input is E_I = E_P + E_S(0) + E_K(0) with E_P = ∫ vᵀP dt (Eq 4.37b).  A balance
built from the QP's own multipliers would close for any answer, right or wrong;
this one closes only when the forces obey the laws, so its error measures the
time-stepping and solver error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from hbis.model.devices import stiffening_energy

__all__ = ["EnergyTerms", "energy_terms"]


@dataclass(frozen=True)
class EnergyTerms:
    """Energy histories, kN·m, one value per time sample.

    Attributes
    ----------
    kinetic, strain_superstructure, strain_rubber : ndarray
        E_K, E_S^S, E_S^RB.
    viscous, plastic_rubber, friction : ndarray
        Cumulative E_VD, E_D^RB, E_D^SB.
    input : ndarray
        E_I(t) = E_P(t) + E_S(0) + E_K(0).
    balance_error : ndarray
        E_K + E_VD + E_S + E_D^RB + E_D^SB − E_I.
    """

    kinetic: np.ndarray
    strain_superstructure: np.ndarray
    strain_rubber: np.ndarray
    viscous: np.ndarray
    plastic_rubber: np.ndarray
    friction: np.ndarray
    input: np.ndarray
    balance_error: np.ndarray

    @property
    def relative_balance_error(self) -> float:
        """max |balance error| / max E_I (dimensionless)."""
        scale = float(np.max(np.abs(self.input)))
        return float(np.max(np.abs(self.balance_error))) / scale if scale > 0 else 0.0


def energy_terms(asm, P, u, v, Fe, Fh, up, Fcap) -> EnergyTerms:
    """Energy terms of a response (arrays with one row per time sample).

    Parameters
    ----------
    asm : hbis.model.Assembly
    P : ndarray (nt, n)
        External forces, kN.
    u, v : ndarray (nt, n)
        Displacements (m) and velocities (m/s) relative to the ground.
    Fe, Fh, up : ndarray (nt, R)
        Rubber forces (kN) and plastic slips (m) per group.
    Fcap : ndarray (nt, F)
        Friction capacity used by the step ending at each sample, kN.
    """
    rb, fr = asm.rubber, asm.friction
    fdof = np.array([int(np.flatnonzero(fr.B[:, j])[0]) for j in range(fr.F_f0.size)], dtype=np.int64)
    out = np.zeros((7, u.shape[0]))
    _histories(np.diag(asm.M).copy(), asm.C, asm.K, rb.k_e, rb.k_h, rb.F_y, fdof, Fcap,
               np.ascontiguousarray(asm.springs), P, u, v, Fe, Fh, up, out)
    kin, es, er, visc, plast, fric, work = out
    inp = work + es[0] + er[0] + kin[0]
    bal = kin + es + er + visc + plast + fric - inp
    return EnergyTerms(kin, es, er, visc, plast, fric, inp, bal)


#: The stiffening spring's energy of the model layer, compiled for the pass over the response.
_spring_energy = nb.njit(cache=True, error_model="numpy")(stiffening_energy)


@nb.njit(cache=True, error_model="numpy")
def _histories(m, C, K, ke, kh, Fy, fdof, Fcap, springs, P, u, v, Fe, Fh, up, out):
    """Rows of ``out``: E_K, E_S^S, E_S^RB, then the cumulative E_VD, E_D^RB,
    E_D^SB and the work of P, all per sample (one pass over the response)."""
    nt, n = u.shape
    for i in range(nt):
        ek = 0.0
        es = 0.0
        for k in range(n):
            ek += 0.5 * m[k] * v[i, k] * v[i, k]
            acc = 0.0
            for c in range(n):
                acc += K[k, c] * u[i, c]
            es += 0.5 * u[i, k] * acc
        er = 0.0
        for r in range(ke.size):
            er += 0.5 * (Fe[i, r] ** 2 / ke[r] + Fh[i, r] ** 2 / kh[r])
        for s in range(springs.shape[0]):
            er += _spring_energy(u[i, int(springs[s, 0])], springs[s, 1], springs[s, 2], springs[s, 3])
        out[0, i], out[1, i], out[2, i] = ek, es, er
        if i == 0:
            continue
        visc = 0.0  # Δuᵀ C v̄ = h v̄ᵀ C v̄
        work = 0.0
        for k in range(n):
            du = u[i, k] - u[i - 1, k]
            acc = 0.0
            for c in range(n):
                acc += C[k, c] * 0.5 * (v[i, c] + v[i - 1, c])
            visc += du * acc
            work += du * 0.5 * (P[i, k] + P[i - 1, k])
        plast = 0.0
        for r in range(ke.size):
            plast += Fy[r] * abs(up[i, r] - up[i - 1, r])
        fric = 0.0
        for j in range(fdof.size):
            fric += Fcap[i, j] * abs(u[i, fdof[j]] - u[i - 1, fdof[j]])
        out[3, i] = out[3, i - 1] + visc
        out[4, i] = out[4, i - 1] + plast
        out[5, i] = out[5, i - 1] + fric
        out[6, i] = out[6, i - 1] + work
