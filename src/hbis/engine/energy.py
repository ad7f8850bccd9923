"""Energy bookkeeping of a simulation (Eqs 4.33–4.37).

The dissipated energies come from the constitutive laws, not from the balance:
the rubber's plastic work is F_y·|Δu_p| per group and step, the sliders' work
F_f0·|Δu_f| (slip of the group's DOF), the viscous work the trapezoidal
∫ vᵀ C v dt.  The stored energies are ½ uᵀKu (superstructure), ½ F_e²/k_e +
½ F_h²/k_h (rubber springs; Eq 4.36b lacks the ½ of the second term) and ½ vᵀMv.
The input is E_I = E_P + E_S(0) + E_K(0) with E_P = ∫ vᵀP dt (Eq 4.37b).  A balance
built from the QP's own multipliers would close for any answer, right or wrong;
this one closes only when the forces obey the laws, so its error measures the
time-stepping and solver error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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


def energy_terms(asm, P, u, v, Fe, Fh, up) -> EnergyTerms:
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
    """
    rb, fr = asm.rubber, asm.friction
    M = np.diag(asm.M)
    kin = 0.5 * ((v * v) @ M)
    es = 0.5 * np.sum((u @ asm.K) * u, axis=1)
    er = 0.5 * (Fe**2 / rb.k_e + Fh**2 / rb.k_h).sum(axis=1)
    du = np.diff(u, axis=0)
    vm = 0.5 * (v[1:] + v[:-1])
    dt_visc = np.sum((vm @ asm.C) * du, axis=1)  # h v̄ᵀCv̄ = Δuᵀ C v̄
    dwp = np.sum(du * (0.5 * (P[1:] + P[:-1])), axis=1)
    dplast = np.abs(np.diff(up, axis=0)) @ rb.F_y
    dfric = np.abs(du @ fr.B) @ fr.F_f0

    def cum(x):
        return np.concatenate([[0.0], np.cumsum(x)])

    visc, plast, fric, work = cum(dt_visc), cum(dplast), cum(dfric), cum(dwp)
    inp = work + es[0] + er[0] + kin[0]
    bal = kin + es + er + visc + plast + fric - inp
    return EnergyTerms(kin, es, er, visc, plast, fric, inp, bal)
