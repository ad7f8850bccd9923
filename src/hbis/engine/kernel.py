"""Compiled kernels of the MLF time step (numba).

The step is derived in ``docs/engine.md``; in short, with h the time step and
``S = M/h + C/2 + h(K + K_r)/4`` (K_r = B_e diag(k1) B_eᵀ, the post-yield rubber
stiffness), the velocity at the end of the step is

    v1 = v* − S⁻¹ G F̂,          G = [B_e diag(α/2), B_f],  α = k_e/(k_e + k_h),

where the unknown dissipative forces F̂ = (F_p, F̄_f) are the rubber plastic-slider
forces at the end of the step and the step-mean friction forces.  Their dual
velocities are the step-mean plastic rates and the end-of-step slip rates,

    ν̂ = ν̃ − D F̂,   D = Gᵀ S⁻¹ G + diag(1/(h (k_e + k_h)), 0),

and the flow rules (ν̂ in the normal cone of the box |F̂| ≤ U) make F̂ the minimiser of
½ F̂ᵀ D F̂ − F̂ᵀ ν̃ over the box (Eq 4.31).  D is constant for a given model and h.

Functions here work on a :class:`StepData` tuple of precomputed arrays and on
the output arrays of the simulation, indexed by step, so that the compiled
whole-loop path (:func:`run_native`) and the Python loop that calls a qpsolvers
backend between :func:`predict` and :func:`correct` share every line of physics.
"""

from __future__ import annotations

from typing import NamedTuple

import threading

import numba as nb
import numpy as np

#: Backend sessions of the simulation running in this thread (object mode).
_ACTIVE = threading.local()


