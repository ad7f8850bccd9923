"""Stage 2: the fixed-base superstructure driven by the measured base acceleration (Sec 3.5).

Model (Eqs 3.13–3.16). N floors above the base, lumped masses ``M_ss = diag(m_1..m_N)``,
classically damped, relative floor displacements ``u_s`` obey

    M_ss ü_s + C_ss u̇_s + K_ss u_s = −M_ss ι a_b(t),

which decouples into ``q̈_n + 2ζ_n ω_n q̇_n + ω_n² q_n = −Γ_n a_b`` with
``Γ_n = φ_nᵀ M_ss ι / φ_nᵀ M_ss φ_n`` (Eq 3.16) and ``u_s = Σ φ_n q_n`` (Eq 3.15).

Parameters (Sec 3.5.1, generalised to N floors): ``m1..mN`` [t], ``T1..TN`` [s] (decreasing),
``zeta1..zetaN`` [ratio], and the first mode ``phi1..phi{N-1}`` at floors 1..N−1 with the roof
component fixed to 1 (Table 3.6's normalisation; a free roof component would be an exactly flat
direction, since the response depends on φ1 only up to scale). Optionally ``m_s`` [t], the total
superstructure mass of the penalty term of Sec 3.5.2, as a parameter (the thesis' choice);
otherwise the penalty uses a given total mass.

What the data can and cannot fix
--------------------------------
* **Mass scale.** Multiplying every floor mass by one factor multiplies K_ss and C_ss (Eqs 3.21,
  3.23) by the same factor and leaves Γ_n φ_n, hence the response, unchanged: the fit fixes the
  mass *ratios* only; the scale comes from the total-mass penalty, i.e. from the assumed ``m_s``.
  With ``m_s`` as a free parameter (the thesis' Table 3.5), the scale is not identified at all.
* **Higher modes.** Given M_ss and φ1, the M-orthonormal completions φ2..φN form a continuum
  (any rotation among them), so Eq 3.17 does not determine them: its objective as printed is a
  signed sum that is not minimised by orthogonal modes, and the M-orthonormality it intends is
  satisfied by the whole continuum, with K_ss and the response changing along it. This module
  fixes the choice by a stated rule (:func:`complete_modes`): the M-orthonormal completion closest,
  in the mass norm, to simple node-pattern shapes (mode n with n−1 sign changes, Eq 3.17b),
  turned by optional angles ``rot1..rot{(N−1)(N−2)/2}`` [rad] within the continuum. The rule alone
  is close to the Augusta building's modes and 9–25° away from a shear frame's
  (docs/identification.md, Other buildings); :func:`identify_superstructure` fits the angles in a
  warm search after the rule's.

Response. Exact for a base acceleration linear between samples (first-order hold): per mode the
state is advanced by the closed-form transition matrix and the exact load terms of a linearly
varying load, vectorised over candidates and modes (a compiled loop over time): the recurrence
of :mod:`hbis.signal.sdof`, shared with the response spectra.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hbis.errors import ConfigError, ModelError
from hbis.identify.cmaes import IdentificationResult, ParameterSpace, minimize
from hbis.identify.fitness import nrmse, superstructure_fitness_of_pooled
from hbis.model.superstructure import Superstructure
from hbis.signal.sdof import check_signal, modal_squared_errors, sdof_histories

__all__ = [
    "node_reference_shapes",
    "complete_modes",
    "roof_normalised",
    "sign_changes",
    "ModalSuperstructure",
    "modal_superstructure",
    "RelativeResponse",
    "relative_response",
    "Energies",
    "energies",
    "parameter_names",
    "superstructure_space",
    "THESIS_TABLE_3_5",
    "superstructure_table",
    "spectral_periods",
    "rotation_count",
    "with_angles",
    "SuperstructureFitness",
    "SuperstructureIdentification",
    "identify_superstructure",
]

# --------------------------------------------------------------------------------------------
# modes


def node_reference_shapes(n_floors: int) -> np.ndarray:
    """Reference shapes of modes 2..N: ``r_k(i) = cos(k π (N − i)/(N − 1))``, k = 1..N−1.

    Column k−1 has k sign changes and +1 at the roof (floor i = N); for N = 3 the columns are
    [−1, 0, 1] and [1, −1, 1]. They are the discrete cosines on the floors, the simplest
    shapes with the node pattern that Eq 3.17b asks of modes 2..N.

    Returns
    -------
    ndarray, shape (n_floors, n_floors − 1)
    """
    n = int(n_floors)
    if n < 2:
        return np.zeros((n, 0))
    i = np.arange(1, n + 1)[:, None]
    k = np.arange(1, n)[None, :]
    r = np.cos(k * np.pi * (n - i) / (n - 1))
    return np.where(np.abs(r) < 1e-12, 0.0, r)


def complete_modes(masses: np.ndarray, phi1: np.ndarray, rotation: np.ndarray | None = None) -> np.ndarray:
    r"""Complete the first mode to an M-orthonormal modal matrix (Eq 3.17, generalised to N).

    Solves, for every candidate,

    .. math:: \min_{\phi_2..\phi_N} \sum_{n\ge2} \lVert \phi_n - r_n \rVert_M^2
              \quad\text{s.t.}\quad \Phi^T M \Phi = I,\ \phi_1 \propto \text{given}

    with :func:`node_reference_shapes` ``r_n`` (M-normalised). In the coordinates
    ``y = M^{1/2} φ`` this is an orthogonal Procrustes problem on the complement of ``y_1``,
    solved exactly by the polar factor (SVD) of the projected references.

    Parameters
    ----------
    masses : ndarray, shape (..., N)
        Floor masses [t], > 0.
    phi1 : ndarray, shape (..., N)
        First mode (any scale; the roof component must be > 0 after the sign choice).
    rotation : ndarray, shape (..., (N−1)(N−2)/2), optional
        Angles [rad] that turn the completion within the M-orthonormal complement of φ_1: plane
        rotations of the pairs (φ_i, φ_j), 2 ≤ i < j ≤ N, in that order (:func:`rotation_count`);
        zero (or None) is the completion itself.

    Returns
    -------
    ndarray, shape (..., N, N)
        Columns φ_1..φ_N with ``Φᵀ M Φ = I``; φ_1 has a positive roof component.

    Notes
    -----
    Eq 3.17 as printed minimises ``φ1ᵀMφ2 + φ2ᵀMφ3 + φ3ᵀMφ1``, a signed sum, which a minimiser
    drives far below zero with non-orthogonal vectors. Its intended constraint
    (M-orthonormality) leaves a rotation free; the node-pattern references fix it. The modes
    this gives for test 9, against those of the printed K_ss of Eq 3.24: docs/identification.md
    (Stage 2, Modes).
    """
    m = np.asarray(masses, dtype=float)
    p1 = np.asarray(phi1, dtype=float)
    if m.shape != p1.shape or m.ndim < 1:
        raise ModelError(f"complete_modes: masses {m.shape} and phi1 {p1.shape} must have the same shape (..., N)")
    if np.any(~(m > 0)):
        raise ModelError(f"complete_modes: masses must be > 0, got {m[~(m > 0)][:3]}")
    n = m.shape[-1]
    s = np.sqrt(m)
    y1 = s * p1
    norm1 = np.linalg.norm(y1, axis=-1, keepdims=True)
    if np.any(~(norm1 > 0)):
        raise ModelError("complete_modes: phi1 is zero")
    y1 = y1 / norm1 * np.where(p1[..., -1:] < 0, -1.0, 1.0)
    if n == 1:
        return (y1 / s)[..., None]
    R = node_reference_shapes(n)  # (N, N-1)
    Yr = s[..., :, None] * R
    Yr = Yr / np.linalg.norm(Yr, axis=-2, keepdims=True)
    P = Yr - y1[..., :, None] * np.einsum("...i,...ik->...k", y1, Yr)[..., None, :]
    U, _, Vt = np.linalg.svd(P, full_matrices=False)
    Y = np.concatenate([y1[..., :, None], U @ Vt], axis=-1)
    if rotation is not None:
        Y = _turned(Y, np.asarray(rotation, dtype=float))
    return Y / s[..., :, None]


def rotation_count(n_floors: int) -> int:
    """Number of angles that turn the completed modes 2..N: (N−1)(N−2)/2."""
    return (n_floors - 1) * (n_floors - 2) // 2


def _has_angles(names) -> bool:
    """Whether stage-2 parameter ``names`` hold the higher modes' angles (``rot…``)."""
    return any(k.startswith("rot") for k in names)


