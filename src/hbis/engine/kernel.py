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
Stiffening springs (elastic, no unknown of the QP) act as a load: their force at the
displacement extrapolated to the middle of the step, u + h v/2, in the predictor, and at
the end of the step in the acceleration (docs/engine.md, Stiffening springs).

:func:`advance` runs the steps — predictor, box solve (native, or a chain of Python
backends through one object-mode call), corrector and the test for a friction event —
in one loop body; :func:`run` drives it and splits the steps that contain a friction
event (:func:`split_step`, whose sub-steps are again :func:`advance`).  The step sizes
(DOFs, rubber and friction groups) reach the compiler as the lengths of the tuples of
``dims`` (:func:`sizes`), so each topology gets a loop with fixed trip counts (compiled
once per topology, cached on disk).  Every call of a compiled function that receives
arrays increments and decrements their reference counts (atomic operations), so the
loop body calls only leaf functions compiled without reference counting (``_nrt=False``:
they allocate nothing), the pattern solve among them; what that saves is measured in
docs/engine.md (Speed).
"""

from __future__ import annotations

import contextlib
import threading
from typing import NamedTuple

import numba as nb
import numpy as np

from hbis.model.devices import friction_coefficient, stiffening_force

#: Backend sessions of the simulation running in this thread, and the arrays
#: (x, q, lb, ub) the compiled loop shares with them (see :func:`run`).
_ACTIVE = threading.local()


@contextlib.contextmanager
def bind_sessions(sessions, io):
    """Within the ``with`` block, :func:`run` in this thread calls ``sessions`` (the
    backend sessions of the chain, in the order of its ``tols``) and shares with them
    ``io`` = (x, q, lb, ub), the arrays it is given as ``io``; the previous binding
    is restored on exit (a session may itself run a simulation)."""
    previous = (getattr(_ACTIVE, "sessions", []), getattr(_ACTIVE, "io", ()))
    _ACTIVE.sessions, _ACTIVE.io = sessions, io
    try:
        yield
    finally:
        _ACTIVE.sessions, _ACTIVE.io = previous


def _solve_callback(b: int) -> int:
    """Solve the step's QP (linear term ``q``, box ``lb``, ``ub``) with backend ``b`` of
    the active chain, warm-started from ``x``; write the answer into ``x``.  Returns 1 if
    the backend reports success, 0 otherwise (called from :func:`advance` in object mode;
    only the backend's index crosses: boxing the arrays there would cost microseconds per
    step).  Sessions must not modify ``q`` or ``x``."""
    x, q, lb, ub = _ACTIVE.io
    xb, ok = _ACTIVE.sessions[b].solve(q, x, lb, ub)
    if ok:
        x[:] = xb  # a non-finite answer fails the KKT check that follows
    return int(ok)


@nb.njit(cache=True)
def _backend_solve(b):
    """:func:`_solve_callback` from compiled code.  Its own function: an object-mode
    block is called through its pickled enclosing function, which costs in
    proportion to the globals that function refers to, and this one refers to few
    (the cost in both places: docs/engine.md, Speed)."""
    with nb.objmode(status="int64"):
        status = _solve_callback(b)
    return status


#: A backend's friction unknown closer than this to ±1 (fraction of capacity)
#: counts as sliding; farther inside the box, as stuck.
ACTIVE_TOL = 1e-6

#: Feasibility and sign tolerance of the native box solver, relative to the
#: normalised bounds (±1) and to the size of the linear term.  It only absorbs
#: round-off: the answer is the exact KKT point of the active set it reports.
NATIVE_TOL = 1e-13

#: An event's location is accepted when the slip rate at the end of the first
#: sub-step (under the sliding force) is within this fraction of its value at the
#: start of the step, or when θ is bracketed to :data:`EVENT_THETA_TOL`.
EVENT_TOL = 1e-7
EVENT_THETA_TOL = 1e-6

#: Leaf functions: no allocation, no reference counting (see the module docstring).
_LEAF = dict(cache=True, error_model="numpy", _nrt=False)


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
    hold: np.ndarray  # (F,) breakaway (static) capacity of each group, kN
    slide: np.ndarray  # (F,) sliding capacity of a Coulomb group, kN; NaN if it depends on the speed
    springs: np.ndarray  # (S, 4) stiffening springs: DOF, count·k (kN/m), u_s (m), exponent


def sizes(n: int, R: int, F: int) -> tuple:
    """The ``dims`` argument of the loops: tuples whose lengths are the number of
    DOFs, rubber groups and friction groups (numba compiles one loop per topology)."""
    return ((0,) * n, (0,) * R, (0,) * F)


@nb.njit(cache=True, error_model="numpy")
def _with_h(sd, h):
    """``sd`` with the time step field set to ``h`` (the arrays are shared)."""
    return StepData(h, sd.minv, sd.C, sd.K, sd.SAv, sd.SAu, sd.SBr, sd.Sinv, sd.SG, sd.G, sd.Br, sd.Bf, sd.ke,
                    sd.kh, sd.alpha, sd.U, sd.scale, sd.Dn, sd.Dinv, sd.fdof, sd.laws, sd.hold, sd.slide, sd.springs)


@nb.njit(cache=True, error_model="numpy")
def build_step_data(m, C, K, Br, ke, kh, Fy, Bf, Ff0, laws, fdof, springs, h):
    """The :class:`StepData` of a model at time step ``h`` (see the module docstring).

    Parameters: diagonal masses ``m`` (n,), ``C``, ``K`` (n, n), rubber map ``Br``
    (n, R) with ``ke``, ``kh``, ``Fy`` (R,), friction map ``Bf`` (n, F) with
    ``Ff0`` (F,) (largest capacities), member friction ``laws`` (K, 6) (see
    :class:`hbis.model.FrictionGroups`), the DOF of each friction group
    ``fdof`` (F,) and the stiffening ``springs`` (S, 4) (see
    :class:`hbis.model.Assembly`).  If D is not positive definite, ``Dinv`` is left
    zero (callers check D).
    """
    n = m.size
    R = ke.size
    F = Ff0.size
    alpha = ke / (ke + kh)
    G = np.empty((n, R + F))
    G[:, :R] = Br * (0.5 * alpha)
    G[:, R:] = Bf
    U = np.concatenate((Fy, Ff0))
    hold = np.zeros(F)
    slide = np.zeros(F)
    for k in range(laws.shape[0]):
        j = int(laws[k, 0])
        hold[j] += laws[k, 1] * laws[k, 5]
        slide[j] += laws[k, 1] * laws[k, 3] if laws[k, 2] == laws[k, 3] else np.nan
    sd = StepData(0.0, 1.0 / m, np.ascontiguousarray(C), np.ascontiguousarray(K), np.empty((n, n)),
                  np.empty((n, n)), np.empty((n, R)), np.empty((n, n)), np.empty((n, R + F)), G,
                  np.ascontiguousarray(Br), np.ascontiguousarray(Bf), ke.copy(), kh.copy(), alpha, U,
                  np.where(U > 0, U, 1.0), np.empty((R + F, R + F)), np.empty((2 ** (R + F), R + F, R + F)),
                  fdof.copy(), laws.copy(), hold, slide, springs.copy())
    return fill_step(sd, h)


@nb.njit(cache=True, error_model="numpy")
def fill_step(sd, h):
    """The :class:`StepData` of the same model at time step ``h``, written into the
    h-dependent arrays of ``sd`` (S⁻¹ and its products, D, its block inverses,
    zero if D is not positive definite); only the m×m factor of that check is
    allocated.  Returns ``sd`` with its ``h`` field set."""
    n = sd.minv.size
    R = sd.ke.size
    m = sd.U.size
    S, Au = sd.Sinv, sd.SAv  # S is inverted in place; SAv holds −(K + K_r/2) until S⁻¹ is known
    for r in range(n):
        for c in range(n):
            kr = 0.0  # K_r = B_e diag(k1) B_eᵀ, k1 = k_e k_h/(k_e + k_h)
            for g in range(R):
                kr += sd.Br[r, g] * (sd.ke[g] * sd.kh[g] / (sd.ke[g] + sd.kh[g])) * sd.Br[c, g]
            S[r, c] = 0.5 * sd.C[r, c] + 0.25 * h * (sd.K[r, c] + kr)
            Au[r, c] = -(sd.K[r, c] + 0.5 * kr)
        S[r, r] += 1.0 / (sd.minv[r] * h)
    _invert_in_place(S, -1)
    Sinv = S
    for r in range(n):
        for c in range(n):
            acc = 0.0
            for k in range(n):
                acc += Sinv[r, k] * Au[k, c]
            sd.SAu[r, c] = acc
        for c in range(R):
            acc = 0.0
            for k in range(n):
                acc += Sinv[r, k] * sd.Br[k, c]
            sd.SBr[r, c] = acc
        for c in range(m):
            acc = 0.0
            for k in range(n):
                acc += Sinv[r, k] * sd.G[k, c]
            sd.SG[r, c] = acc
    # S⁻¹ (M/h − C/2 − h(K + K_r)/4) = S⁻¹ (2M/h − S) = 2 S⁻¹ M/h − I
    for r in range(n):
        for c in range(n):
            sd.SAv[r, c] = 2.0 * Sinv[r, c] / (sd.minv[c] * h) - (1.0 if r == c else 0.0)
    Dn = sd.Dn
    for r in range(m):
        for c in range(m):
            acc = 0.0
            for k in range(n):
                acc += sd.G[k, r] * sd.SG[k, c]
            Dn[r, c] = acc
        if r < R:
            Dn[r, r] += 1.0 / (h * (sd.ke[r] + sd.kh[r]))
    for r in range(m):
        for c in range(r + 1):
            Dn[r, c] = Dn[c, r] = 0.5 * (Dn[r, c] + Dn[c, r]) * sd.scale[r] * sd.scale[c]
    if is_positive_definite(Dn):
        free_set_inverses(Dn, sd.Dinv)
    else:
        sd.Dinv[:] = 0.0
    return _with_h(sd, h)


@nb.njit(**_LEAF)
def _invert_in_place(A, mask):
    """Invert in place the symmetric positive definite block of A on the indices
    set in the bit ``mask`` (all of A if ``mask < 0``): Gauss–Jordan elimination,
    which needs no pivoting on a positive definite matrix."""
    n = A.shape[0]
    for k in range(n):
        if mask >= 0 and not (mask >> k & 1):
            continue
        p = 1.0 / A[k, k]
        A[k, k] = 1.0
        for c in range(n):
            A[k, c] *= p
        for r in range(n):
            if r == k or (mask >= 0 and not (mask >> r & 1)):
                continue
            f = A[r, k]
            A[r, k] = 0.0
            for c in range(n):
                A[r, c] -= f * A[k, c]


@nb.njit(cache=True, error_model="numpy")
def free_set_inverses(D, Dinv):
    """Write into ``Dinv`` (2^m, m, m) the inverses of every principal block of D:
    ``Dinv[mask]`` holds the inverse of D restricted to the indices set in the bit
    mask (other entries 0).

    D is constant over a simulation, so the 2^m reduced systems of the
    active-set search are factorised once instead of at every step.
    """
    m = D.shape[0]
    Dinv[0] = 0.0
    for mask in range(1, 2**m):
        B = Dinv[mask]
        for r in range(m):
            for c in range(m):
                B[r, c] = D[r, c] if (mask >> r & 1) and (mask >> c & 1) else 0.0
        _invert_in_place(B, mask)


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


#: The slider friction law of the model layer, compiled for the loop.
_mu = nb.njit(**_LEAF)(friction_coefficient)
#: The stiffening spring law of the model layer, compiled for the loop.
_stiff = nb.njit(**_LEAF)(stiffening_force)


@nb.njit(**_LEAF)
def spring_force(springs, s, x):
    """Force of stiffening spring ``s`` (a row of ``springs``) at displacement ``x`` of its DOF
    [m], kN."""
    return _stiff(x, springs[s, 1], springs[s, 2], springs[s, 3])


@nb.njit(**_LEAF)
def capacity(hold, slide, laws, j, speed):
    """Friction capacity of group j at slip speed ``speed`` (m/s), kN; at zero
    speed the breakaway (static) capacity (``hold``, ``slide``, ``laws`` of a
    :class:`StepData`)."""
    if speed == 0.0:
        return hold[j]
    if slide[j] == slide[j]:  # Coulomb group
        return slide[j]
    cap = 0.0
    for k in range(laws.shape[0]):
        if int(laws[k, 0]) == j:
            cap += laws[k, 1] * _mu(speed, laws[k, 2], laws[k, 3], laws[k, 4])
    return cap


@nb.njit(**_LEAF)
def _solve_pattern(mt, D, Dinv, q, act, x, lo, hi, b, idx):
    """Solve the box QP lo ≤ x ≤ hi with the bounds of ``act`` (−1 lower,
    +1 upper, 0 free) imposed as equalities; return the largest KKT violation
    (0 when the pattern is optimal).  A variable with lo = hi is fixed whatever
    ``act`` says.  ``mt``: a tuple whose length is the number m of unknowns
    (a compile-time constant); ``Dinv`` from :func:`free_set_inverses`; ``b``,
    ``idx`` are work arrays of size m.
    """
    m = len(mt)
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
def solve_box_native(mt, D, q, act, x, lo, hi):
    """Exact solution of min ½xᵀDx + qᵀx subject to lo ≤ x ≤ hi (D positive definite).

    Active-set search: the previous step's pattern ``act`` first, then all 3^m
    patterns.  The strictly convex QP has
    one KKT point; the pattern that satisfies the KKT conditions to round-off
    gives it exactly (a Cholesky solve, no iteration tolerance).  ``act`` and
    ``x`` are updated in place; returns the KKT violation of the answer (at most
    :data:`NATIVE_TOL` when the KKT conditions hold).  ``mt`` as in :func:`_solve_pattern`.
    """
    m = q.size
    Dinv = np.empty((2**m, m, m))
    free_set_inverses(D, Dinv)
    b, idx = np.empty(m), np.empty(m, dtype=np.int64)
    v0 = _solve_pattern(mt, D, Dinv, q, act, x, lo, hi, b, idx)
    if v0 > NATIVE_TOL:
        v0 = _search_patterns(mt, D, Dinv, q, act, x, lo, hi, b, idx, np.empty(m, dtype=np.int64),
                              np.empty(m, dtype=np.int64), v0)
    return v0


@nb.njit(cache=True, error_model="numpy")
def _search_patterns(mt, D, Dinv, q, act, x, lo, hi, b, idx, trial, best, v0):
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
        vv = _solve_pattern(mt, D, Dinv, q, trial, x, lo, hi, b, idx)
        if vv <= NATIVE_TOL:
            act[:] = trial
            return vv
        if vv < best_v:
            best_v = vv
            best[:] = trial
    act[:] = best
    return _solve_pattern(mt, D, Dinv, q, act, x, lo, hi, b, idx)


@nb.njit(**_LEAF)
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


@nb.njit(cache=True, error_model="numpy")
def work_arrays(sd, n, act, io):
    """Work arrays of a time loop: x (initial guess from ``act``), q, the box
    lb, ub (±1, or 0 where the capacity is 0; the friction rows are set each
    step) — the arrays ``io`` if they have the size m, else new ones —, v*,
    stick flags and the native solver's work arrays."""
    m = sd.U.size
    x, q, lb, ub = io if io[0].size == m else (np.zeros(m), np.zeros(m), np.zeros(m), np.zeros(m))
    for k in range(m):
        x[k] = act[k]
        ub[k] = 1.0 if sd.U[k] > 0 else 0.0
        lb[k] = -ub[k]
    return (x, q, lb, ub, np.zeros(n), np.zeros(sd.fdof.size, dtype=np.bool_),
            np.empty(m), np.empty(m, dtype=np.int64), np.empty(m, dtype=np.int64), np.empty(m, dtype=np.int64))