def _solve_callback(b: int, q: np.ndarray, x: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> int:
    """Solve the step's QP (box ``lb``, ``ub``) with backend ``b`` of the active chain,
    warm-started from ``x``; write the answer into ``x``.  Returns 1 if the backend reports
    success, 0 otherwise (called from :func:`run_backends` in object mode).
    Sessions must not modify ``q`` or ``x``."""
    xb, ok = _ACTIVE.sessions[b].solve(q, x, lb, ub)
    if ok:
        x[:] = xb  # a non-finite answer fails the KKT check that follows
    return int(ok)

#: A backend's friction unknown closer than this to ±1 (fraction of capacity)
#: counts as sliding; farther inside the box, as stuck.
ACTIVE_TOL = 1e-6

#: Feasibility and sign tolerance of the native box solver, relative to the
#: normalised bounds (±1) and to the size of the linear term.  It only absorbs
#: round-off: the answer is the exact KKT point of the active set it reports.
NATIVE_TOL = 1e-13


class StepData(NamedTuple):
    """Precomputed, step-independent arrays of one model at one time step h."""

    h: float
    minv: np.ndarray  # (n,) inverse of the diagonal mass, 1/t
    C: np.ndarray  # (n, n)
    K: np.ndarray  # (n, n)
    SAv: np.ndarray  # (n, n) S⁻¹ (M/h − C/2 − h(K + K_r)/4)
    SAu: np.ndarray  # (n, n) −S⁻¹ (K + K_r/2)
    SBr: np.ndarray  # (n, R) S⁻¹ B_e
    Sinv: np.ndarray  # (n, n)
    SG: np.ndarray  # (n, m) S⁻¹ G
    G: np.ndarray  # (n, m)
    Br: np.ndarray  # (n, R)
    Bf: np.ndarray  # (n, F)
    ke: np.ndarray  # (R,)
    kh: np.ndarray  # (R,)
    alpha: np.ndarray  # (R,)
    U: np.ndarray  # (m,) box bounds F_y, F_f0 (kN)
    scale: np.ndarray  # (m,) normalisation of the unknowns (U, or 1 where U = 0)
    Dn: np.ndarray  # (m, m) D in normalised unknowns: diag(scale) D diag(scale)
    Dinv: np.ndarray  # (2^m, m, m) inverses of the principal blocks of Dn
    fdof: np.ndarray  # (F,) DOF index of each friction group
    laws: np.ndarray  # (K, 6) friction laws: group, N (kN), μ_min, μ_max, v_ref (m/s), μ_static


@nb.njit(cache=True, error_model="numpy")
def build_step_data(m, C, K, Br, ke, kh, Fy, Bf, Ff0, laws, fdof, h):
    """The :class:`StepData` of a model at time step ``h`` (see the module docstring).

    Parameters: diagonal masses ``m`` (n,), ``C``, ``K`` (n, n), rubber map ``Br``
    (n, R) with ``ke``, ``kh``, ``Fy`` (R,), friction map ``Bf`` (n, F) with
    ``Ff0`` (F,) (largest capacities), member friction ``laws`` (K, 6) (see
    :class:`hbis.model.FrictionGroups`) and the DOF of each friction group
    ``fdof`` (F,).  If D is not
    positive definite, ``Dinv`` is left zero (callers check D).
    """
    n = m.size
    R = ke.size
    F = Ff0.size
    k1 = ke * kh / (ke + kh)
    Kr = (Br * k1) @ Br.T
    M = np.diag(m)
    S = M / h + 0.5 * C + 0.25 * h * (K + Kr)
    Sinv = np.linalg.inv(S)
    Av = M / h - 0.5 * C - 0.25 * h * (K + Kr)
    Au = -(K + 0.5 * Kr)
    alpha = ke / (ke + kh)
    G = np.empty((n, R + F))
    G[:, :R] = Br * (0.5 * alpha)
    G[:, R:] = Bf
    D = G.T @ (Sinv @ G)
    for r in range(R):
        D[r, r] += 1.0 / (h * (ke[r] + kh[r]))
    U = np.concatenate((Fy, Ff0))
    scale = np.where(U > 0, U, 1.0)
    Dn = np.empty_like(D)
    for r in range(R + F):
        for c in range(R + F):
            Dn[r, c] = 0.5 * (D[r, c] + D[c, r]) * scale[r] * scale[c]
    return StepData(h, 1.0 / m, np.ascontiguousarray(C), np.ascontiguousarray(K),
                    np.ascontiguousarray(Sinv @ Av), np.ascontiguousarray(Sinv @ Au),
                    np.ascontiguousarray(Sinv @ Br), np.ascontiguousarray(Sinv),
                    np.ascontiguousarray(Sinv @ G), G, np.ascontiguousarray(Br), np.ascontiguousarray(Bf),
                    ke.copy(), kh.copy(), alpha, U, scale, Dn,
                    free_set_inverses(Dn) if is_positive_definite(Dn) else np.zeros((2 ** (R + F), R + F, R + F)),
                    fdof.copy(), laws.copy())


@nb.njit(cache=True, error_model="numpy")
def is_positive_definite(D):
    """True if the symmetric matrix D has a Cholesky factor."""
    m = D.shape[0]
    L = np.zeros((m, m))
    for r in range(m):
        for c in range(r + 1):
            acc = D[r, c]
            for k in range(c):
                acc -= L[r, k] * L[c, k]
            if r == c:
                if acc <= 0.0:
                    return False
                L[r, r] = np.sqrt(acc)
            else:
                L[r, c] = acc / L[c, c]
    return True


@nb.njit(cache=True, inline="always", error_model="numpy")
def capacity(sd, j, speed):
    """Friction capacity of group j at slip speed ``speed`` (m/s), kN; at zero
    speed the breakaway (static) capacity."""
    cap = 0.0
    for k in range(sd.laws.shape[0]):
        if int(sd.laws[k, 0]) != j:
            continue
        N, mu_min, mu_max, v_ref, mu_s = sd.laws[k, 1], sd.laws[k, 2], sd.laws[k, 3], sd.laws[k, 4], sd.laws[k, 5]
        if speed == 0.0:
            cap += N * mu_s
        elif mu_min == mu_max:
            cap += N * mu_max
        else:
            cap += N * (mu_max - (mu_max - mu_min) * np.exp(-speed / v_ref))
    return cap


@nb.njit(cache=True, inline="always", error_model="numpy")
def friction_bounds(i, sd, v, lb, ub):
    """Box of the friction unknowns for step i: ± the capacity at the slip
    speed at the start of the step, as a fraction of the normalising force."""
    R = sd.ke.size
    for j in range(sd.fdof.size):
        c = capacity(sd, j, abs(v[i, sd.fdof[j]])) / sd.scale[R + j] if sd.U[R + j] > 0 else 0.0
        ub[R + j] = c
        lb[R + j] = -c


@nb.njit(cache=True, inline="always", error_model="numpy")
def predict(i, sd, P, u, v, up, Fe, vstar, q):
    """Free velocity v* and the linear term of step i → i+1, written into
    ``vstar`` (n,) — the velocity at the end of the step with F̂ = 0, m/s — and
    ``q`` (m,) — the linear term of the normalised QP, ``−scale · ν̃``."""
    n = vstar.size
    R = sd.ke.size
    h = sd.h
    for k in range(n):
        acc = 0.0
        for c in range(n):
            acc += sd.SAv[k, c] * v[i, c] + sd.SAu[k, c] * u[i, c] + sd.Sinv[k, c] * 0.5 * (P[i, c] + P[i + 1, c])
        for r in range(R):
            acc -= sd.SBr[k, r] * 0.5 * Fe[i, r]
        vstar[k] = acc
    for j in range(q.size):
        acc = 0.0
        for k in range(n):
            acc += sd.G[k, j] * vstar[k]
        q[j] = acc
    for r in range(R):
        bu = 0.0
        bv = 0.0
        for k in range(n):
            bu += sd.Br[k, r] * u[i, k]
            bv += sd.Br[k, r] * v[i, k]
        q[r] += sd.alpha[r] * bu / h - up[i, r] / h + 0.5 * sd.alpha[r] * bv
    for k in range(q.size):
        q[k] = -sd.scale[k] * q[k]


@nb.njit(cache=True, inline="always", error_model="numpy")
def correct(i, sd, P, x, stuck, ub, vstar, u, v, a, up, Fe, Fh, Fp, Ff, Ffm, Fcap):
    """Complete step i → i+1 from the normalised QP solution ``x`` (Table 4.2).

    ``stuck[j]`` says that friction group j ended the step inside its box (stick);
    ``ub`` is the step's box.  Writes row i+1 of every state and output array
    (``Fcap``: the friction capacity the step used, kN).
    """
    h = sd.h
    n = vstar.size
    R = sd.ke.size
    F = sd.fdof.size
    m = R + F
    for k in range(n):
        acc = vstar[k]
        for j in range(m):
            acc -= sd.SG[k, j] * sd.scale[j] * x[j]
        v[i + 1, k] = acc
    for j in range(F):
        if stuck[j]:
            # stick: the flow rule makes the slip rate zero; remove round-off
            v[i + 1, sd.fdof[j]] = 0.0
    for k in range(n):
        u[i + 1, k] = u[i, k] + 0.5 * h * (v[i, k] + v[i + 1, k])
    for r in range(R):
        bu1 = 0.0
        for k in range(n):
            bu1 += sd.Br[k, r] * u[i + 1, k]
        Fpr = sd.scale[r] * x[r]
        up[i + 1, r] = (sd.ke[r] * bu1 - Fpr) / (sd.ke[r] + sd.kh[r])
        Fe[i + 1, r] = sd.ke[r] * (bu1 - up[i + 1, r])
        Fh[i + 1, r] = sd.kh[r] * up[i + 1, r]
        Fp[i + 1, r] = Fpr
    # forces other than friction, for the end-of-step friction and acceleration
    for k in range(n):
        acc = P[i + 1, k]
        for c in range(n):
            acc -= sd.C[k, c] * v[i + 1, c] + sd.K[k, c] * u[i + 1, c]
        for r in range(R):
            acc -= sd.Br[k, r] * Fe[i + 1, r]
        a[i + 1, k] = acc
    for j in range(F):
        d = sd.fdof[j]
        r_d = a[i + 1, d]
        Ffm[i + 1, j] = sd.scale[R + j] * x[R + j]
        Fcap[i + 1, j] = sd.scale[R + j] * ub[R + j]
        hold = capacity(sd, j, 0.0)
        if stuck[j] and abs(r_d) <= hold:
            # Table 4.2: the DOF stays at rest while |required friction| <= breakaway capacity
            Ff[i + 1, j] = r_d
        elif stuck[j]:
            Ff[i + 1, j] = hold if r_d > 0 else -hold
        elif v[i + 1, d] != 0.0:
            f1 = capacity(sd, j, abs(v[i + 1, d]))
            Ff[i + 1, j] = f1 if v[i + 1, d] > 0 else -f1
        else:
            Ff[i + 1, j] = Ffm[i + 1, j]
        a[i + 1, d] -= Ff[i + 1, j]
    for k in range(n):
        a[i + 1, k] *= sd.minv[k]


@nb.njit(cache=True, error_model="numpy")
def free_set_inverses(D):
    """Inverses of every principal block of D: ``Dinv[mask]`` holds the inverse
    of D restricted to the indices set in the bit mask (other entries 0).

    D is constant over a simulation, so the 2^m reduced systems of the
    active-set search are factorised once instead of at every step.
    """
    m = D.shape[0]
    Dinv = np.zeros((2**m, m, m))
    idx = np.empty(m, dtype=np.int64)
    for mask in range(1, 2**m):
        nf = 0
        for k in range(m):
            if mask >> k & 1:
                idx[nf] = k
                nf += 1
        sub = np.empty((nf, nf))
        for r in range(nf):
            for c in range(nf):
                sub[r, c] = D[idx[r], idx[c]]
        inv = np.linalg.inv(sub)
        for r in range(nf):
            for c in range(nf):
                Dinv[mask, idx[r], idx[c]] = inv[r, c]
    return Dinv


@nb.njit(cache=True, inline="always", error_model="numpy")
def _solve_pattern(D, Dinv, q, act, x, lo, hi, b, idx):
    """Solve the box QP lo ≤ x ≤ hi with the bounds of ``act`` (−1 lower,
    +1 upper, 0 free) imposed as equalities; return the largest KKT violation
    (0 when the pattern is optimal).  A variable with lo = hi is fixed whatever
    ``act`` says.  ``Dinv`` from :func:`free_set_inverses`; ``b``, ``idx`` are
    work arrays of size m.
    """
    m = q.size
    if m == 0:
        return 0.0
    nf = 0
    mask = 0
    for k in range(m):
        if lo[k] == hi[k]:
            x[k] = lo[k]
        elif act[k] == 0:
            idx[nf] = k
            nf += 1
            mask |= 1 << k
        else:
            x[k] = hi[k] if act[k] > 0 else lo[k]
    for r in range(nf):
        acc = -q[idx[r]]
        for k in range(m):
            if not (mask >> k & 1):
                acc -= D[idx[r], k] * x[k]
        b[r] = acc
    for r in range(nf):
        acc = 0.0
        for c in range(nf):
            acc += Dinv[mask, idx[r], idx[c]] * b[c]
        x[idx[r]] = acc
    qmax = 0.0
    for k in range(m):
        qmax = max(qmax, abs(q[k]))
    gscale = 1.0 + qmax
    viol = 0.0
    for k in range(m):
        if lo[k] == hi[k]:
            continue
        if act[k] == 0:
            viol = max(viol, x[k] - hi[k], lo[k] - x[k])
        else:
            g = q[k]
            for c in range(m):
                g += D[k, c] * x[c]
            viol = max(viol, act[k] * g / gscale)
    return viol


@nb.njit(cache=True, error_model="numpy")
def solve_box_native(D, q, act, x, lo, hi):
    """Exact solution of min ½xᵀDx + qᵀx subject to lo ≤ x ≤ hi (D positive definite).

    Active-set search: the previous step's pattern ``act`` first, then all 3^m
    patterns.  The strictly convex QP has
    one KKT point; the pattern that satisfies the KKT conditions to round-off
    gives it exactly (a Cholesky solve, no iteration tolerance).  ``act`` and
    ``x`` are updated in place; returns the KKT violation of the answer (at most
    :data:`NATIVE_TOL` when the KKT conditions hold).
    """
    m = q.size
    return _solve_box(D, free_set_inverses(D), q, act, x, lo, hi, np.empty(m), np.empty(m, dtype=np.int64),
                      np.empty(m, dtype=np.int64), np.empty(m, dtype=np.int64))


@nb.njit(cache=True, inline="always", error_model="numpy")
def _solve_box(D, Dinv, q, act, x, lo, hi, b, idx, trial, best):
    """:func:`solve_box_native` with the block inverses ``Dinv`` and preallocated
    work arrays ``b`` (m,) and int64 ``idx``, ``trial``, ``best`` (m,).  The previous pattern is
    tried inline; the search over all patterns, rarely needed, is a separate
    call.  (No array views are made here: in the hot loop each view costs a
    reference-count update.)"""
    v0 = _solve_pattern(D, Dinv, q, act, x, lo, hi, b, idx)
    if v0 > NATIVE_TOL:
        v0 = _search_patterns(D, Dinv, q, act, x, lo, hi, b, idx, trial, best, v0)
    return v0


@nb.njit(cache=True, error_model="numpy")
def _search_patterns(D, Dinv, q, act, x, lo, hi, b, idx, trial, best, v0):
    """Try all 3^m active patterns; keep the first that satisfies the KKT
    conditions, or the least violating one."""
    m = q.size
    best[:] = act
    best_v = v0
    for code in range(3**m):
        c = code
        for k in range(m):
            trial[k] = c % 3 - 1
            c //= 3
        vv = _solve_pattern(D, Dinv, q, trial, x, lo, hi, b, idx)
        if vv <= NATIVE_TOL:
            act[:] = trial
            return vv
        if vv < best_v:
            best_v = vv
            best[:] = trial
    act[:] = best
    return _solve_pattern(D, Dinv, q, act, x, lo, hi, b, idx)


@nb.njit(cache=True, inline="always", error_model="numpy")
def kkt_residual(D, q, x, ub):
    """Jacobi-scaled natural residual ‖x − clip(x − (Dx + q)/diag(D), −ub, ub)‖∞.

    Component k is how far x_k lies from the minimiser along its own coordinate,
    as a fraction of the device's capacity; zero at the KKT point.
    """
    m = q.size
    res = 0.0
    for k in range(m):
        g = q[k]
        for c in range(m):
            g += D[k, c] * x[c]
        y = min(max(x[k] - g / D[k, k], -ub[k]), ub[k])
        res = max(res, abs(x[k] - y))
    return res


@nb.njit(cache=True, inline="always", error_model="numpy")
def _loop_arrays(sd, n, act):
    """Work arrays of a time loop: x (initial guess from ``act``), q, the box
    half-widths ub (1, or 0 where the capacity is 0), v*, stick flags, the
    lower bounds −ub, and the native solver's work arrays."""
    R = sd.ke.size
    F = sd.fdof.size
    m = R + F
    x = np.zeros(m)
    ub = np.zeros(m)
    for k in range(m):
        x[k] = act[k]
        ub[k] = 1.0 if sd.U[k] > 0 else 0.0
    return (x, np.zeros(m), ub, np.zeros(n), np.zeros(F, dtype=np.bool_), -ub,
            np.empty(m), np.empty(m, dtype=np.int64), np.empty(m, dtype=np.int64), np.empty(m, dtype=np.int64))


@nb.njit(cache=True, error_model="numpy")
def resized(sd, h):
    """The :class:`StepData` of the same model at another time step ``h``."""
    R = sd.ke.size
    return build_step_data(1.0 / sd.minv, sd.C, sd.K, sd.Br, sd.ke, sd.kh, sd.U[:R].copy(), sd.Bf,
                           sd.U[R:].copy(), sd.laws, sd.fdof, h)


@nb.njit(cache=True, error_model="numpy")
def event_fraction(i, sd, x, stuck, vstar, q, act, lb, ub, v, a, Ff):
    """Fraction θ of step i at which a friction group changes state, or −1.

    Read after :func:`correct` has written row i+1 with the step's single
    friction force.  Events: a direct reversal (θ = v₀/(v₀ − v₁)); a breakaway
    from stick, whether the step caught it (it ends sliding) or not (it ends
    stuck although the force required to hold the slider exceeds the breakaway
    capacity) — θ where the required force, linear between its values at the
    start and the end of the step, reaches the capacity; and a stop followed by
    motion inside the step (θ where the slip rate under the sliding force would
    vanish).  With several events the earliest counts.

    Returns
    -------
    theta : float
        −1 without an event.
    dof : int
        The DOF whose slip rate vanishes at θ (reversal or stop; −1 for a
        breakaway): :func:`split_step` refines θ on it.
    """
    R = sd.ke.size
    F = sd.fdof.size
    m = R + F
    theta = 2.0
    zero_dof = -1
    for j in range(F):
        d = sd.fdof[j]
        if sd.U[R + j] == 0.0:
            continue
        v0 = v[i, d]
        v1 = v[i + 1, d]
        hold = capacity(sd, j, 0.0)
        th = -1.0
        zero = False
        if not stuck[j]:
            if v0 * v1 < 0.0:
                th = v0 / (v0 - v1)
                zero = True
            elif v0 == 0.0 and v1 != 0.0:
                # force that would have held the slider over the whole step
                lo = lb.copy()
                hi = ub.copy()
                lo[R + j] = -1e300
                hi[R + j] = 1e300
                trial = act.copy()
                trial[R + j] = 0
                xs = x.copy()
                _solve_pattern(sd.Dn, sd.Dinv, q, trial, xs, lo, hi, np.empty(m), np.empty(m, dtype=np.int64))
                F0 = Ff[i, j]
                F1 = 2.0 * xs[R + j] * sd.scale[R + j] - F0
                s1 = 1.0 if v1 > 0 else -1.0
                if (F1 - F0) * s1 > 0.0:
                    th = (s1 * hold - F0) / (F1 - F0)
        elif a[i + 1, d] != 0.0:
            F1 = a[i + 1, d] / sd.minv[d] + Ff[i + 1, j]  # force required to hold it at the end
            s1 = 1.0 if F1 > 0 else -1.0
            if v0 == 0.0:
                F0 = Ff[i, j]
                if (F1 - F0) * s1 > 0.0:
                    th = (s1 * hold - F0) / (F1 - F0)
            else:
                s0 = 1.0 if v0 > 0 else -1.0
                v1s = vstar[d]
                for c in range(m):
                    xc = s0 * ub[c] if c == R + j else x[c]
                    v1s -= sd.SG[d, c] * sd.scale[c] * xc
                if v0 * v1s < 0.0:
                    th = v0 / (v0 - v1s)
                    zero = True
        if 0.0 < th < theta:
            theta = th
            zero_dof = d if zero else -1
    return (theta, zero_dof) if theta < 1.0 else (-1.0, -1)


@nb.njit(cache=True, error_model="numpy")
def split_step(i, sd, theta, zero_dof, P, u, v, a, up, Fe, Fh, Fp, Ff, Ffm, Fcap, act):
    """Redo step i as two native sub-steps of θh and (1 − θ)h, so that the
    friction event falls on a step boundary; write row i+1.

    Each sub-step is the ordinary step with the matrices of its own length
    (:func:`resized`).  When the event is a zero of the slip rate of
    ``zero_dof`` (a reversal or a stop), θ is refined by bisection until the
    first sub-step ends just before that zero (slip rate within 1e-7 of its
    start, or θ bracketed to 1e-6; false position where the overshoot shows a
    sign change, bisection where it ends stuck).  Row i+1 then holds the state at the end of the
    second sub-step; ``Fcap`` of the step is the slip-weighted mean of the two
    (the friction dissipation of the step is Fcap·|Δu| as for any step).
    """
    n = u.shape[1]
    F = sd.fdof.size
    theta = min(max(theta, 1e-3), 1.0 - 1e-3)
    Pt = np.empty((2, n))
    ut, vt, at = np.empty((2, n)), np.empty((2, n)), np.empty((2, n))
    R = sd.ke.size
    upt, Fet, Fht, Fpt = np.empty((2, R)), np.empty((2, R)), np.empty((2, R)), np.empty((2, R))
    Fft, Ffmt, Fcapt = np.empty((2, F)), np.empty((2, F)), np.empty((2, F))
    x, q, ub, vstar, stuck, lb, b, idx, trial, best = _loop_arrays(sd, n, act)
    act0 = act.copy()
    work = np.zeros((2, F))  # Fcap·|Δu| and |Δu| accumulated over the sub-steps
    lo, hi, r_lo, r_hi = 0.0, 1.0, 1.0, 0.0
    last = False
    for k in range(40):
        first = not last
        if first:
            ut[0], vt[0], at[0] = u[i], v[i], a[i]
            upt[0], Fet[0], Fht[0], Fpt[0] = up[i], Fe[i], Fh[i], Fp[i]
            Fft[0], Ffmt[0], Fcapt[0] = Ff[i], Ffm[i], Fcap[i]
            act[:] = act0
            work[:] = 0.0
        hk = theta * sd.h if first else (1.0 - theta) * sd.h
        sdk = resized(sd, hk)
        Pmid = P[i] + theta * (P[i + 1] - P[i])
        Pt[0] = P[i] if first else Pmid
        Pt[1] = Pmid if first else P[i + 1]
        predict(0, sdk, Pt, ut, vt, upt, Fet, vstar, q)
        friction_bounds(0, sdk, vt, lb, ub)
        _solve_box(sdk.Dn, sdk.Dinv, q, act, x, lb, ub, b, idx, trial, best)
        for j in range(F):
            stuck[j] = act[R + j] == 0
        correct(0, sdk, Pt, x, stuck, ub, vstar, ut, vt, at, upt, Fet, Fht, Fpt, Fft, Ffmt, Fcapt)
        for j in range(F):
            du = abs(ut[1, sd.fdof[j]] - ut[0, sd.fdof[j]])
            work[0, j] += Fcapt[1, j] * du
            work[1, j] += du
        if not first:
            break
        if zero_dof >= 0:
            # overshoot: the slip rate changed sign, or the slider ended the
            # sub-step stuck although the force exceeds what holds it
            r = vt[1, zero_dof] / v[i, zero_dof]
            over = r < 0.0 or (vt[1, zero_dof] == 0.0 and at[1, zero_dof] != 0.0)
            if not (over or r > 1e-7) or hi - lo < 1e-6 or k == 30:
                zero_dof = -1
            else:
                if over:
                    hi, r_hi = theta, r
                else:
                    lo, r_lo = theta, r
                # false position while the overshoot has a measured sign change, else bisection
                theta = lo + (hi - lo) * r_lo / (r_lo - r_hi) if r_hi < 0.0 else 0.5 * (lo + hi)
                theta = min(max(theta, lo + 0.01 * (hi - lo)), hi - 0.01 * (hi - lo))
                continue
        # keep this first sub-step and take the second
        ut[0], vt[0], at[0] = ut[1], vt[1], at[1]
        upt[0], Fet[0], Fht[0], Fpt[0] = upt[1], Fet[1], Fht[1], Fpt[1]
        Fft[0], Ffmt[0], Fcapt[0] = Fft[1], Ffmt[1], Fcapt[1]
        last = True
    u[i + 1], v[i + 1], a[i + 1] = ut[1], vt[1], at[1]
    up[i + 1], Fe[i + 1], Fh[i + 1], Fp[i + 1] = upt[1], Fet[1], Fht[1], Fpt[1]
    Ff[i + 1] = Fft[1]
    for j in range(F):
        du = abs(u[i + 1, sd.fdof[j]] - u[i, sd.fdof[j]])
        Fcap[i + 1, j] = work[0, j] / du if du > 0 else Fcapt[1, j]
        Ffm[i + 1, j] = Ffmt[1, j]


@nb.njit(cache=True, error_model="numpy")
def handle_event(i, sd, x, stuck, vstar, q, act, lb, ub, P, u, v, a, up, Fe, Fh, Fp, Ff, Ffm, Fcap):
    """Locate a friction event in step i and split the step there (one call
    site in the hot loops: the event machinery stays out of their code)."""
    theta, zero_dof = event_fraction(i, sd, x, stuck, vstar, q, act, lb, ub, v, a, Ff)
    if theta > 0.0:
        split_step(i, sd, theta, zero_dof, P, u, v, a, up, Fe, Fh, Fp, Ff, Ffm, Fcap, act)


@nb.njit(cache=True, error_model="numpy")
def run_native(sd, P, u, v, a, up, Fe, Fh, Fp, Ff, Ffm, Fcap, act, kkt):
    """The whole time loop with the native exact box solver (compiled).

    Row 0 of every array holds the initial state; ``act`` the initial active
    pattern (int64, length m).  ``kkt[i+1]`` receives the KKT violation of step i.
    """
    R = sd.ke.size
    F = sd.fdof.size
    x, q, ub, vstar, stuck, lb, b, idx, trial, best = _loop_arrays(sd, u.shape[1], act)
    for i in range(P.shape[0] - 1):
        predict(i, sd, P, u, v, up, Fe, vstar, q)
        friction_bounds(i, sd, v, lb, ub)
        # _solve_box written out: the nested inline call costs ~100 ns per step
        viol = _solve_pattern(sd.Dn, sd.Dinv, q, act, x, lb, ub, b, idx)
        if viol > NATIVE_TOL:
            viol = _search_patterns(sd.Dn, sd.Dinv, q, act, x, lb, ub, b, idx, trial, best, viol)
        kkt[i + 1] = viol
        for j in range(F):
            stuck[j] = act[R + j] == 0
        correct(i, sd, P, x, stuck, ub, vstar, u, v, a, up, Fe, Fh, Fp, Ff, Ffm, Fcap)
        # cheap test for a friction event (a sign change or start of the slip rate, or a stuck end
        # whose holding force exceeds the breakaway capacity); written out here because as an
        # inlined function it cost ~200 ns per step
        ev = False
        for j in range(F):
            d = sd.fdof[j]
            if stuck[j]:
                ev = ev or a[i + 1, d] != 0.0
            else:
                ev = ev or v[i, d] * v[i + 1, d] < 0.0 or (v[i, d] == 0.0 and v[i + 1, d] != 0.0)
        if ev:
            handle_event(i, sd, x, stuck, vstar, q, act, lb, ub, P, u, v, a, up, Fe, Fh, Fp, Ff, Ffm, Fcap)


@nb.njit(cache=True, error_model="numpy")
def run_backends(sd, P, u, v, a, up, Fe, Fh, Fp, Ff, Ffm, Fcap, act, kkt, tols, used):
    """The time loop with a chain of Python backends (compiled loop).

    Each step calls the backends of the active chain through
    :func:`_solve_callback` (object mode) in order, until one returns an answer
    whose KKT residual is at most its tolerance ``tols[b]``; ``used[b]`` counts
    the steps each solved.  Arguments as :func:`run_native`.

    Returns
    -------
    int
        −1 when every step was solved, else the index of the step that failed.
    """
    R = sd.ke.size
    F = sd.fdof.size
    m = R + F
    x, q, ub, vstar, stuck, lb, b, idx, trial, best = _loop_arrays(sd, u.shape[1], act)
    for i in range(P.shape[0] - 1):
        predict(i, sd, P, u, v, up, Fe, vstar, q)
        friction_bounds(i, sd, v, lb, ub)
        solved = False
        for kb in range(tols.size):
            with nb.objmode(status="int64"):
                status = _solve_callback(kb, q, x, lb, ub)
            if status == 1:
                res = kkt_residual(sd.Dn, q, x, ub)
                if res <= tols[kb]:
                    kkt[i + 1] = res
                    used[kb] += 1
                    solved = True
                    break
        if not solved:
            return i
        for k in range(m):
            x[k] = min(max(x[k], -ub[k]), ub[k])
        for j in range(F):
            stuck[j] = abs(x[R + j]) < ub[R + j] * (1.0 - ACTIVE_TOL)
        correct(i, sd, P, x, stuck, ub, vstar, u, v, a, up, Fe, Fh, Fp, Ff, Ffm, Fcap)
        for j in range(F):
            act[R + j] = 0 if stuck[j] else (1 if x[R + j] > 0 else -1)
        # cheap test for a friction event (a sign change or start of the slip rate, or a stuck end
        # whose holding force exceeds the breakaway capacity); written out here because as an
        # inlined function it cost ~200 ns per step
        ev = False
        for j in range(F):
            d = sd.fdof[j]
            if stuck[j]:
                ev = ev or a[i + 1, d] != 0.0
            else:
                ev = ev or v[i, d] * v[i + 1, d] < 0.0 or (v[i, d] == 0.0 and v[i + 1, d] != 0.0)
        if ev:
            # event sub-steps are solved natively (their matrices differ from the backend's)
            handle_event(i, sd, x, stuck, vstar, q, act, lb, ub, P, u, v, a, up, Fe, Fh, Fp, Ff, Ffm, Fcap)
    return -1