def _turned(Y: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Columns 2..N of ``Y`` (..., N, N) turned in place by one plane rotation per pair (i, j),
    i < j, in order; a zero angle leaves the pair exactly as it is."""
    n = Y.shape[-1]
    if angles.shape[-1] != rotation_count(n):
        raise ModelError(f"complete_modes: {n} floors take {rotation_count(n)} angles, got {angles.shape[-1]}")
    k = 0
    for i in range(1, n):
        for j in range(i + 1, n):
            c, sn = np.cos(angles[..., k])[..., None], np.sin(angles[..., k])[..., None]
            yi, yj = Y[..., :, i].copy(), Y[..., :, j].copy()
            Y[..., :, i] = c * yi + sn * yj
            Y[..., :, j] = c * yj - sn * yi
            k += 1
    return Y


def roof_normalised(modes: np.ndarray) -> np.ndarray:
    """Scale every mode (column) so that its roof (last) component is 1, as in Table 3.6."""
    modes = np.asarray(modes, dtype=float)
    roof = modes[..., -1:, :]
    if np.any(np.abs(roof) < 1e-9 * np.abs(modes).max(axis=-2, keepdims=True)):
        raise ModelError("roof_normalised: a mode has a node at the roof; it cannot be normalised to roof = 1")
    return modes / roof


def sign_changes(modes: np.ndarray) -> np.ndarray:
    """Number of sign changes along the floors of every mode (Eq 3.17b asks n−1 for mode n).

    Components below 1e-9 of the mode's largest are nodes and are skipped.
    """
    modes = np.asarray(modes, dtype=float)
    cols = np.moveaxis(modes, -2, -1).reshape(-1, modes.shape[-2])
    out = []
    for col in cols:
        sgn = np.sign(col[np.abs(col) > 1e-9 * np.abs(col).max()])
        out.append(int(np.sum(sgn[1:] != sgn[:-1])))
    return np.array(out, dtype=int).reshape(modes.shape[:-2] + modes.shape[-1:])


@dataclass(frozen=True)
class ModalSuperstructure:
    """A fixed-base superstructure described modally.

    Attributes
    ----------
    masses : ndarray, shape (N,)
        Floor masses m_1..m_N [t] (bottom first).
    frequencies_hz : ndarray, shape (N,)
    damping : ndarray, shape (N,)
        Modal damping ratios.
    modes : ndarray, shape (N, N)
        Mode shapes as columns, roof component 1 (Table 3.6 normalisation).
    """

    masses: np.ndarray
    frequencies_hz: np.ndarray
    damping: np.ndarray
    modes: np.ndarray

    def __post_init__(self) -> None:
        m = np.asarray(self.masses, dtype=float)
        n = m.size
        for name in ("frequencies_hz", "damping"):
            if np.shape(getattr(self, name)) != (n,):
                raise ModelError(f"ModalSuperstructure.{name} must have shape ({n},), got {np.shape(getattr(self, name))}")
        if np.shape(self.modes) != (n, n):
            raise ModelError(f"ModalSuperstructure.modes must have shape ({n}, {n}), got {np.shape(self.modes)}")
        if np.any(~(m > 0)) or np.any(~(np.asarray(self.frequencies_hz) > 0)):
            raise ModelError("ModalSuperstructure: masses and frequencies must be > 0")
        z = np.asarray(self.damping, dtype=float)
        if np.any(~((z >= 0) & (z < 1))):
            raise ModelError(f"ModalSuperstructure.damping must be in [0, 1), got {z}")
        for name in ("masses", "frequencies_hz", "damping", "modes"):
            a = np.array(getattr(self, name), dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def n_floors(self) -> int:
        return self.masses.size

    @property
    def omegas(self) -> np.ndarray:
        """Circular frequencies ω_n [rad/s]."""
        return 2 * np.pi * self.frequencies_hz

    @property
    def periods(self) -> np.ndarray:
        return 1 / self.frequencies_hz

    @property
    def modal_masses(self) -> np.ndarray:
        """M_n = φ_nᵀ M_ss φ_n [t] (roof-normalised modes)."""
        return np.einsum("in,i,in->n", self.modes, self.masses, self.modes)

    @property
    def participation(self) -> np.ndarray:
        """Γ_n = φ_nᵀ M_ss ι / M_n (Eq 3.16)."""
        return self.modes.T @ self.masses / self.modal_masses

    @property
    def superstructure(self) -> Superstructure:
        """The same superstructure with K_ss and C_ss of Eqs 3.21–3.23 (hbis.model)."""
        return Superstructure.from_modal(self.masses, self.frequencies_hz, self.damping, self.modes)


def modal_superstructure(
    masses: Sequence[float], periods: Sequence[float], damping: Sequence[float], phi1: Sequence[float],
    rotation: Sequence[float] | None = None,
) -> ModalSuperstructure:
    """The stage-2 model of a parameter vector: modes completed by :func:`complete_modes`.

    Parameters
    ----------
    masses : sequence of float, length N
        Floor masses [t].
    periods : sequence of float, length N
        Modal periods T_1 > ... > T_N [s].
    damping : sequence of float, length N
        Modal damping ratios.
    phi1 : sequence of float, length N
        First mode shape (any scale, positive roof).
    rotation : sequence of float, optional
        Angles [rad] of the higher modes (:func:`complete_modes`).
    """
    m = np.asarray(masses, dtype=float)
    return ModalSuperstructure(
        masses=m,
        frequencies_hz=1 / np.asarray(periods, dtype=float),
        damping=np.asarray(damping, dtype=float),
        modes=roof_normalised(complete_modes(m, np.asarray(phi1, dtype=float),
                                             None if rotation is None else np.asarray(rotation, dtype=float))),
    )


# --------------------------------------------------------------------------------------------
# response


def _check_signal(base_acc: np.ndarray, dt: float) -> np.ndarray:
    """The base acceleration as an array; RecordError if it or dt is malformed (one check
    with the response spectra, :func:`hbis.signal.sdof.check_signal`)."""
    return check_signal(base_acc, dt, "base acceleration")


@dataclass(frozen=True)
class RelativeResponse:
    """Floor response relative to the base, from rest at the first sample.

    Attributes
    ----------
    u, v, a : ndarray, shape (N, n_samples)
        Relative displacement [m], velocity [m/s], acceleration [m/s²] of floors 1..N.
    q, q_dot : ndarray, shape (N, n_samples)
        Modal coordinates of the roof-normalised modes (u = Φ q) and their rates.
    dt : float
    """

    u: np.ndarray
    v: np.ndarray
    a: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray
    dt: float


def _participations(masses, modes):
    """``(W, gamma)`` of batched models (masses (..., N), modes (..., N, N)): the participations
    ``gamma`` and the weights ``W = Φ diag(gamma)`` that turn modal histories into the floors'
    relative response (``u = W q``)."""
    Mn = np.einsum("...in,...i,...in->...n", modes, masses, modes)
    gamma = np.einsum("...in,...i->...n", modes, masses) / Mn
    return modes * gamma[..., None, :], gamma


def relative_response(model: ModalSuperstructure, base_acc: np.ndarray, dt: float) -> RelativeResponse:
    """Response of the fixed-base model to a sampled base acceleration (Eqs 3.13–3.15).

    Parameters
    ----------
    model : ModalSuperstructure
    base_acc : ndarray, shape (n_samples,)
        Absolute acceleration of the base a_b(t) [m/s²], linear between samples.
    dt : float
        Sampling interval [s].

    Returns
    -------
    RelativeResponse
        Exact (to round-off) for a piecewise-linear a_b, starting from rest.
    """
    a_b = _check_signal(base_acc, dt)
    W, gamma = _participations(model.masses, model.modes)
    q, qd, qdd = sdof_histories(model.omegas, model.damping, a_b, dt)
    return RelativeResponse(u=W @ q, v=W @ qd, a=W @ qdd, q=gamma[:, None] * q, q_dot=gamma[:, None] * qd, dt=float(dt))


@dataclass(frozen=True)
class Energies:
    """Energy histories of the fixed-base model (Eqs 3.19, 3.20) [kN·m].

    Attributes
    ----------
    kinetic, strain, damped, input : ndarray, shape (n_samples,)
        E_K, E_S, E_D and E_I; ``kinetic + strain + damped = input`` up to the trapezoidal rule.
    modal_input : ndarray, shape (N, n_samples)
        E_n(t) of Eq 3.20; sums to ``input``.
    """

    kinetic: np.ndarray
    strain: np.ndarray
    damped: np.ndarray
    input: np.ndarray
    modal_input: np.ndarray


def _cumtrapz(y: np.ndarray, dt: float) -> np.ndarray:
    out = np.zeros_like(y)
    out[..., 1:] = np.cumsum(0.5 * dt * (y[..., 1:] + y[..., :-1]), axis=-1)
    return out


def energies(model: ModalSuperstructure, response: RelativeResponse, base_acc: np.ndarray) -> Energies:
    """Kinetic, strain, damped, input and modal input energies (Eqs 3.19–3.20).

    ``E_n(t) = −(φ_nᵀ M_ss ι) ∫ q̇_n a_b dτ`` is the work of the effective earthquake force on
    the n-th modal velocity contribution φ_n q̇_n; integrals by the trapezoidal rule.
    """
    a_b = _check_signal(base_acc, response.dt)
    if a_b.size != response.u.shape[-1]:
        raise ConfigError(f"energies: base acceleration has {a_b.size} samples, response {response.u.shape[-1]}")
    ss = model.superstructure
    m = model.masses
    v, u = response.v, response.u
    kinetic = 0.5 * np.einsum("it,i,it->t", v, m, v)
    strain = 0.5 * np.einsum("it,ij,jt->t", u, ss.K, u)
    damped = _cumtrapz(np.einsum("it,ij,jt->t", v, ss.C, v), response.dt)
    L = model.modes.T @ m
    modal = -L[:, None] * _cumtrapz(response.q_dot * a_b, response.dt)
    return Energies(kinetic=kinetic, strain=strain, damped=damped, input=modal.sum(axis=0), modal_input=modal)


# --------------------------------------------------------------------------------------------
# identification


def parameter_names(n_floors: int, *, free_total_mass: bool = False, rotations: bool = False) -> tuple[str, ...]:
    """Canonical stage-2 parameter names: m1..mN, [m_s], T1..TN, zeta1..zetaN, phi1..phi{N−1},
    [rot1..rot{(N−1)(N−2)/2}] (the angles of the higher modes, :func:`complete_modes`)."""
    n = int(n_floors)
    if n < 1:
        raise ConfigError(f"n_floors must be >= 1, got {n_floors}")
    names = [f"m{i}" for i in range(1, n + 1)]
    if free_total_mass:
        names.append("m_s")
    names += [f"T{i}" for i in range(1, n + 1)]
    names += [f"zeta{i}" for i in range(1, n + 1)]
    names += [f"phi{i}" for i in range(1, n)]
    if rotations:
        names += [f"rot{k}" for k in range(1, rotation_count(n) + 1)]
    return tuple(names)


_UNITS = {"m": "t", "T": "s", "z": "", "p": "", "r": "rad"}


def superstructure_space(
    x0: Mapping[str, float],
    lower: Mapping[str, float],
    upper: Mapping[str, float],
    sigma0: float = 0.25,
    log_periods: bool = True,
) -> ParameterSpace:
    """Stage-2 search space from name → value mappings (names of :func:`parameter_names`).

    The number of floors, whether ``m_s`` is a parameter and whether the higher modes' angles are
    (``rot…``) are read from the keys; every
    mapping must hold exactly the same keys. With ``log_periods`` (default) the periods are
    searched in log coordinates: Table 3.5's period ranges span up to 50× (0.02–1 s), and in
    linear coordinates the basin of a 20 Hz mode is a fraction of a percent of its range.
    """
    keys = set(x0)
    n = sum(1 for k in keys if k.startswith("T"))
    names = parameter_names(n, free_total_mass="m_s" in keys, rotations=_has_angles(keys))
    for label, mapping in (("x0", x0), ("lower", lower), ("upper", upper)):
        if set(mapping) != set(names):
            missing = sorted(set(names) - set(mapping))
            extra = sorted(set(mapping) - set(names))
            raise ConfigError(f"superstructure_space: {label} is missing {missing} / has unknown {extra}")
    return ParameterSpace(
        names=names,
        x0=tuple(x0[k] for k in names),
        lower=tuple(lower[k] for k in names),
        upper=tuple(upper[k] for k in names),
        sigma0=sigma0,
        units=tuple("t" if k.startswith("m") else _UNITS[k[0]] for k in names),
        log_scale=tuple(log_periods and k.startswith("T") for k in names),
    )


#: Start point and bounds of Table 3.5 (3 floors; damping as ratios; φ1 roof-normalised:
#: the printed start [0.014, 0.028, 0.042] is [1/3, 2/3, 1] × 0.042).
THESIS_TABLE_3_5: dict[str, dict[str, float]] = {
    "x0": {"m1": 571, "m2": 571, "m3": 248, "m_s": 1390, "T1": 0.15, "T2": 0.07, "T3": 0.05,
           "zeta1": 0.01, "zeta2": 0.01, "zeta3": 0.01, "phi1": 1 / 3, "phi2": 2 / 3},
    "lower": {"m1": 400, "m2": 400, "m3": 175, "m_s": 1180, "T1": 0.10, "T2": 0.05, "T3": 0.02,
              "zeta1": 0.0, "zeta2": 0.0, "zeta3": 0.0, "phi1": 0.0, "phi2": 0.0},
    "upper": {"m1": 1390, "m2": 1390, "m3": 1390, "m_s": 1600, "T1": 1.0, "T2": 1.0, "T3": 1.0,
              "zeta1": 0.10, "zeta2": 0.10, "zeta3": 0.10, "phi1": 1.0, "phi2": 1.0},
}


#: Bound [rad] of the angles that turn the completed higher modes (:func:`complete_modes`): a
#: quarter turn exchanges two modes (and their periods), so half of one holds every shape once.
ROTATION_BOUND = math.pi / 4
#: Initial step (fraction of each range) of the warm search from the first search's optimum that
#: also turns the higher modes (:func:`identify_superstructure`): searched cold with the rest, the
#: angles mix the modes and most runs end with one switched off (docs/identification.md, Other
#: buildings).
TURN_STEP = 0.05
#: Warm searches of :func:`identify_superstructure` from its optimum repaired
#: (:func:`repaired_starts`), each only while the previous one found a better optimum.
MODE_REPAIRS = 3
#: Lower bound of a floor's mass over its equal-share start when no table gives the floors: a
#: roof of a third of the other floors' mass lies within it.
FLOOR_SHARE_LOWER = 0.3


#: Band [Hz] in which :func:`spectral_periods` looks for the modes, and its segment length [s]
#: (the fitted window of Sec 3.5.2: the records hold the floors' vibration for a few seconds).
SPECTRAL_BAND_HZ = (1.0, 50.0)
SPECTRAL_SEGMENT_S = 2.0


def frf_peaks(base_acc: np.ndarray, rel_acc: np.ndarray, dt: float) -> tuple[float, ...]:
    """Frequencies [Hz] of the peaks of the fixed-base superstructure's frequency response
    Σ_floors |S_ba/S_bb|² (Welch estimates over :data:`SPECTRAL_SEGMENT_S` segments of the base
    acceleration ``base_acc`` and the relative floor accelerations ``rel_acc`` (N, n_samples), both
    m/s²) in :data:`SPECTRAL_BAND_HZ`, highest first, each at least 20 % in frequency from a
    higher one. The spectrum of the floors alone peaks at the isolated building's modes, not the
    fixed-base ones stage 2 fits."""
    from scipy import signal

    x = np.asarray(base_acc, dtype=float)
    fs = 1.0 / dt
    nper = max(8, min(x.size, int(round(SPECTRAL_SEGMENT_S * fs))))
    f, sbb = signal.welch(x, fs, nperseg=nper)
    sbb = np.where(sbb > 0, sbb, np.inf)
    frf = sum(np.abs(signal.csd(x, y, fs, nperseg=nper)[1]) ** 2 for y in np.atleast_2d(rel_acc)) / sbb**2
    inside = (f >= SPECTRAL_BAND_HZ[0]) & (f <= SPECTRAL_BAND_HZ[1])
    peak = np.flatnonzero(inside[1:-1] & (frf[1:-1] > frf[:-2]) & (frf[1:-1] >= frf[2:])) + 1
    chosen: list[float] = []
    for i in peak[np.argsort(frf[peak])[::-1]]:
        if all(abs(f[i] - c) > 0.2 * min(f[i], c) for c in chosen):
            chosen.append(float(f[i]))
    return tuple(chosen)


def spectral_periods(base_acc: np.ndarray, rel_acc: np.ndarray, dt: float, n_floors: int) -> tuple[float, ...]:
    """Start periods [s] of stage 2 read off the record, as the thesis read Table 3.5's off the
    Fourier amplitude spectra of the recorded accelerations (Sec 3.5.3): the ``n_floors`` highest
    peaks of :func:`frf_peaks` (:func:`periods_of_peaks`)."""
    return periods_of_peaks(frf_peaks(base_acc, rel_acc, dt), n_floors)


def periods_of_peaks(peaks_hz: Sequence[float], n_floors: int) -> tuple[float, ...]:
    """The periods [s] of the ``n_floors`` first of ``peaks_hz`` (highest first), decreasing;
    missing peaks (a short or quiet record) continue the last period as T/k."""
    chosen = list(peaks_hz)[:n_floors]
    periods = sorted((1.0 / c for c in chosen), reverse=True) or [THESIS_TABLE_3_5["x0"]["T1"]]
    while len(periods) < n_floors:
        periods.append(periods[-1] * len(periods) / (len(periods) + 1))
    return tuple(periods)


def unheld_peaks(space: ParameterSpace, x: Sequence[float], peaks_hz: Sequence[float]) -> ParameterSpace:
    """``space`` started at ``x`` with every mode ``x`` switched off or parked
    (:func:`_modes_off`) at the period of a peak of ``peaks_hz`` (:func:`frf_peaks`)
    that no mode of ``x`` holds — a mode that is on holds the peak nearest to its frequency —: the
    lowest such peak above the mode below it that is on and below the one above it, one peak a
    mode (mode n is the n-th slowest); a mode with no such peak keeps ``space``'s start. The
    record's first ``n_floors`` peaks can be held by the modes that are on while a weaker one is
    the mode that went off (a four-storey frame whose 10-Hz peak ranked below a spurious one at
    41 Hz, where the base input is weak)."""
    cols = _mode_columns(space.names)
    off = _modes_off(space, x)
    on = {m: 1.0 / float(x[t]) for m, (t, _) in enumerate(cols) if m not in off}
    peaks = np.asarray(peaks_hz, dtype=float)
    held = {int(np.argmin(np.abs(peaks - f))) for f in on.values()} if peaks.size else set()
    free = sorted(float(f) for i, f in enumerate(peaks) if i not in held)
    x0 = list(space.x0)
    for mode in sorted(off):
        below = max((f for m, f in on.items() if m < mode), default=0.0)
        above = min((f for m, f in on.items() if m > mode), default=np.inf)
        slot = [f for f in free if below < f < above]
        if slot:
            t = cols[mode][0]
            x0[t] = float(np.clip(1.0 / slot[0], space.lower[t], space.upper[t]))
            free.remove(slot[0])
    return dataclasses.replace(space, x0=tuple(x0))


def superstructure_table(n_floors: int, periods: Sequence[float] | None = None) -> dict[str, dict[str, float]]:
    """Start point and bounds of stage 2's search for ``n_floors`` floors (names of
    :func:`parameter_names` with ``m_s``).

    :data:`THESIS_TABLE_3_5` for 3 floors, whose periods the thesis read off the Augusta records'
    spectra. For another number the table's construction (docs/identification.md, Other
    buildings): its superstructure mass m_s (and ±15 %) in equal floors — the table's masses came
    from the floor areas, which a record does not hold —, each searched from
    :data:`FLOOR_SHARE_LOWER` of its start up to m_s; the start ``periods`` [s] read off the record
    in the same way (:func:`spectral_periods`; without them T1 = 0.15 s and T1/n), in [0.02, 1] s;
    1 % damping in [0, 10 %]; a first mode linear in height, in [0, 1]. Stage 2 identifies mass
    ratios only (the synthesis' λ sets the scale), so m_s fixes the units, not the building.
    """
    n = int(n_floors)
    if n == 3:
        return {k: dict(v) for k, v in THESIS_TABLE_3_5.items()}
    names = parameter_names(n, free_total_mass=True)  # raises for n < 1
    t = THESIS_TABLE_3_5
    m_s = t["x0"]["m_s"]
    starts = tuple(periods) if periods is not None else tuple(t["x0"]["T1"] / i for i in range(1, n + 1))
    if len(starts) != n:
        raise ConfigError(f"superstructure_table: {n} floors take {n} start periods, got {len(starts)}")
    x0 = {"m_s": m_s, **{f"m{i}": m_s / n for i in range(1, n + 1)},
          **{f"T{i}": T for i, T in enumerate(starts, start=1)},
          **{f"zeta{i}": t["x0"]["zeta1"] for i in range(1, n + 1)}, **{f"phi{i}": i / n for i in range(1, n)}}
    lower = {"m_s": t["lower"]["m_s"], **{f"m{i}": FLOOR_SHARE_LOWER * m_s / n for i in range(1, n + 1)},
             **{f"T{i}": t["lower"]["T3"] for i in range(1, n + 1)},
             **{f"zeta{i}": 0.0 for i in range(1, n + 1)}, **{f"phi{i}": 0.0 for i in range(1, n)}}
    upper = {"m_s": t["upper"]["m_s"], **{f"m{i}": m_s for i in range(1, n + 1)},
             **{f"T{i}": t["upper"]["T1"] for i in range(1, n + 1)},
             **{f"zeta{i}": t["upper"]["zeta1"] for i in range(1, n + 1)}, **{f"phi{i}": 1.0 for i in range(1, n)}}
    return {k: {name: d[name] for name in names} for k, d in (("x0", x0), ("lower", lower), ("upper", upper))}


def with_angles(space: ParameterSpace, x: Sequence[float]) -> ParameterSpace:
    """``space`` (without angles) with the higher modes' angles added (:func:`parameter_names`
    order), started at ``x`` and zero angles (the completion), every step :data:`TURN_STEP` of
    its range: a warm search around ``x``."""
    n = sum(1 for k in space.names if k.startswith("T"))
    k = rotation_count(n)
    return dataclasses.replace(
        space, names=tuple(space.names) + tuple(f"rot{i}" for i in range(1, k + 1)),
        x0=tuple(map(float, x)) + (0.0,) * k, lower=tuple(space.lower) + (-ROTATION_BOUND,) * k,
        upper=tuple(space.upper) + (ROTATION_BOUND,) * k, sigma0=TURN_STEP,
        units=tuple(space.units) + ("rad",) * k, log_scale=tuple(space.log_scale) + (False,) * k)


def _mode_columns(names: Sequence[str]) -> list[tuple[int, int]]:
    """(period column, damping column) of each mode n = 1..N in ``names``."""
    names = list(names)
    return [(i, names.index("zeta" + k[1:])) for i, k in enumerate(names) if k.startswith("T")]


def _modes_off(space: ParameterSpace, x: Sequence[float]) -> set[int]:
    """The modes (0-based) ``x`` switched off (period on ``space``'s lower bound) or parked
    (damping on its upper bound)."""
    sides = space.on_bound(np.asarray(x, dtype=float))
    return {m for m, (t, z) in enumerate(_mode_columns(space.names)) if sides[t] == "lower" or sides[z] == "upper"}


def _at_start(out: list[float], space: ParameterSpace, start: ParameterSpace, mode: int) -> None:
    """Put ``mode`` (0-based) of ``out`` (a point of ``space``) back at ``start``'s period and damping."""
    for i in _mode_columns(space.names)[mode]:
        out[i] = start.x0[start.index(space.names[i])]


def modes_switched_on(space: ParameterSpace, x: Sequence[float], start: ParameterSpace) -> tuple[float, ...]:
    """``x`` with every mode whose period ``x`` puts on the lower bound of ``space`` (a mode the
    search switched off: its response quasi-static, its damping then free to go anywhere) or whose
    damping it puts on the upper bound (a mode parked beside another, taking up what that one
    leaves) back at ``start``'s period and damping. A search that switched a mode off has no slope
    to switch it on again (docs/identification.md, Other buildings)."""
    out = list(map(float, x))
    for mode in _modes_off(space, out):
        _at_start(out, space, start, mode)
    return tuple(out)


def modes_in_order(space: ParameterSpace, x: Sequence[float]) -> tuple[float, ...]:
    """``x`` with the periods in decreasing order, each damping ratio moved with its period and
    the angles back at zero (clipped into ``space``'s box; ``x`` itself if they are in order):
    mode n, the completion's n−1-node mode, then gets the n-th longest period. A search that gave
    a higher mode a longer period than a lower one (periods are not forced to decrease,
    :func:`identify_superstructure`) has fitted the two modes' shapes to each other's
    frequencies, an optimum the angles cannot turn out of (docs/identification.md, Other
    buildings)."""
    out = np.array(x, dtype=float)
    t, z = (list(c) for c in zip(*_mode_columns(space.names)))
    if np.all(np.diff(out[t]) <= 0):
        return tuple(map(float, x))
    order = np.argsort(-out[t], kind="stable")
    out[t], out[z] = out[t][order], out[z][order]
    out[[i for i, k in enumerate(space.names) if k.startswith("rot")]] = 0.0
    return tuple(np.clip(out, space.lower, space.upper).tolist())


def repaired_starts(space: ParameterSpace, x: Sequence[float], *starts: ParameterSpace) -> list[tuple[float, ...]]:
    """Starts of a warm search that repair the optimum ``x`` of ``space`` (empty: nothing to repair).

    A mode switched off is switched on (:func:`modes_switched_on`) at each of ``starts``' periods
    and damping (the search's own start, and the periods read off the record: a table's start can
    lie far from another building's mode). If the periods are then out of order, which mode is
    wrong the order does not say: a higher mode parked at a lower one's frequency with its damping
    on the bound (taking up what the lower one leaves), or two modes that swapped their
    frequencies. So the starts are the modes put in order (:func:`modes_in_order`) and, for each
    mode out of order, that mode alone back at a start's period and damping, the angles kept.
    ``starts`` share ``space``'s bounds. Each start once, in this order.
    """
    x = tuple(map(float, x))
    t = [c[0] for c in _mode_columns(space.names)]
    out: list[tuple[float, ...]] = []
    for start in starts:
        on = modes_switched_on(space, x, start)
        periods = np.asarray(on)[t]
        misplaced = [a for a in range(len(t))
                     if np.any(periods[:a] < periods[a]) or np.any(periods[a + 1:] > periods[a])]
        out.append(modes_in_order(space, on))  # ``on`` itself when nothing is misplaced
        for mode in misplaced:
            y = list(on)
            _at_start(y, space, start, mode)
            out.append(tuple(y))
    return [y for i, y in enumerate(out) if y != x and y not in out[:i]]


def _split(X: np.ndarray, names: Sequence[str]):
    """(masses, total or None, periods, damping, φ1 with roof 1, angles or None) of the rows of
    ``X`` in the order of ``names`` (:func:`parameter_names`)."""
    X = np.atleast_2d(X)
    n = sum(1 for k in names if k.startswith("T"))
    free_total_mass = "m_s" in names
    j = n + int(free_total_mass)
    masses = X[:, :n]
    total = X[:, n] if free_total_mass else None
    periods = X[:, j:j + n]
    zetas = X[:, j + n:j + 2 * n]
    phi1 = np.concatenate([X[:, j + 2 * n:j + 3 * n - 1], np.ones((X.shape[0], 1))], axis=1)
    rot = X[:, j + 3 * n - 1:] if _has_angles(names) else None
    return masses, total, periods, zetas, phi1, rot


@dataclass(frozen=True)
class SuperstructureFitness:
    """Batched stage-2 fitness (Eq 3.18 + total-mass penalty) for :func:`~hbis.identify.cmaes.minimize`.

    Parameters
    ----------
    base_acc : ndarray, shape (n_samples,)
        Base absolute acceleration [m/s²] over the fitted window, starting at rest.
    rel_vel, rel_acc : ndarray, shape (N, n_samples)
        Measured floor velocities [m/s] and accelerations [m/s²] relative to the base.
    dt : float
    names : tuple of str
        Parameter names, :func:`parameter_names` order.
    total_mass : float, optional
        m_s [t] of the penalty; required unless ``"m_s"`` is a parameter.

    Mode n is the completed mode with n−1 nodes and gets period T_n; the periods are not
    forced to decrease (Table 3.5's ranges overlap, as here): a wall on disordered periods
    biases the search towards the lower bound of T3 (docs/identification.md, Mode order).
    """

    base_acc: np.ndarray
    rel_vel: np.ndarray
    rel_acc: np.ndarray
    dt: float
    names: tuple[str, ...]
    total_mass: float | None = None
    _energies: tuple[float, float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        a_b = _check_signal(self.base_acc, self.dt)
        v = np.asarray(self.rel_vel, dtype=float)
        a = np.asarray(self.rel_acc, dtype=float)
        if v.ndim != 2 or v.shape != a.shape or v.shape[1] != a_b.size:
            raise ConfigError(
                f"stage 2: relative velocities {v.shape} and accelerations {a.shape} must both be "
                f"(n_floors, {a_b.size}) like the base acceleration"
            )
        n = v.shape[0]
        free = "m_s" in self.names
        expected = parameter_names(n, free_total_mass=free, rotations=_has_angles(self.names))
        if tuple(self.names) != expected:
            raise ConfigError(f"stage 2: parameters {tuple(self.names)} do not match the {n} floors; expected {expected}")
        if not free and not (self.total_mass is not None and self.total_mass > 0):
            raise ConfigError("stage 2: give total_mass (t) or make 'm_s' a parameter (the total-mass penalty needs one)")
        object.__setattr__(self, "base_acc", a_b)
        object.__setattr__(self, "rel_vel", v)
        object.__setattr__(self, "rel_acc", a)
        # the pooled energies that normalise the errors (Eq 3.18), once for every generation
        object.__setattr__(self, "_energies", (float(np.sum(v**2)), float(np.sum(a**2))))

    @property
    def n_floors(self) -> int:
        return self.rel_vel.shape[0]

    def __call__(self, X: np.ndarray) -> np.ndarray:
        n = self.n_floors
        masses, total, periods, zetas, phi1, rot = _split(np.asarray(X, dtype=float), self.names)
        modes = complete_modes(masses, phi1, rot)
        W, _ = _participations(masses, modes)
        sse_v, sse_a = modal_squared_errors(2 * np.pi / periods, zetas, W, self.base_acc, self.dt, self.rel_vel,
                                            self.rel_acc)
        m_s = total if total is not None else self.total_mass
        return superstructure_fitness_of_pooled(sse_v / self._energies[0], sse_a / self._energies[1], masses, m_s)


@dataclass(frozen=True)
class SuperstructureIdentification:
    """Result of :func:`identify_superstructure`.

    Attributes
    ----------
    identification : IdentificationResult
        CMA-ES runs, best parameters, repeatability, bound hits.
    model : ModalSuperstructure
        The identified model (modes completed, roof-normalised).
    node_pattern_ok : bool
        Whether mode n has n−1 sign changes for every n (Eq 3.17b).
    periods_decreasing : bool
        Whether T_1 > T_2 > ... (the n−1-node mode is the n-th slowest).
    nrmse_vel, nrmse_acc : tuple of float
        NRMSE [%] per floor over the fitted window.
    nrmse_disp : tuple of float or None
        Same for relative displacements when they were given (not fitted, Sec 3.5.2).
    mass_scale_identified : bool
        Always False: the response fixes mass ratios only; the scale is that of ``m_s``.
    """

    identification: IdentificationResult
    model: ModalSuperstructure
    node_pattern_ok: bool
    periods_decreasing: bool
    nrmse_vel: tuple[float, ...]
    nrmse_acc: tuple[float, ...]
    nrmse_disp: tuple[float, ...] | None
    mass_scale_identified: bool = False

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary: ``masses`` [t], ``frequencies`` [Hz], ``damping`` [%], ``modes``
        (columns, roof = 1), ``error``, ``repeat``, ``runs`` and the checks."""
        out = self.identification.as_dict()
        m = self.model
        out["parameters"] = {
            "masses": m.masses.tolist(),
            "frequencies": m.frequencies_hz.tolist(),
            "damping": (100 * m.damping).tolist(),
            "modes": m.modes.T.tolist(),
        }
        out.update(
            node_pattern_ok=self.node_pattern_ok,
            periods_decreasing=self.periods_decreasing,
            mass_scale_identified=self.mass_scale_identified,
            nrmse_vel=list(self.nrmse_vel),
            nrmse_acc=list(self.nrmse_acc),
            nrmse_disp=None if self.nrmse_disp is None else list(self.nrmse_disp),
        )
        return out


def identify_superstructure(
    base_acc: np.ndarray,
    rel_vel: np.ndarray,
    rel_acc: np.ndarray,
    dt: float,
    space: ParameterSpace,
    *,
    rel_disp: np.ndarray | None = None,
    total_mass: float | None = None,
    window_s: float = 2.0,
    runs: int = 10,
    seed: int = 1,
    popsize: int | None = None,
    options: Mapping[str, Any] | None = None,
    scheduler: Any = "local",
    checkpoint: Any = None,
    progress: bool | None = None,
    tol_x: float = 0.005,
    tol_f: float = 0.01,
    turn_runs: int = 2,
) -> SuperstructureIdentification:
    """Identify the fixed-base superstructure from the relative floor response (Sec 3.5).

    The search of ``space`` completes the higher modes by :func:`complete_modes`' rule; a warm
    search (``turn_runs`` runs at :data:`TURN_STEP`) then starts from its optimum with the angles
    that turn them freed (:func:`with_angles`; none below three floors) and any mode it switched
    off back at ``space``'s start (:func:`modes_switched_on`), and replaces it if its
    fitness is lower by more than ``tol_f`` (relative: what the repeatability counts as the same
    optimum); a mode still off after it is switched on once more from that optimum, where the
    angles have turned the modes (the rule's completion can be too far off for the mode to help
    before). The rule fits the Augusta building's modes, not a shear frame's, and cold runs on
    a two-storey frame stop short of an optimum the warm restart reaches (docs/identification.md,
    Other buildings).

    Parameters
    ----------
    base_acc : ndarray, shape (n_samples,)
        Absolute base (ground-floor) acceleration [m/s²], starting at the release (at rest).
    rel_vel, rel_acc : ndarray, shape (N, n_samples)
        Floor velocities [m/s] and accelerations [m/s²] relative to the base (floors 1..N).
    dt : float
        Sampling interval [s].
    space : ParameterSpace
        Names of :func:`parameter_names` (see :func:`superstructure_space`, :data:`THESIS_TABLE_3_5`).
    rel_disp : ndarray, shape (N, n_samples), optional
        Relative displacements [m]; only reported (NRMSE), not fitted (Sec 3.5.2).
    total_mass : float, optional
        m_s [t] of the penalty when ``m_s`` is not a parameter.
    window_s : float
        Length of the fitted window from the first sample (2 s in Sec 3.5.2).
    runs, seed, popsize, options, scheduler, checkpoint, progress, tol_x, tol_f
        Passed to :func:`hbis.identify.cmaes.minimize` (of the first search; the warm one has no
        checkpoint).
    turn_runs : int
        Runs of the warm search; 0 keeps the first search's result and the rule's modes (as does a
        ``space`` that holds the angles already).

    Returns
    -------
    SuperstructureIdentification
    """
    a_b = _check_signal(base_acc, dt)
    n_w = min(a_b.size, int(round(window_s / dt)) + 1)
    if n_w < 2:
        raise ConfigError(f"window_s = {window_s} s holds fewer than 2 samples at dt = {dt} s")
    v = np.asarray(rel_vel, dtype=float)
    a = np.asarray(rel_acc, dtype=float)
    for label, arr in (("rel_vel", v), ("rel_acc", a)) + ((("rel_disp", np.asarray(rel_disp, dtype=float)),) if rel_disp is not None else ()):
        if arr.ndim != 2 or arr.shape[1] != a_b.size:
            raise ConfigError(f"stage 2: {label} has shape {arr.shape}; expected (n_floors, {a_b.size})")
    fitness = SuperstructureFitness(a_b[:n_w], v[:, :n_w], a[:, :n_w], float(dt), space.names, total_mass)
    result = minimize(
        fitness, space, runs=runs, seed=seed, popsize=popsize, options=options, scheduler=scheduler,
        checkpoint=checkpoint, progress=progress, tol_x=tol_x, tol_f=tol_f,
    )
    n = fitness.n_floors

    def warm(best, start: ParameterSpace):
        """``best``, or a warm search from ``start`` if it is better by more than ``tol_f`` (not
        the same optimum again)."""
        again = minimize(
            dataclasses.replace(fitness, names=start.names), start, runs=turn_runs, seed=seed, popsize=popsize,
            options=options, scheduler=scheduler, progress=progress, tol_x=tol_x, tol_f=tol_f,
        )
        return again if again.best_f < (1 - tol_f) * best.best_f else best

    if turn_runs > 0 and not _has_angles(space.names):
        result = warm(result, with_angles(result.space, modes_switched_on(result.space, result.best_x, space)))
        x0 = list(space.x0)
        peaks = frf_peaks(a_b, a, dt)
        for (i, _), period in zip(_mode_columns(space.names), periods_of_peaks(peaks, n)):
            x0[i] = float(np.clip(period, space.lower[i], space.upper[i]))
        record = dataclasses.replace(space, x0=tuple(x0))  # the periods read off the record
        for _ in range(MODE_REPAIRS if _has_angles(result.space.names) else 0):
            before = result
            unheld = unheld_peaks(space, result.best_x[:len(space.names)], peaks)
            for x in repaired_starts(result.space, result.best_x, space, record, unheld):
                result = warm(result, dataclasses.replace(before.space, x0=x, sigma0=TURN_STEP))
            if result is before:
                break
    masses, _, periods, zetas, phi1, rot = _split(np.asarray(result.best_x), result.space.names)
    model = modal_superstructure(masses[0], periods[0], zetas[0], phi1[0], None if rot is None else rot[0])
    resp = relative_response(model, a_b[:n_w], dt)
    disp = None
    if rel_disp is not None:
        disp = tuple(nrmse(np.asarray(rel_disp, dtype=float)[:, :n_w], resp.u).tolist())
    return SuperstructureIdentification(
        identification=result,
        model=model,
        node_pattern_ok=bool(np.all(sign_changes(model.modes) == np.arange(n))),
        periods_decreasing=bool(np.all(np.diff(model.periods) < 0)),
        nrmse_vel=tuple(nrmse(v[:, :n_w], resp.v).tolist()),
        nrmse_acc=tuple(nrmse(a[:, :n_w], resp.a).tolist()),
        nrmse_disp=disp,
    )