@nb.njit(cache=True, error_model="numpy")
def advance(dims, sd, P, st, w, act, kkt, i0, i1, fix, tols, used):
    """Steps i0 ≤ i < i1 (step i goes from row i to row i+1 of the arrays).

    Each step: the free velocity v* and the QP's linear term (predictor), the
    friction box (± the capacity at the slip speed at the start of the step), the
    box QP — native, or with ``tols.size > 0`` the backends of the active chain
    in order until one answers within its KKT tolerance ``tols[b]`` (``used[b]``
    counts its steps) — and the end of the step (Table 4.2): v₁ = v* − S⁻¹GF̂ (a
    stuck group's slip rate exactly zero), u₁ by the trapezoidal rule, the rubber
    state, the friction force and acceleration at t₁.

    Parameters
    ----------
    dims : tuple
        :func:`sizes` of the model.
    sd : StepData
    P : ndarray (nt, n)
        External forces.
    st : tuple
        State and output arrays (u, v, a, u_p, F_e, F_h, F_p, F_f, F̄_f, F_cap),
        one row per sample; row i0 holds the state the steps start from.
    w : tuple
        :func:`work_arrays`; ``act`` is the active pattern (int64, m), ``kkt[i+1]``
        receives the KKT violation of step i.
    fix : tuple (int, float)
        (j, s): friction group j held at s times its sliding capacity (the
        slip-rate function of :func:`split_step`); j = −1 for none.

    Returns
    -------
    int
        The first step whose end shows a friction event (a sign change or start
        of a slip rate, or a stuck end whose holding force exceeds the breakaway
        capacity; row i+1 holds the step with its single friction force), i1 if
        none, or −1 − i if no backend solved step i.
    """
    n = len(dims[0])
    R = len(dims[1])
    F = len(dims[2])
    m = R + F
    mt = dims[1] + dims[2]
    h = sd.h
    minv, C, K, SAv, SAu, SBr, Sinv, SG, G = sd.minv, sd.C, sd.K, sd.SAv, sd.SAu, sd.SBr, sd.Sinv, sd.SG, sd.G
    Br, ke, kh, alpha, U, scale, Dn, Dinv = sd.Br, sd.ke, sd.kh, sd.alpha, sd.U, sd.scale, sd.Dn, sd.Dinv
    fdof, laws, hold, slide, springs = sd.fdof, sd.laws, sd.hold, sd.slide, sd.springs
    u, v, a, up, Fe, Fh, Fp, Ff, Ffm, Fcap = st
    x, q, lb, ub, vstar, stuck, b, idx, trial, best = w
    jfix, sfix = fix
    for i in range(i0, i1):
        # predictor: v* (F̂ = 0) and q = −scale · ν̃
        for k in range(n):
            acc = 0.0
            for c in range(n):
                acc += SAv[k, c] * v[i, c] + SAu[k, c] * u[i, c] + Sinv[k, c] * 0.5 * (P[i, c] + P[i + 1, c])
            for r in range(R):
                acc -= SBr[k, r] * 0.5 * Fe[i, r]
            vstar[k] = acc
        for s in range(springs.shape[0]):  # a load at the displacement extrapolated to mid-step
            d = int(springs[s, 0])
            fs = spring_force(springs, s, u[i, d] + 0.5 * h * v[i, d])
            for k in range(n):
                vstar[k] -= Sinv[k, d] * fs
        for j in range(m):
            acc = 0.0
            for k in range(n):
                acc += G[k, j] * vstar[k]
            q[j] = acc
        for r in range(R):
            bu = 0.0
            bv = 0.0
            for k in range(n):
                bu += Br[k, r] * u[i, k]
                bv += Br[k, r] * v[i, k]
            q[r] += alpha[r] * bu / h - up[i, r] / h + 0.5 * alpha[r] * bv
        for k in range(m):
            q[k] = -scale[k] * q[k]
        for j in range(F):
            cap = capacity(hold, slide, laws, j, abs(v[i, fdof[j]])) / scale[R + j] if U[R + j] > 0 else 0.0
            ub[R + j] = cap
            lb[R + j] = sfix * cap if j == jfix else -cap
            if j == jfix:
                ub[R + j] = lb[R + j]
        # the box QP
        if tols.size == 0:
            viol = _solve_pattern(mt, Dn, Dinv, q, act, x, lb, ub, b, idx)
            if viol > NATIVE_TOL:
                viol = _search_patterns(mt, Dn, Dinv, q, act, x, lb, ub, b, idx, trial, best, viol)
            kkt[i + 1] = viol
            if jfix >= 0:
                act[R + jfix] = 1 if sfix > 0 else -1
            for j in range(F):
                stuck[j] = act[R + j] == 0
        else:
            solved = False
            for kb in range(tols.size):
                if _backend_solve(kb) == 1:
                    res = kkt_residual(Dn, q, x, ub)
                    if res <= tols[kb]:
                        kkt[i + 1] = res
                        used[kb] += 1
                        solved = True
                        break
            if not solved:
                return -1 - i
            for k in range(m):
                x[k] = min(max(x[k], -ub[k]), ub[k])
            for j in range(F):
                stuck[j] = abs(x[R + j]) < ub[R + j] * (1.0 - ACTIVE_TOL)
                act[R + j] = 0 if stuck[j] else (1 if x[R + j] > 0 else -1)
        # corrector (Table 4.2)
        for k in range(n):
            acc = vstar[k]
            for j in range(m):
                acc -= SG[k, j] * scale[j] * x[j]
            v[i + 1, k] = acc
        for j in range(F):
            if stuck[j]:
                # stick: the flow rule makes the slip rate zero; remove round-off
                v[i + 1, fdof[j]] = 0.0
        for k in range(n):
            u[i + 1, k] = u[i, k] + 0.5 * h * (v[i, k] + v[i + 1, k])
        for r in range(R):
            bu1 = 0.0
            for k in range(n):
                bu1 += Br[k, r] * u[i + 1, k]
            Fpr = scale[r] * x[r]
            up[i + 1, r] = (ke[r] * bu1 - Fpr) / (ke[r] + kh[r])
            Fe[i + 1, r] = ke[r] * (bu1 - up[i + 1, r])
            Fh[i + 1, r] = kh[r] * up[i + 1, r]
            Fp[i + 1, r] = Fpr
        # forces other than friction, for the end-of-step friction and acceleration
        for k in range(n):
            acc = P[i + 1, k]
            for c in range(n):
                acc -= C[k, c] * v[i + 1, c] + K[k, c] * u[i + 1, c]
            for r in range(R):
                acc -= Br[k, r] * Fe[i + 1, r]
            a[i + 1, k] = acc
        for s in range(springs.shape[0]):
            d = int(springs[s, 0])
            a[i + 1, d] -= spring_force(springs, s, u[i + 1, d])
        for j in range(F):
            d = fdof[j]
            r_d = a[i + 1, d]
            Ffm[i + 1, j] = scale[R + j] * x[R + j]
            Fcap[i + 1, j] = scale[R + j] * abs(ub[R + j])  # abs: a held force has lb = ub = ±capacity
            if stuck[j] and abs(r_d) <= hold[j]:
                # the DOF stays at rest while |required friction| <= breakaway capacity
                Ff[i + 1, j] = r_d
            elif stuck[j]:
                Ff[i + 1, j] = hold[j] if r_d > 0 else -hold[j]
            elif v[i + 1, d] != 0.0:
                f1 = capacity(hold, slide, laws, j, abs(v[i + 1, d]))
                Ff[i + 1, j] = f1 if v[i + 1, d] > 0 else -f1
            else:
                Ff[i + 1, j] = Ffm[i + 1, j]
            a[i + 1, d] -= Ff[i + 1, j]
        for k in range(n):
            a[i + 1, k] *= minv[k]
        # friction event in the step
        ev = False
        for j in range(F):
            d = fdof[j]
            if U[R + j] == 0.0:
                continue
            if stuck[j]:
                ev = ev or a[i + 1, d] != 0.0
            else:
                ev = ev or v[i, d] * v[i + 1, d] < 0.0 or (v[i, d] == 0.0 and v[i + 1, d] != 0.0)
        if ev and jfix < 0:
            return i
    return i1


