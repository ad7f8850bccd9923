"""Device-test mode: the stroke is imposed, the force comes out.

Every model here maps an imposed displacement history ``u`` [m], sampled with step ``dt`` [s],
to a force history [kN], batched over candidates (one row per CMA-ES candidate). The
hysteretic cores are exact for a stroke that is linear between samples (piecewise-constant
velocity), so they are converged at any sampling rate; the only approximations are the
Bouc–Wen sub-steps (RK4, checked against the closed form of the n = 1 loading branch) and the
velocity of the rate-dependent terms, the central difference of the stroke.

Cores (one per model, each with direction-dependent slip levels ``F_pos`` > 0 in the positive
and ``F_neg`` > 0 in the negative direction, as a self-energising band brake has):

* :func:`coulomb_force` — rigid-plastic Coulomb slider, force ``+F_pos`` while the stroke grows
  and ``−F_neg`` while it shrinks. Stick is handled exactly as the set-valued law: when the
  stroke does not move the force keeps its last value (the rigid-plastic limit of an
  elasto-plastic slider), instead of the ``sign(0) = 0`` of a regularised law.
* :func:`element_force` — ``N`` parallel elasto-plastic (Jenkin) elements (a Masing / Iwan
  model), each a spring with a shared backlash (dead zone of half-width ``g``) in series with a
  slider; optional breakaway (static strength ``r`` times the kinetic one, Sec. "static versus
  kinetic friction"). One element without gap is the elastic–perfectly-plastic slider; many
  elements give a smooth, rate-independent transition after each reversal.
* :func:`bouc_wen_force`, :func:`lugre_force`, :func:`dahl_force` — the smooth-hysteresis
  and dynamic-friction laws a user tries first.

:func:`device_force` composes a core with additive terms (viscous, Stribeck, parallel spring,
force offset, sensor lag, measured inputs) from a parameter mapping: which parameters are
present chooses the model, so that the candidate effects of :mod:`hbis.loop.effects` compose.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numba
import numpy as np

from hbis.errors import ConfigError

__all__ = [
    "N_ELEMENTS",
    "DeviceInput",
    "device_input",
    "stroke_velocity",
    "coulomb_force",
    "element_force",
    "iwan_elements",
    "bouc_wen_force",
    "lugre_force",
    "dahl_force",
    "device_force",
    "CORE_PARAMETERS",
    "SMOOTH_STATE",
    "BACKLASH_STATE",
    "backlash_state",
    "core_of",
]

#: Elements of the distributed (Iwan) core.
N_ELEMENTS = 12
#: Transition length [m] used when an effect needs an element core but no stiffness was identified
#: (rigid-plastic within 1 nm, far below the 1.5 µm resolution of the measured strokes).
RIGID_TRANSITION_M = 1e-9
#: Largest Bouc–Wen RK4 sub-step, as a fraction of the yield stroke u_y.
BW_MAX_SUBSTEP = 0.05


@dataclass(frozen=True)
class DeviceInput:
    """What a device test imposes and measures besides the force.

    Attributes
    ----------
    u : ndarray, shape (n,)
        Imposed stroke [m].
    dt : float
        Time step [s].
    aux : dict[str, ndarray]
        Measured auxiliary inputs (e.g. band-tension actuator forces [kN]), each shape (n,).
    """

    u: np.ndarray
    dt: float
    aux: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        u = np.ascontiguousarray(self.u, dtype=float)
        if u.ndim != 1 or u.size < 3 or not np.all(np.isfinite(u)):
            raise ConfigError(f"DeviceInput: stroke must be a finite 1-D array of >= 3 samples, got shape {u.shape}")
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ConfigError(f"DeviceInput: dt must be > 0, got {self.dt}")
        for name, a in self.aux.items():
            if np.shape(a) != u.shape:
                raise ConfigError(f"DeviceInput: aux channel {name!r} has shape {np.shape(a)}, stroke {u.shape}")
        object.__setattr__(self, "u", u)

    @property
    def n(self) -> int:
        """Number of samples."""
        return self.u.size


def device_input(record, aux_channels: tuple[str, ...] = ()) -> DeviceInput:
    """DeviceInput of a :class:`hbis.io.records.DeviceTestRecord` (SI units)."""
    from hbis.errors import RecordError

    missing = [c for c in aux_channels if c not in record.data]
    if missing:
        raise RecordError(f"{record.path}: no channel(s) {missing} (has {sorted(record.data)})")
    return DeviceInput(record.stroke_m, record.dt, {c: record.data[c] for c in aux_channels})


def stroke_velocity(u: np.ndarray, dt: float) -> np.ndarray:
    """Stroke velocity [m/s] by central differences (one-sided at the ends)."""
    return np.gradient(np.asarray(u, dtype=float), dt)


def _rows(*values, n_c=None) -> list[np.ndarray]:
    arrs = [np.atleast_1d(np.asarray(v, dtype=float)) for v in values]
    try:
        arrs = np.broadcast_arrays(*arrs)
    except ValueError as exc:
        raise ConfigError(f"device model parameters do not broadcast: {[a.shape for a in arrs]}") from exc
    return [np.ascontiguousarray(a.reshape(-1)) for a in arrs]


def _check_positive(**values) -> None:
    for name, v in values.items():
        if np.any(~(np.asarray(v) > 0)):
            raise ConfigError(f"device model: {name} must be > 0, got {v}")


@numba.njit(cache=True)
def _coulomb(u, fp, fn, out):  # pragma: no cover - compiled
    n_c, n_t = out.shape
    for c in range(n_c):
        f = 0.0
        for k in range(n_t):
            du = u[k] - (u[k - 1] if k > 0 else 0.0)  # unloaded at u = 0, as the other cores
            if du > 0:
                f = fp[c]
            elif du < 0:
                f = -fn[c]
            out[c, k] = f


def coulomb_force(u: np.ndarray, F_pos, F_neg) -> np.ndarray:
    """Rigid-plastic Coulomb slider (exact set-valued stick), shape (n_c, n).

    Parameters
    ----------
    u : ndarray, shape (n,)
        Stroke [m]; the slider starts unloaded at u = 0 (force 0 until the stroke first moves;
        a record starting at u[0] ≠ 0 has moved there, as for the element core).
    F_pos, F_neg : float or ndarray, shape (n_c,)
        Slip force [kN] in the positive / negative direction, both > 0.
    """
    u = np.ascontiguousarray(u, dtype=float)
    fp, fn = _rows(F_pos, F_neg)
    _check_positive(F_pos=fp, F_neg=fn)
    out = np.empty((fp.size, u.size))
    _coulomb(u, fp, fn, out)
    return out


@numba.njit(cache=True)
def _elements(u, k, fp, fn, gap, ratio, p0, out):  # pragma: no cover - compiled
    n_c, n_e = k.shape
    n_t = u.size
    p = np.empty(n_e)
    stuck = np.empty(n_e, dtype=np.bool_)
    for c in range(n_c):
        g = gap[c]
        r = ratio[c]
        for e in range(n_e):
            p[e] = p0[c]
            stuck[e] = True
        for t in range(n_t):
            total = 0.0
            for e in range(n_e):
                x = u[t] - p[e]
                if x > g:
                    f = k[c, e] * (x - g)
                elif x < -g:
                    f = k[c, e] * (x + g)
                else:
                    f = 0.0
                up = fp[c, e] * (r if stuck[e] else 1.0)
                lo = fn[c, e] * (r if stuck[e] else 1.0)
                if f > up:
                    f = fp[c, e]
                    p[e] = u[t] - g - f / k[c, e]
                    stuck[e] = False
                elif f < -lo:
                    f = -fn[c, e]
                    p[e] = u[t] + g - f / k[c, e]
                    stuck[e] = False
                elif not stuck[e]:
                    # still on the slip level only if the force sits at it; unloading re-sticks
                    if not (f >= fp[c, e] * (1 - 1e-12) or f <= -fn[c, e] * (1 - 1e-12)):
                        stuck[e] = True
                total += f
            out[c, t] = total


def element_force(u, k, f_pos, f_neg, gap=0.0, breakaway_ratio=1.0, p0=0.0) -> np.ndarray:
    """Parallel elasto-plastic elements with a shared backlash, shape (n_c, n).

    Element ``e`` is a spring ``k_e`` with a dead zone ``|x| ≤ g`` (backlash of total width ``2g``)
    in series with a slider of strengths ``+f_pos_e`` / ``−f_neg_e``; all elements see the same
    stroke and their forces add. The return mapping is exact for a stroke linear between
    samples (each step is monotonic). With ``breakaway_ratio`` r > 1 a stuck element holds up to
    ``r`` times its strength, then drops to its kinetic strength and slides until it unloads.

    Parameters
    ----------
    u : ndarray, shape (n,)
        Stroke [m].
    k, f_pos, f_neg : ndarray, shape (n_c, n_e) or (n_e,)
        Element stiffnesses [kN/m] and strengths [kN], > 0.
    gap : float or ndarray, shape (n_c,)
        Backlash half-width g [m], >= 0.
    breakaway_ratio : float or ndarray, shape (n_c,)
        Static-to-kinetic strength ratio, >= 1.
    p0 : float or ndarray, shape (n_c,)
        Initial slider position [m] of every element (0: unloaded, gap centred on u = 0).
    """
    u = np.ascontiguousarray(u, dtype=float)
    k, fp, fn = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (k, f_pos, f_neg))
    k, fp, fn = (np.ascontiguousarray(a) for a in np.broadcast_arrays(k, fp, fn))
    _check_positive(k=k, f_pos=fp, f_neg=fn)
    g, r, p0 = _rows(gap, breakaway_ratio, p0)
    n_c = k.shape[0]
    g, r, p0 = (np.ascontiguousarray(np.broadcast_to(a, (n_c,))) for a in (g, r, p0))
    if np.any(g < 0) or np.any(r < 1):
        raise ConfigError(f"element_force: need gap >= 0 and breakaway_ratio >= 1, got {g}, {r}")
    out = np.empty((n_c, u.size))
    _elements(u, k, fp, fn, g, r, p0, out)
    return out


def iwan_elements(F_pos, F_neg, transition_m, shape_q=None, n_elements: int = N_ELEMENTS):
    """Stiffnesses and strengths of the element core, each shape (n_c, n_e).

    Element ``e = 1..N`` reverses fully over ``d_e = δ e/N`` after a reversal (the last over the
    whole transition length δ) and carries the weight ``w_e ∝ d_e^q`` of the slip force, so the
    force after a reversal (gap aside) is ``F(s) = −F_from + (F_pos + F_neg) Σ_e w_e min(s/d_e, 1)``:
    a Masing curve whose shape ``q`` moves the stiffness toward the start (q < 0) or the end
    (q > 0) of the transition. Without ``shape_q`` the core is one element (elastic–perfectly
    plastic, stiffness ``(F_pos + F_neg)/δ``).

    Parameters
    ----------
    F_pos, F_neg : float or ndarray, shape (n_c,)
        Slip forces [kN].
    transition_m : float or ndarray, shape (n_c,)
        Distance δ [m] from a reversal to full slip in the other direction (backlash excluded).
    shape_q : float or ndarray, shape (n_c,), optional
        Weight exponent q [-].
    """
    fp, fn, delta = _rows(F_pos, F_neg, transition_m)
    _check_positive(F_pos=fp, F_neg=fn, transition_m=delta)
    if shape_q is None:
        w = np.ones((fp.size, 1))
        d = delta[:, None]
    else:
        (q,) = _rows(shape_q)
        q = np.broadcast_to(q, fp.shape)
        frac = np.arange(1, n_elements + 1) / n_elements
        w = frac[None, :] ** q[:, None]
        w = w / w.sum(axis=1, keepdims=True)
        d = delta[:, None] * frac[None, :]
    k = w * (fp + fn)[:, None] / d
    return k, w * fp[:, None], w * fn[:, None]


def _asymmetric(z: np.ndarray, fp: np.ndarray, fn: np.ndarray) -> np.ndarray:
    """Normalised hysteretic variable z ∈ [−1, 1] → force with slip levels +F_pos / −F_neg."""
    return z * np.where(z > 0, fp[:, None], fn[:, None])


@numba.njit(cache=True)
def _bouc_wen(u, uy, nn, beta, z0, out):  # pragma: no cover - compiled
    n_c, n_t = out.shape
    for c in range(n_c):
        z = z0[c]
        for t in range(n_t):
            du = u[t] - (u[t - 1] if t > 0 else 0.0)  # z0 refers to u = 0, as the other cores
            m = 1 + int(abs(du) / (BW_MAX_SUBSTEP * uy[c]))
            h = du / m
            for _ in range(m):
                k1 = _bw_rate(z, h, uy[c], nn[c], beta[c])
                k2 = _bw_rate(z + 0.5 * k1, h, uy[c], nn[c], beta[c])
                k3 = _bw_rate(z + 0.5 * k2, h, uy[c], nn[c], beta[c])
                k4 = _bw_rate(z + k3, h, uy[c], nn[c], beta[c])
                z += (k1 + 2 * k2 + 2 * k3 + k4) / 6.0
            out[c, t] = z


@numba.njit(cache=True)
def _bw_rate(z, h, uy, nn, beta):  # pragma: no cover - compiled
    s = 1.0 if h * z > 0 else -1.0
    return h / uy * (1.0 - abs(z) ** nn * (beta * s + 1.0 - beta))


@numba.njit(cache=True)
def _bw_steps(z, du, uy, nn, beta, stop_at_zero):  # pragma: no cover - compiled
    """Advance z over the stroke increment du (RK4 sub-steps); with ``stop_at_zero`` stop where an
    unloading z reaches 0 (linear interpolation inside the sub-step): returns (z, stroke left)."""
    m = 1 + int(abs(du) / (BW_MAX_SUBSTEP * uy))
    h = du / m
    for i in range(m):
        k1 = _bw_rate(z, h, uy, nn, beta)
        k2 = _bw_rate(z + 0.5 * k1, h, uy, nn, beta)
        k3 = _bw_rate(z + 0.5 * k2, h, uy, nn, beta)
        k4 = _bw_rate(z + k3, h, uy, nn, beta)
        zn = z + (k1 + 2 * k2 + 2 * k3 + k4) / 6.0
        if stop_at_zero and z * h < 0 and zn * z <= 0:
            frac = z / (z - zn)
            return 0.0, du - (i + frac) * h
        z = zn
    return z, 0.0


@numba.njit(cache=True)
def _dahl_to_zero(y, s, rate, alpha):  # pragma: no cover - compiled
    """Stroke |du| after which an unloading Dahl state y (moving in direction s, s·y < 0) reaches 0."""
    w0 = 1.0 + abs(y)
    if alpha == 1.0:
        d = np.log(w0)
    else:
        d = (w0 ** (1.0 - alpha) - 1.0) / (1.0 - alpha)
    return d / rate


@numba.njit(cache=True)
def _dahl_step(y, du, rate, alpha):  # pragma: no cover - compiled
    s = 1.0 if du > 0 else -1.0
    w = max(1.0 - s * y, 0.0)
    d = abs(du) * rate
    if alpha == 1.0:
        w = w * np.exp(-d)
    elif alpha < 1.0:
        w = max(w ** (1.0 - alpha) - (1.0 - alpha) * d, 0.0) ** (1.0 / (1.0 - alpha))
    elif w > 0.0:
        w = (w ** (1.0 - alpha) + (alpha - 1.0) * d) ** (1.0 / (1.0 - alpha))
    return s * (1.0 - w)


@numba.njit(cache=True)
def _gapped(u, law, p1, p2, p3, gap, s0, out):  # pragma: no cover - compiled
    """One-state law (law 0: Bouc–Wen p1 = u_y, p2 = n, p3 = β; law 1: Dahl p1 = σ/F_a, p2 = α) in
    series with a backlash of half-width g: the stroke increment first closes the backlash while
    the law is unloaded (state 0), the state then follows the law; an unloading state stops at 0
    and the rest of the increment opens the backlash. Initial state from s0 (see backlash_state),
    at u = 0: the first sample moves the stroke from 0 to u[0]."""
    n_c, n_t = out.shape
    for c in range(n_c):
        g = gap[c]
        s = s0[c]
        if s > 1.0:
            xg, z = g, min(s - 1.0, 1.0)
        elif s < -1.0:
            xg, z = -g, max(s + 1.0, -1.0)
        else:
            xg, z = s * g, 0.0
        for t in range(n_t):
            rem = u[t] - (u[t - 1] if t > 0 else 0.0)  # the state refers to u = 0 (as p0 of the elements)
            for _ in range(4):
                if rem == 0.0:
                    break
                if z == 0.0:
                    xn = xg + rem
                    if xn > g:
                        rem, xg = xn - g, g
                    elif xn < -g:
                        rem, xg = xn + g, -g
                    else:
                        xg = xn
                        break
                    if law == 0:
                        z, rem = _bw_steps(z, rem, p1[c], p2[c], p3[c], False)
                    else:
                        z = _dahl_step(z, rem, p1[c], p2[c])
                        rem = 0.0
                elif z * rem > 0:
                    if law == 0:
                        z, rem = _bw_steps(z, rem, p1[c], p2[c], p3[c], False)
                    else:
                        z = _dahl_step(z, rem, p1[c], p2[c])
                        rem = 0.0
                elif law == 0:
                    z, rem = _bw_steps(z, rem, p1[c], p2[c], p3[c], True)
                else:
                    d0 = _dahl_to_zero(z, 1.0 if rem > 0 else -1.0, p1[c], p2[c])
                    if abs(rem) < d0 * (1.0 - 1e-9):
                        z = _dahl_step(z, rem, p1[c], p2[c])
                        rem = 0.0
                    else:
                        z = 0.0
                        rem -= d0 if rem > 0 else -d0
            out[c, t] = z


def backlash_state(s0: float, gap: float) -> tuple[float, float]:
    """(backlash position [m], normalised state z) of the engagement coordinate ``s0`` ∈ [−2, 2].

    ``|s0| ≤ 1``: unloaded (z = 0), the linkage at ``s0·g`` in its backlash; ``s0 > 1``: the
    backlash closed at +g and ``z = s0 − 1`` (``s0 < −1`` likewise). One scalar spans every
    consistent initial state of a one-state law behind a backlash (z ≠ 0 only with it closed).
    """
    if s0 > 1:
        return gap, min(s0 - 1, 1.0)
    if s0 < -1:
        return -gap, max(s0 + 1, -1.0)
    return s0 * gap, 0.0


def bouc_wen_force(u, F_pos, F_neg, uy_m, n_exp, beta, z0=0.0, gap_m=None, s0=0.0) -> np.ndarray:
    """Bouc–Wen hysteresis, ``F = F_pos z`` for z > 0 and ``F_neg z`` for z < 0, shape (n_c, n).

    ``dz/du = [1 − |z|^n (β sgn(du·z) + 1 − β)] / u_y`` (A = 1, β + γ = 1, so |z| → 1 in slip);
    Integrated with RK4 in the stroke variable, sub-steps no longer than
    :data:`BW_MAX_SUBSTEP` u_y; z starts at 0.

    Parameters
    ----------
    uy_m : yield displacement u_y [m], > 0;  n_exp : sharpness n [-], > 0;  beta : β in [0, 1];
    z0 : initial z in [−1, 1] (0: unloaded);
    gap_m : backlash half-width g [m] in series (None: no backlash; the state is then ``s0`` of
    :func:`backlash_state` instead of ``z0``).
    """
    u = np.ascontiguousarray(u, dtype=float)
    fp, fn, uy, nn, be, z0 = _rows(F_pos, F_neg, uy_m, n_exp, beta, z0)
    _check_positive(F_pos=fp, F_neg=fn, uy_m=uy, n_exp=nn)
    z = np.empty((fp.size, u.size))
    if gap_m is None:
        _bouc_wen(u, uy, nn, be, z0, z)
    else:
        g, s0 = (np.ascontiguousarray(np.broadcast_to(a, fp.shape)) for a in _rows(gap_m, s0))
        if np.any(g < 0):
            raise ConfigError(f"bouc_wen_force: gap_m must be >= 0, got {g}")
        _gapped(u, 0, uy, nn, be, g, s0, z)
    return _asymmetric(z, fp, fn)


@numba.njit(cache=True)
def _lugre(u, dt, sigma0, sigma1, fa, ratio, vs, z0, out):  # pragma: no cover - compiled
    n_c, n_t = out.shape
    for c in range(n_c):
        z = z0[c] * fa[c] / sigma0[c]
        for t in range(n_t):
            v = (u[t] - (u[t - 1] if t > 0 else 0.0)) / dt  # the state refers to u = 0
            if v == 0.0:
                zdot = 0.0
            else:
                g = fa[c] * (1.0 + (ratio[c] - 1.0) * np.exp(-(v / vs[c]) ** 2))
                a = sigma0[c] * abs(v) / g
                zss = v / a
                znew = zss + (z - zss) * np.exp(-a * dt)
                zdot = (znew - z) / dt
                z = znew
            out[c, t] = sigma0[c] * z + sigma1[c] * zdot


@numba.njit(cache=True)
def _lugre_gapped(u, dt, sigma0, sigma1, fa, ratio, vs, gap, s0, out):  # pragma: no cover - compiled
    """LuGre behind a backlash of half-width g: while the bristles are unloaded (z = 0) the stroke
    first crosses the backlash; an unloading z stops at 0 (the time it takes is exact for the
    step's constant velocity) and the rest of the step opens the backlash."""
    n_c, n_t = out.shape
    for c in range(n_c):
        g = gap[c]
        zmax = fa[c] / sigma0[c]
        s = s0[c]
        if s > 1.0:
            xg, z = g, min(s - 1.0, 1.0) * zmax
        elif s < -1.0:
            xg, z = -g, max(s + 1.0, -1.0) * zmax
        else:
            xg, z = s * g, 0.0
        for t in range(n_t):
            v = (u[t] - (u[t - 1] if t > 0 else 0.0)) / dt  # the state refers to u = 0
            z_start = z
            tau = dt  # time left in the step
            if v != 0.0:
                gv = fa[c] * (1.0 + (ratio[c] - 1.0) * np.exp(-(v / vs[c]) ** 2))
                a = sigma0[c] * abs(v) / gv
                zss = v / a
                for _ in range(3):
                    if tau <= 0.0:
                        break
                    if z == 0.0:
                        xn = xg + v * tau
                        if xn > g:
                            tau, xg = (xn - g) / v, g
                        elif xn < -g:
                            tau, xg = (xn + g) / v, -g
                        else:
                            xg, tau = xn, 0.0
                            break
                        z = zss * (1.0 - np.exp(-a * tau))  # loading from 0: no crossing
                        tau = 0.0
                    elif z * v > 0:
                        z = zss + (z - zss) * np.exp(-a * tau)
                        tau = 0.0
                    else:
                        t0 = np.log((z - zss) / (-zss)) / a  # time for z to reach 0
                        if t0 >= tau:
                            z = zss + (z - zss) * np.exp(-a * tau)
                            tau = 0.0
                        else:
                            z = 0.0
                            tau -= t0
            out[c, t] = sigma0[c] * z + sigma1[c] * (z - z_start) / dt


def lugre_force(u, dt, F_pos, F_neg, sigma0, sigma1, fs_ratio, vs, z0=0.0, gap_m=None, s0=0.0) -> np.ndarray:
    """LuGre friction, shape (n_c, n).

    ``dz/dt = v − σ0 |v| z / g(v)``, ``g(v) = F_a [1 + (r − 1) exp(−(v/v_s)²)]``,
    ``F_a = (F_pos + F_neg)/2``, ``F̃ = σ0 z + σ1 dz/dt``, and the force is ``F̃ F_pos/F_a`` when
    positive, ``F̃ F_neg/F_a`` when negative (direction-dependent levels; a viscous σ2 v is the
    separate viscous term). Exact for a velocity constant between samples (the z
    equation is then linear with constant coefficients).

    Parameters
    ----------
    sigma0 : bristle stiffness [kN/m];  sigma1 : bristle damping [kN s/m];
    fs_ratio : static/Coulomb ratio r >= 1;  vs : Stribeck velocity [m/s];
    z0 : initial bristle deflection in units of F_a/σ0, in [−1, 1] (0: unloaded);
    gap_m, s0 : backlash in series and its initial state, as for :func:`bouc_wen_force`.
    """
    u = np.ascontiguousarray(u, dtype=float)
    fp, fn, sg0, s1, r, v_s, z0 = _rows(F_pos, F_neg, sigma0, sigma1, fs_ratio, vs, z0)
    _check_positive(F_pos=fp, F_neg=fn, sigma0=sg0, vs=v_s)
    out = np.empty((fp.size, u.size))
    fa = 0.5 * (fp + fn)
    if gap_m is None:
        _lugre(u, float(dt), sg0, s1, fa, r, v_s, z0, out)
    else:
        g, st = (np.ascontiguousarray(np.broadcast_to(a, fp.shape)) for a in _rows(gap_m, s0))
        if np.any(g < 0):
            raise ConfigError(f"lugre_force: gap_m must be >= 0, got {g}")
        _lugre_gapped(u, float(dt), sg0, s1, fa, r, v_s, g, st, out)
    return _asymmetric(out / fa[:, None], fp, fn)


@numba.njit(cache=True)
def _dahl(u, rate, alpha, y0, out):  # pragma: no cover - compiled
    n_c, n_t = out.shape
    for c in range(n_c):
        y = y0[c]
        for t in range(n_t):
            du = u[t] - (u[t - 1] if t > 0 else 0.0)  # y0 refers to u = 0
            if du != 0.0:
                s = 1.0 if du > 0 else -1.0
                w = max(1.0 - s * y, 0.0)
                d = abs(du) * rate[c]
                if alpha[c] == 1.0:
                    w = w * np.exp(-d)
                elif alpha[c] < 1.0:
                    w = max(w ** (1.0 - alpha[c]) - (1.0 - alpha[c]) * d, 0.0) ** (1.0 / (1.0 - alpha[c]))
                elif w > 0.0:
                    w = (w ** (1.0 - alpha[c]) + (alpha[c] - 1.0) * d) ** (1.0 / (1.0 - alpha[c]))
                y = s * (1.0 - w)
            out[c, t] = y


def dahl_force(u, F_pos, F_neg, sigma, alpha, z0=0.0, gap_m=None, s0=0.0) -> np.ndarray:
    """Dahl friction, ``dy/du = (σ/F_a)(1 − y sgn du)^α``, ``F = F_pos y`` (y > 0) or ``F_neg y``.

    ``F_a = (F_pos + F_neg)/2``; shape (n_c, n).

    Integrated in closed form on every (monotonic) step, so exact.

    Parameters
    ----------
    sigma : initial stiffness σ [kN/m], > 0;  alpha : exponent α [-], > 0;
    z0 : initial y in [−1, 1] (0: unloaded);
    gap_m, s0 : backlash in series and its initial state, as for :func:`bouc_wen_force`.
    """
    u = np.ascontiguousarray(u, dtype=float)
    fp, fn, sg, al, y0 = _rows(F_pos, F_neg, sigma, alpha, z0)
    _check_positive(F_pos=fp, F_neg=fn, sigma=sg, alpha=al)
    fa = 0.5 * (fp + fn)
    y = np.empty((fp.size, u.size))
    if gap_m is None:
        _dahl(u, np.ascontiguousarray(sg / fa), al, y0, y)
    else:
        g, s0 = (np.ascontiguousarray(np.broadcast_to(a, fp.shape)) for a in _rows(gap_m, s0))
        if np.any(g < 0):
            raise ConfigError(f"dahl_force: gap_m must be >= 0, got {g}")
        _gapped(u, 1, np.ascontiguousarray(sg / fa), al, al, g, s0, y)
    return _asymmetric(y, fp, fn)


#: Parameters that choose the hysteretic core of :func:`device_force`, by core. ``gap_m`` (the
#: backlash) belongs to the element core unless a Bouc–Wen, LuGre or Dahl core is chosen, which it
#: then sits in series with (state ``s0`` of :func:`backlash_state`).
CORE_PARAMETERS = {
    "bouc_wen": ("bw_uy_m", "bw_n", "bw_beta"),
    "lugre": ("lugre_sigma0_kN_per_m", "lugre_sigma1_kNs_per_m", "lugre_fs_ratio", "lugre_vs_m_per_s"),
    "dahl": ("dahl_sigma_kN_per_m", "dahl_alpha"),
    "elements": ("transition_m", "shape_q", "gap_m", "breakaway_ratio", "p0_m"),
}
#: Initial state of the smooth cores (Bouc–Wen z, LuGre normalised bristle deflection, Dahl y),
#: in [−1, 1]; 0 (unloaded) if absent. The element core's is ``p0_m``.
SMOOTH_STATE = "z0"
#: Initial state of a smooth core behind a backlash (:func:`backlash_state`), in [−2, 2].
BACKLASH_STATE = "s0"
_SHARED = ("gap_m",)


def core_of(names) -> str:
    """Name of the core ('coulomb', 'elements', 'bouc_wen', 'lugre', 'dahl') a parameter set chooses."""
    names = set(names)
    present = [c for c, ps in CORE_PARAMETERS.items() if any(n in names and n not in _SHARED for n in ps)]
    if len(present) > 1:
        raise ConfigError(f"device_force: parameters of several cores {present} given together")
    if present:
        return present[0]
    return "elements" if "gap_m" in names else "coulomb"


def _core(x: Mapping[str, np.ndarray], inp: DeviceInput) -> np.ndarray:
    u = inp.u
    fp, fn = x["F_pos_kN"], x["F_neg_kN"]
    core = core_of(x)
    z0 = x.get(SMOOTH_STATE, 0.0)
    gap, s0 = x.get("gap_m"), x.get(BACKLASH_STATE, 0.0)
    if core == "coulomb":
        return coulomb_force(u, fp, fn)
    if core == "bouc_wen":
        return bouc_wen_force(u, fp, fn, x["bw_uy_m"], x["bw_n"], x["bw_beta"], z0, gap, s0)
    if core == "lugre":
        return lugre_force(u, inp.dt, fp, fn, x["lugre_sigma0_kN_per_m"], x["lugre_sigma1_kNs_per_m"],
                           x["lugre_fs_ratio"], x["lugre_vs_m_per_s"], z0, gap, s0)
    if core == "dahl":
        return dahl_force(u, fp, fn, x["dahl_sigma_kN_per_m"], x["dahl_alpha"], z0, gap, s0)
    delta = x.get("transition_m", RIGID_TRANSITION_M)
    k, f_pos, f_neg = iwan_elements(fp, fn, delta, x.get("shape_q"))
    return element_force(u, k, f_pos, f_neg, x.get("gap_m", 0.0), x.get("breakaway_ratio", 1.0),
                         x.get("p0_m", 0.0))


def _lagged(F: np.ndarray, lag_s: np.ndarray, dt: float) -> np.ndarray:
    """``F(t − τ)`` by linear interpolation, holding the first sample before the start."""
    n = F.shape[1]
    pos = np.arange(n)[None, :] - np.asarray(lag_s, dtype=float).reshape(-1, 1) / dt
    pos = np.clip(pos, 0.0, n - 1)
    i0 = np.minimum(np.floor(pos).astype(int), n - 2)
    frac = pos - i0
    rows = np.arange(F.shape[0])[:, None]
    return F[rows, i0] * (1 - frac) + F[rows, i0 + 1] * frac


def device_force(params: Mapping[str, np.ndarray | float], inp: DeviceInput) -> np.ndarray:
    """Force [kN] of a composed device model under an imposed stroke, shape (n_c, n).

    The parameters present choose the model (see :mod:`hbis.loop.effects` for their meaning
    and units). ``F_pos_kN`` and ``F_neg_kN`` are always required; the core is Coulomb unless
    parameters of one of :data:`CORE_PARAMETERS` are given; then the additive terms

    ``+ c v + ΔF_s sgn(v) exp(−(v/v_s)²) + k_p u + F_0 + Σ_j b_j a_j(t)``

    (viscous, Stribeck, parallel spring, offset, measured inputs ``a_j`` named ``gain_<channel>``)
    and finally a sensor lag τ (``lag_s``): the model force is read at ``t − τ``.

    Raises
    ------
    ConfigError
        Missing slip forces, parameters of two cores, an unknown parameter, or a measured input
        the DeviceInput does not carry.
    """
    x = {k: np.atleast_1d(np.asarray(v, dtype=float)) for k, v in params.items()}
    for name in ("F_pos_kN", "F_neg_kN"):
        if name not in x:
            raise ConfigError(f"device_force: parameter {name!r} is required, got {sorted(x)}")
    known = {"F_pos_kN", "F_neg_kN", "c_kNs_per_m", "stribeck_dF_kN", "stribeck_vs_m_per_s",
             "k_par_kN_per_m", "offset_kN", "lag_s", SMOOTH_STATE, BACKLASH_STATE}.union(*CORE_PARAMETERS.values())
    unknown = [k for k in x if k not in known and not k.startswith("gain_")]
    if unknown:
        raise ConfigError(f"device_force: unknown parameter(s) {unknown}")
    F = _core(x, inp)
    n_c = F.shape[0]
    col = {k: v.reshape(-1, 1) for k, v in x.items()}
    if any(k in x for k in ("c_kNs_per_m", "stribeck_dF_kN")):
        v = stroke_velocity(inp.u, inp.dt)[None, :]
        if "c_kNs_per_m" in x:
            F = F + col["c_kNs_per_m"] * v
        if "stribeck_dF_kN" in x:
            F = F + col["stribeck_dF_kN"] * np.sign(v) * np.exp(-((v / col["stribeck_vs_m_per_s"]) ** 2))
    if "k_par_kN_per_m" in x:
        F = F + col["k_par_kN_per_m"] * inp.u[None, :]
    if "offset_kN" in x:
        F = F + col["offset_kN"]
    for name in (k for k in x if k.startswith("gain_")):
        channel = name[len("gain_"):]
        if channel not in inp.aux:
            raise ConfigError(f"device_force: measured input {channel!r} not given (have {sorted(inp.aux)})")
        F = F + col[name] * inp.aux[channel][None, :]
    if "lag_s" in x:
        F = _lagged(np.broadcast_to(F, (max(n_c, x["lag_s"].size), F.shape[1])), x["lag_s"], inp.dt)
    return F