@nb.njit(cache=True, error_model="numpy")
def event_fraction(dims, i, sd, w, act, st):
    """Fraction θ of step i at which a friction group changes state, or −1.

    Read after :func:`advance` has written row i+1 with the step's single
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
    group : int
        The friction group whose slip rate vanishes at θ (reversal or stop; −1 for
        a breakaway): :func:`split_step` refines θ on it.
    """
    x, q, lb, ub, vstar, stuck, b, idx, trial, best = w
    v, a, Ff = st[1], st[2], st[7]
    R = sd.ke.size
    F = sd.fdof.size
    m = R + F
    theta = 2.0
    zero_group = -1
    for j in range(F):
        d = sd.fdof[j]
        if sd.U[R + j] == 0.0:
            continue
        v0 = v[i, d]
        v1 = v[i + 1, d]
        hold = sd.hold[j]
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
                pattern = act.copy()
                pattern[R + j] = 0
                xs = x.copy()
                _solve_pattern(dims[1] + dims[2], sd.Dn, sd.Dinv, q, pattern, xs, lo, hi, b, idx)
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
            zero_group = j if zero else -1
    return (theta, zero_group) if theta < 1.0 else (-1.0, -1)


@nb.njit(cache=True, error_model="numpy")
def substep_buffers(sd, n):
    """Arrays of the event sub-steps, allocated once per run: a :class:`StepData`
    with h-dependent arrays of its own and the h they were last filled for,
    two-row load and state arrays, a KKT record, the pattern at the start of the
    split step, the friction work of the sub-steps, and an empty backend chain
    (sub-steps are solved natively)."""
    R = sd.ke.size
    F = sd.fdof.size
    m = R + F
    sub = StepData(sd.h, sd.minv, sd.C, sd.K, np.empty((n, n)), np.empty((n, n)), np.empty((n, R)),
                   np.empty((n, n)), np.empty((n, m)), sd.G, sd.Br, sd.Bf, sd.ke, sd.kh, sd.alpha, sd.U, sd.scale,
                   np.empty((m, m)), np.empty((2**m, m, m)), sd.fdof, sd.laws, sd.hold, sd.slide, sd.springs)
    st = (np.empty((2, n)), np.empty((2, n)), np.empty((2, n)), np.empty((2, R)), np.empty((2, R)),
          np.empty((2, R)), np.empty((2, R)), np.empty((2, F)), np.empty((2, F)), np.empty((2, F)))
    return (sub, np.zeros(1), np.empty((2, n)), st, np.zeros(2), np.empty(m, dtype=np.int64), np.zeros(F),
            np.zeros(0), np.zeros(0, dtype=np.int64))


@nb.njit(cache=True, error_model="numpy")
def split_step(dims, i, sd, theta, group, P, st, w, act, buf):
    """Redo step i as two native sub-steps of θh and (1 − θ)h, so that the
    friction event falls on a step boundary; write row i+1 of ``st``.

    Each sub-step is the ordinary step (:func:`advance`) with the matrices of its
    own length (:func:`fill_step` into the arrays of ``buf``,
    :func:`substep_buffers`).  When the event is a zero of the slip rate of
    friction group ``group`` (a reversal or a stop), θ is located on the slip rate
    at the end of a first sub-step of θh with the group's force held at its
    sliding value (the sign of the slip at the start of the step), relative to the
    slip rate at the start: smooth in θ, 1 at θ = 0, and changing sign at the
    event whether the slider then reverses or sticks.  It is evaluated at θ = 1
    (no new matrices), then refined by the secant method safeguarded by the
    bracket (bisection where the secant leaves it; the function is nearly linear in
    θ, so the secant converges superlinearly from the first false-position point),
    accepted within :data:`EVENT_TOL` or when bracketed to :data:`EVENT_THETA_TOL`; a final probe
    that ends still sliding is the first sub-step itself (the free QP has the same
    answer).  Without a sign change over the step the linear estimate ``theta``
    stays.  Row i+1 then holds the state at the end of the second sub-step;
    ``Fcap`` of the step is the slip-weighted mean of the two (the friction
    dissipation of the step is Fcap·|Δu| as for any step).
    """
    sub, hsub, Pt, st2, kkt2, act0, work, notols, noused = buf
    fdof = sd.fdof
    u, Fcap = st[0], st[9]
    for k in range(act.size):
        act0[k] = act[k]
    work[:] = 0.0  # Fcap·|Δu| of the sub-steps
    theta = min(max(theta, 1e-3), 1.0 - 1e-3)
    probing = group >= 0
    d = fdof[group] if probing else 0
    v0 = st[1][i, d]
    s0 = 1.0 if v0 > 0 else -1.0
    lo, hi, prev, f_prev, probes = 0.0, 1.0, 0.0, 1.0, 0  # bracket of the zero; the previous probe (θ = 0)
    # typed int64, not as literals, so that every caller shares one compiled advance
    row0, row1, nofix = np.int64(0), np.int64(1), (np.int64(-1), 0.0)
    f0, f1 = 0.0, (1.0 if probing else theta)
    for _ in range(64):
        # the part of step i from fraction f0 to f1, into row 1 of st2
        hk = (f1 - f0) * sd.h
        if f1 - f0 == 1.0:
            sdk = sd
        elif hsub[0] == hk:
            sdk = _with_h(sub, hk)
        else:
            sdk = fill_step(sub, hk)
            hsub[0] = hk
        for s in range(len(st)):
            src, dst = st[s], st2[s]
            for k in range(dst.shape[1]):
                dst[0, k] = src[i, k] if f0 == 0.0 else dst[1, k]
        if f0 == 0.0:
            for k in range(act.size):
                act[k] = act0[k]
        for k in range(Pt.shape[1]):
            Pt[0, k] = P[i, k] + f0 * (P[i + 1, k] - P[i, k])
            Pt[1, k] = P[i, k] + f1 * (P[i + 1, k] - P[i, k])
        advance(dims, sdk, Pt, st2, w, act, kkt2, row0, row1, (group, s0) if probing else nofix, notols, noused)
        if probing:
            f = s0 * st2[1][1, d] / abs(v0)
            probes += 1
            if f > 0.0:
                lo = f1
            else:
                hi = f1
            if probes == 1 and f >= 0.0:  # no zero under the sliding force: the linear estimate stays
                probing = False
                f1 = theta
                continue
            if probes == 1 or (abs(f) > EVENT_TOL and hi - lo > EVENT_THETA_TOL and probes < 50):
                # secant through the last two probes; bisection if it leaves the bracket
                trial = f1 - f * (f1 - prev) / (f - f_prev) if f != f_prev else -1.0
                prev, f_prev = f1, f
                f1 = trial if lo < trial < hi else 0.5 * (lo + hi)
                continue
            probing = False
            theta = min(max(f1, 1e-6), 1.0 - 1e-6)
            if f <= 0.0 or theta != f1:  # the first sub-step is not this probe
                f1 = theta
                continue
        for j in range(fdof.size):
            work[j] += st2[9][1, j] * abs(st2[0][1, fdof[j]] - st2[0][0, fdof[j]])
        if f1 == 1.0:
            break
        f0, f1 = f1, 1.0
    for s in range(len(st)):
        src, dst = st2[s], st[s]
        for k in range(dst.shape[1]):
            dst[i + 1, k] = src[1, k]
    for j in range(fdof.size):
        du = abs(u[i + 1, fdof[j]] - u[i, fdof[j]])
        Fcap[i + 1, j] = work[j] / du if du > 0 else st2[9][1, j]


@nb.njit(cache=True, error_model="numpy")
def run(dims, sd, P, u, v, a, up, Fe, Fh, Fp, Ff, Ffm, Fcap, act, kkt, tols, used, io):
    """The whole time loop (compiled): :func:`advance` until a friction event,
    the event's step split (:func:`event_fraction`, :func:`split_step`), and on.

    Row 0 of every array holds the initial state; ``act`` the initial active
    pattern (int64, length m).  ``kkt[i+1]`` receives the KKT violation of step i.
    ``tols`` empty: the native solver; else the KKT tolerances of the active
    backend chain (``used`` counts the steps each solved; event sub-steps are
    native), whose sessions read and write the arrays ``io`` = (x, q, lb, ub),
    each of length m, allocated in Python and bound with the sessions by
    :func:`bind_sessions`
    (empty arrays for the native solver).

    Returns
    -------
    int
        −1 when every step was solved, else the index of the step that failed.
    """
    st = (u, v, a, up, Fe, Fh, Fp, Ff, Ffm, Fcap)
    w = work_arrays(sd, u.shape[1], act, io)
    buf = substep_buffers(sd, u.shape[1])
    last = P.shape[0] - 1
    i = np.int64(0)  # not a literal (see split_step)
    while i < last:
        i = advance(dims, sd, P, st, w, act, kkt, i, last, (np.int64(-1), 0.0), tols, used)
        if i < 0:
            return -1 - i
        if i < last:
            theta, group = event_fraction(dims, i, sd, w, act, st)
            if theta > 0.0:
                split_step(dims, i, sd, theta, group, P, st, w, act, buf)
            i += 1
    return -1
