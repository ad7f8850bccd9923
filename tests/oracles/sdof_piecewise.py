"""Exact piecewise closed-form response of the rigid-superstructure SDOF (Eq 3.3): a test oracle.

The equation of motion of the rigid block on the hybrid isolation system (thesis Eq 3.3,
Sec 3.4) is

.. math::  m \\ddot u + c \\dot u + F_e(u) + F_f = p(t)

* :math:`F_e` is the lumped bilinear rubber of Sec 4.2.2: a spring :math:`k_e = k_0` in series
  with a spring :math:`k_h = k_0 k_1 / (k_0 - k_1)` parallel to a plastic slider of strength
  :math:`F_y = Q k_0 / (k_0 - k_1)`. With :math:`u_p` the slip of that slider,
  :math:`F_e = k_e (u - u_p)`, :math:`F_h = k_h u_p`, :math:`F_p = F_e - F_h` (Eq 4.9) and
  :math:`|F_p| \\le F_y` (Eq 4.13a). Elastic: :math:`\\dot u_p = 0`, slope :math:`k_0`.
  Yielding in direction :math:`r = \\pm 1` (:math:`F_p = r F_y`, :math:`r \\dot u > 0`):
  :math:`u_p = (k_e u - r F_y)/(k_e + k_h)`, hence :math:`F_e = k_1 u + r Q`, the two fixed
  bounding lines of kinematic hardening, and the slider dissipates
  :math:`F_y |\\Delta u_p| = Q |\\Delta u|`.
* :math:`F_f` is Coulomb friction (Eqs 4.13b, 3.5): :math:`F_f = s F_{f0}` while sliding with
  :math:`\\operatorname{sign} \\dot u = s`; while stuck (:math:`\\dot u = 0`) it takes the value
  :math:`p - F_e` that holds the block, admissible while :math:`|p - F_e| \\le F_{f0}`.
* :math:`c` is a linear viscous damper in kN·s/m (:func:`damping_coefficient` converts a ratio).
* :math:`p(t)` is piecewise linear in time (:class:`PiecewiseLinearLoad`): zero, the release of a
  push load (:func:`release_load`) or :math:`-m \\ddot u_g` of a sampled ground acceleration
  (:func:`ground_acceleration_load`).

In one phase (friction mode :math:`s \\in \\{-1, 0, 1\\}`, rubber mode :math:`r \\in \\{0, s\\}`)
and one linear piece of the load the motion obeys :math:`m \\ddot u + c \\dot u + k u = q_0 + q_1 \\tau`
with constant :math:`k` (:math:`k_0` elastic, :math:`k_1` yielding), solved in closed form
(underdamped, critically damped, overdamped, and :math:`k = 0` when :math:`k_1 = 0`); stuck, the
displacement is constant. Events are found on the closed form: candidate intervals are bracketed by
sampling at 1/20 of the shortest natural time scale (about 125 samples per period) with a tangency
check at sampled local minima, then refined by ``brentq`` to about 1e-15 s. Event kinds:

``reversal``  :math:`\\dot u = 0` and :math:`|p - F_e| > F_{f0}`: the motion reverses without rest
              (a yielding rubber unloads);
``stick``     :math:`\\dot u = 0` and :math:`|p - F_e| \\le F_{f0}`: the block stops (truth.json
              calls this ``v0`` with ``friction_mode`` 0);
``v0``        :math:`\\dot u = 0` touched tangentially, the motion goes on in the same direction;
``slip+``/``slip-``    breakaway from rest when :math:`|p - F_e|` reaches :math:`F_{f0}` (analytic);
``yield+``/``yield-``  :math:`|F_p|` reaches :math:`F_y` while elastic and moving.

Every event records the friction and rubber modes that hold after it. Forcing breakpoints split
pieces but are not events. At rest exactly on the friction bound the right-hand slope of the load
decides: the block slides only if the load pushes outwards (so a push held at ``F_e + F_f0`` and
then released stays stuck until ``2 F_f0`` of it are gone).

Ready cases for the engine tests (:class:`RigidCase`):

* :func:`augusta_rigid_case`: test 9 released on a rigid superstructure; slip- at 3.548 ms,
  yield- 0.4925 s, reversal 1.0668 s, reversal 1.9033 s, stick 2.7397 s at u = 15.78 mm. After the
  ramp p = 0, so in the rigid model a stick is final and the earlier reversals are direct; the
  stick phase at every reversal in truth.json comes from the flexible superstructure.
* :func:`low_friction_case`: the same with μ = 0.1 %: six direct reversals in 6 s, no rest.
* :func:`stick_slip_case`: a slow triangular push with 10 % damping; every reversal passes
  through a stick phase (5 in 20 s) and the rubber yields in each half cycle.

The module imports nothing from :mod:`hbis.engine`; units are kN, m, s, t.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import brentq

from hbis.errors import ModelError, SolverError

__all__ = [
    "Event",
    "Piece",
    "PiecewiseLinearLoad",
    "RigidCase",
    "SdofSolution",
    "SdofState",
    "SdofSystem",
    "augusta_rigid_case",
    "damping_coefficient",
    "evaluate",
    "ground_acceleration_load",
    "low_friction_case",
    "monotonic_plastic_slip",
    "push_release_case",
    "release_load",
    "simulate",
    "stick_slip_case",
]

#: Samples per shortest natural time scale when bracketing event roots (~125 per period).
_SAMPLES_PER_SCALE = 20.0
#: Fewest samples of one piece when bracketing event roots.
_MIN_SAMPLES = 8
#: Relative tolerance of a force equality (yield surface, friction bound) at a phase start.
_FORCE_RTOL = 1e-10
#: Gap below which an event time is snapped onto the next forcing breakpoint, s (relative to
#: max(1, |t|)); a breakaway that close to a breakpoint is decided by the next load slope, since
#: the load excess it acts on moves the block by a negligible ~ṗ δ³ / m.
_SNAP_S = 1e-14
_SNAP_SLIP_S = 1e-9
#: Most pieces and events before the oracle gives up (chattering guard).
_MAX_STEPS = 5_000_000
_BRENT_RTOL = 4.0 * np.finfo(float).eps
_BRENT_XTOL = 1e-15


def _finite(owner: str, name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ModelError(f"{owner}.{name} must be a real number, got {value!r}")
    if not math.isfinite(value):
        raise ModelError(f"{owner}.{name} must be finite, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class SdofSystem:
    """Lumped rigid-block hybrid isolation system of Eq 3.3.

    Parameters
    ----------
    m : float
        Mass of the rigid block, t (> 0).
    k0 : float
        Initial (elastic) stiffness of all rubber bearings together, kN/m (> 0).
    k1 : float
        Post-yield stiffness of all rubber bearings together, kN/m (0 ≤ k1 < k0).
    Q : float
        Characteristic strength of all rubber bearings together (intercept of the yield branch
        ``F_e = k1 u ± Q``), kN (≥ 0).
    F_f0 : float
        Sliding friction force ``μ N`` of all sliders together, kN (≥ 0).
    c : float
        Linear viscous damping coefficient, kN·s/m (≥ 0); see :func:`damping_coefficient`.
    """

    m: float
    k0: float
    k1: float
    Q: float
    F_f0: float
    c: float = 0.0

    def __post_init__(self) -> None:
        for name in ("m", "k0", "k1", "Q", "F_f0", "c"):
            _finite("SdofSystem", name, getattr(self, name))
        if self.m <= 0.0:
            raise ModelError(f"SdofSystem.m must be > 0 t, got {self.m!r}")
        if self.k0 <= 0.0:
            raise ModelError(f"SdofSystem.k0 must be > 0 kN/m, got {self.k0!r}")
        if not 0.0 <= self.k1 < self.k0:
            raise ModelError(f"SdofSystem.k1 must satisfy 0 <= k1 < k0 = {self.k0!r} kN/m, got {self.k1!r}")
        for name in ("Q", "F_f0", "c"):
            if getattr(self, name) < 0.0:
                raise ModelError(f"SdofSystem.{name} must be >= 0, got {getattr(self, name)!r}")

    @property
    def k_e(self) -> float:
        """Stiffness of the series spring, ``k_e = k0``, kN/m (Sec 4.2.2)."""
        return self.k0

    @property
    def k_h(self) -> float:
        """Stiffness of the hardening spring, ``k_h = k0 k1 / (k0 - k1)``, kN/m (Sec 4.2.2)."""
        return self.k0 * self.k1 / (self.k0 - self.k1)

    @property
    def F_y(self) -> float:
        """Strength of the plastic slider, ``F_y = Q k0 / (k0 - k1)``, kN."""
        return self.Q * self.k0 / (self.k0 - self.k1)

    @property
    def u_y(self) -> float:
        """Yield displacement from the virgin state, ``F_y / k0``, m."""
        return self.F_y / self.k0


def damping_coefficient(zeta: float, m: float, k: float) -> float:
    """Viscous coefficient ``c = 2 ζ sqrt(k m)`` in kN·s/m.

    Parameters
    ----------
    zeta : float
        Damping ratio (fraction, ≥ 0).
    m : float
        Mass, t.
    k : float
        Stiffness the ratio refers to, kN/m. The thesis leaves it open (Sec 3.4 identifies ζ = 0
        throughout); pass ``system.k0`` for a ratio of the elastic branch or ``system.k1`` for one
        of the yielding branch. The oracle itself only takes ``c``.
    """
    for name, value in (("zeta", zeta), ("m", m), ("k", k)):
        if _finite("damping_coefficient", name, value) < 0.0:
            raise ModelError(f"damping_coefficient {name} must be >= 0, got {value!r}")
    return 2.0 * zeta * math.sqrt(k * m)


@dataclass(frozen=True)
class SdofState:
    """State of the block: displacement ``u`` (m), velocity ``v`` (m/s), rubber slip ``u_p`` (m)."""

    u: float
    v: float = 0.0
    u_p: float = 0.0

    def __post_init__(self) -> None:
        for name in ("u", "v", "u_p"):
            _finite("SdofState", name, getattr(self, name))


def monotonic_plastic_slip(system: SdofSystem, u: float) -> float:
    """Slip ``u_p`` (m) of the rubber at displacement ``u`` (m) reached monotonically from zero."""
    u = _finite("monotonic_plastic_slip", "u", u)
    if system.k_e * abs(u) <= system.F_y:
        return 0.0
    return (system.k_e * u - math.copysign(system.F_y, u)) / (system.k_e + system.k_h)


@dataclass(frozen=True, eq=False)
class PiecewiseLinearLoad:
    """External force ``p(t)`` on the block, kN: linear between samples, constant outside.

    Parameters
    ----------
    times : array_like
        Strictly increasing sample times, s (at least one).
    values : array_like
        Force at those times, kN; before ``times[0]`` and after ``times[-1]`` the end values hold.
    """

    times: np.ndarray
    values: np.ndarray

    def __post_init__(self) -> None:
        times = np.array(self.times, dtype=float, ndmin=1)
        values = np.array(self.values, dtype=float, ndmin=1)
        if times.ndim != 1 or values.shape != times.shape or times.size == 0:
            raise ModelError(
                f"PiecewiseLinearLoad needs 1-D times and values of one length, got shapes "
                f"{times.shape} and {values.shape}"
            )
        if not (np.all(np.isfinite(times)) and np.all(np.isfinite(values))):
            raise ModelError("PiecewiseLinearLoad times and values must be finite")
        if np.any(np.diff(times) <= 0.0):
            index = int(np.flatnonzero(np.diff(times) <= 0.0)[0])
            raise ModelError(
                f"PiecewiseLinearLoad.times must increase strictly, got {times[index]!r} then {times[index + 1]!r}"
            )
        times.flags.writeable = False
        values.flags.writeable = False
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "values", values)

    def __call__(self, t: np.ndarray | float) -> np.ndarray:
        """``p(t)``, kN."""
        return np.interp(t, self.times, self.values)


def release_load(P0: float, t_ramp: float, t0: float = 0.0) -> PiecewiseLinearLoad:
    """Push load ``P0`` (kN) falling linearly to zero over ``t_ramp`` (s) from ``t0`` (s), Sec 4.7.2."""
    if _finite("release_load", "t_ramp", t_ramp) <= 0.0:
        raise ModelError(f"release_load t_ramp must be > 0 s, got {t_ramp!r}")
    return PiecewiseLinearLoad((t0, t0 + t_ramp), (_finite("release_load", "P0", P0), 0.0))


def ground_acceleration_load(m: float, acceleration: np.ndarray, dt: float, t0: float = 0.0) -> PiecewiseLinearLoad:
    """Effective load ``p = -m ü_g`` (kN) of a ground acceleration (m/s²) sampled every ``dt`` (s).

    The acceleration is interpolated linearly between samples; after the last sample its last
    value holds, so end the simulation at the end of the record or pad the record with zeros.
    """
    if _finite("ground_acceleration_load", "dt", dt) <= 0.0:
        raise ModelError(f"ground_acceleration_load dt must be > 0 s, got {dt!r}")
    acceleration = np.asarray(acceleration, dtype=float)
    return PiecewiseLinearLoad(t0 + dt * np.arange(acceleration.size), -m * acceleration)


@dataclass(frozen=True)
class Piece:
    """Stretch of motion with constant modes and a linear load ``p = p0 + p1 (t - t0)``.

    ``friction`` is 0 (stuck) or the sliding direction ±1; ``rubber`` is 0 (elastic) or the
    yielding direction ±1. States at both ends: displacement ``u`` (m), velocity ``v`` (m/s) and
    rubber slip ``u_p`` (m); times in s, ``p0`` in kN, ``p1`` in kN/s.
    """

    t0: float
    t1: float
    friction: int
    rubber: int
    u0: float
    v0: float
    u_p0: float
    u1: float
    v1: float
    u_p1: float
    p0: float
    p1: float


@dataclass(frozen=True)
class Event:
    """A located event: time ``t`` (s), ``kind`` (see module doc), displacement ``u`` (m), and the
    ``friction`` and ``rubber`` modes after it."""

    t: float
    kind: str
    u: float
    friction: int
    rubber: int


@dataclass(frozen=True, eq=False)
class SdofSolution:
    """Response sampled at ``time`` (s), with the pieces and events of the whole trajectory.

    Arrays: ``u`` (m), ``v`` (m/s), ``a`` (m/s², relative to the ground), ``F_e`` (rubber force),
    ``F_p`` (rubber-plastic force ``F_e - k_h u_p``), ``F_f`` (friction force), all kN, and
    ``u_p`` (rubber slip, m). At an event time the state after the event is reported.
    """

    system: SdofSystem
    time: np.ndarray
    u: np.ndarray
    v: np.ndarray
    a: np.ndarray
    F_e: np.ndarray
    F_p: np.ndarray
    F_f: np.ndarray
    u_p: np.ndarray
    events: tuple[Event, ...]
    pieces: tuple[Piece, ...]


# --- closed forms -------------------------------------------------------------------------------


def _damped_kernels(tau: np.ndarray, sigma: float, D: float) -> tuple[np.ndarray, np.ndarray]:
    """``exp(-σ τ) S(τ)`` and ``exp(-σ τ) S'(τ) - 1`` with ``S'' = -D S``, ``S(0) = 0``, ``S'(0) = 1``.

    The second is formed without cancellation, so that the motion a moment after a breakaway
    from rest (velocity of order τ²) keeps its relative accuracy.
    """
    if D > 0.0:
        w = math.sqrt(D)
        decay = np.exp(-sigma * tau)
        cos = np.cos(w * tau)
        return decay * np.sin(w * tau) / w, np.expm1(-sigma * tau) * cos - 2.0 * np.sin(w * tau / 2.0) ** 2
    if D == 0.0:
        return np.exp(-sigma * tau) * tau, np.expm1(-sigma * tau)
    g = math.sqrt(-D)
    slow = np.exp((g - sigma) * tau)
    fast = np.expm1(-2.0 * g * tau)
    return slow * (-fast) / (2.0 * g), np.expm1((g - sigma) * tau) + slow * fast / 2.0


def _relaxation_kernels(tau: np.ndarray, lam: float) -> tuple[np.ndarray, ...]:
    """``g0 = exp(-λ τ)`` and its iterated integrals ``g1, g2, g3`` from 0 (series where λ τ < 0.5)."""
    x = lam * tau
    series = []
    for n in (1, 2, 3):
        term = tau**n / math.factorial(n)
        total = term.copy()
        for j in range(1, 30):
            term = term * (-x) / (n + j)
            total = total + term
        series.append(total)
    with np.errstate(divide="ignore", invalid="ignore"):
        g1 = -np.expm1(-x) / lam
        g2 = (tau - g1) / lam
        g3 = (tau**2 / 2.0 - g2) / lam
    small = x < 0.5
    return (
        np.exp(-x),
        np.where(small, series[0], g1),
        np.where(small, series[1], g2),
        np.where(small, series[2], g3),
    )


def _motion(system: SdofSystem, k: float, q0: float, q1: float, u0: float, v0: float, tau: np.ndarray):
    """``u, v, a, jerk`` of ``m ü + c u̇ + k u = q0 + q1 τ`` from ``u(0) = u0``, ``u̇(0) = v0``."""
    m, c = system.m, system.c
    if k > 0.0:
        sigma = c / (2.0 * m)
        w2 = k / m
        e_s, e_c1 = _damped_kernels(tau, sigma, w2 - sigma**2)
        x0 = u0 - (q0 / k - c * q1 / k**2)
        xv0 = v0 - q1 / k
        u = u0 + (q1 / k) * tau + x0 * e_c1 + (xv0 + sigma * x0) * e_s
        v = v0 + xv0 * e_c1 - (sigma * xv0 + w2 * x0) * e_s
    else:
        g0, g1, g2, g3 = _relaxation_kernels(tau, c / m)
        u = u0 + v0 * g1 + (q0 / m) * g2 + (q1 / m) * g3
        v = v0 * g0 + (q0 / m) * g1 + (q1 / m) * g2
    a = (q0 + q1 * tau - c * v - k * u) / m
    jerk = (q1 - c * a - k * v) / m
    return u, v, a, jerk


def _phase_law(system: SdofSystem, friction: int, rubber: int, u_p: float, p0: float) -> tuple[float, float]:
    """Stiffness ``k`` and load offset ``q0`` of the moving phase: ``m ü + c u̇ + k u = q0 + p1 τ``."""
    if rubber == 0:
        return system.k_e, p0 + system.k_e * u_p - friction * system.F_f0
    return system.k1, p0 - rubber * system.Q - friction * system.F_f0


def _yield_slip(system: SdofSystem, rubber: int, u: np.ndarray | float) -> np.ndarray | float:
    """Slip ``u_p`` on the yield surface ``F_p = rubber · F_y`` at displacement ``u``."""
    return (system.k_e * u - rubber * system.F_y) / (system.k_e + system.k_h)


def _natural_scale(system: SdofSystem, k: float) -> float:
    """Shortest natural time scale of the phase, s (inf when the phase has none)."""
    rate = max(math.sqrt(k / system.m), system.c / system.m)
    return 1.0 / rate if rate > 0.0 else math.inf


# --- event location -----------------------------------------------------------------------------


def _root(g, left: float, right: float) -> float:
    """Root of the scalar function ``g`` in ``[left, right]`` (``g(left) > 0 >= g(right)``)."""
    if g(right) >= 0.0:
        return right
    return float(brentq(g, left, right, xtol=_BRENT_XTOL, rtol=_BRENT_RTOL))


def _scan(event, tau: np.ndarray) -> tuple[str, float, float] | None:
    """First zero of the event function on the samples ``tau`` (value positive at ``tau[0]``).

    ``event(tau)`` returns the function and its first two derivatives. Returns ``("cross", left,
    right)`` for a bracketed sign change, ``("touch", τ, τ)`` for a tangential zero (a sampled
    local minimum smaller than the curvature allows whose true minimum is zero to rounding), or
    None. A pair of roots between two samples is found through its minimum.
    """
    values, _, second = event(tau)
    values[0] = max(values[0], 0.0)
    crossed = np.flatnonzero(values[1:] <= 0.0)
    first = int(crossed[0]) + 1 if crossed.size else tau.size
    interior = np.arange(1, min(first, tau.size - 1))
    if interior.size:
        minima = interior[(values[interior] <= values[interior - 1]) & (values[interior] <= values[interior + 1])]
        step = float(np.max(np.diff(tau)))
        curvature = 2.0 * float(np.max(np.abs(second[: min(first, tau.size - 1) + 1])))
        rounding = 1e3 * np.finfo(float).eps * float(np.max(np.abs(values)))
        for i in minima[values[minima] <= curvature * step**2]:
            slope = event(tau[[i - 1, i + 1]])[1]
            if not slope[0] < 0.0 < slope[1]:
                continue
            lowest = _root(lambda x: -float(event(np.float64(x))[1]), float(tau[i - 1]), float(tau[i + 1]))
            value = float(event(np.float64(lowest))[0])
            if value <= rounding:
                return ("touch", lowest, lowest) if value >= -rounding else ("cross", float(tau[i - 1]), lowest)
    return ("cross", float(tau[first - 1]), float(tau[first])) if first < tau.size else None


def _first_root(event, length: float, scale: float) -> float | None:
    """Smallest ``τ`` in ``(0, length]`` where the event function reaches zero, else None.

    The function (positive just after 0) and its first two derivatives come from ``event(tau)``;
    ``scale`` (s) sets the sampling step, and the piece is scanned in windows of 128 samples so
    that a long piece with an early event costs no more than a short one.
    """
    step = length / _MIN_SAMPLES
    if math.isfinite(scale):
        step = min(step, scale / _SAMPLES_PER_SCALE)
    window = 128 * step
    start, found = 0.0, None
    before: float | None = None  # the sample preceding `start`
    while found is None and start < length:
        stop = min(length, start + window)
        tau = np.linspace(start, stop, max(1, math.ceil((stop - start) / step)) + 1)
        found = _scan(event, tau if before is None else np.concatenate(([before], tau)))
        before, start = float(tau[-2]), stop
    if found is None:
        return None
    kind, left, right = found
    if kind == "touch":
        return right

    def g(x: float) -> float:
        return float(event(np.float64(x))[0])

    if left == 0.0 and g(0.0) <= 0.0:
        # the function starts at zero: step towards 0 until it is positive
        left = right
        for _ in range(60):
            left /= 2.0
            if g(left) > 0.0:
                break
        else:
            raise SolverError(
                f"sdof oracle: event function is not positive after the phase start (length {length!r} s)"
            )
    return _root(g, left, right)


def _friction_from_rest(system: SdofSystem, p: float, slope: float, F_e: float) -> int:
    """Friction mode after a state of rest at load ``p`` (kN) rising at ``slope`` (kN/s) (Eq 3.5)."""
    required = p - F_e
    tol = _FORCE_RTOL * (abs(p) + abs(F_e) + system.F_f0)
    if abs(required) < system.F_f0 - tol:
        return 0
    if abs(required) > system.F_f0 + tol:
        return int(np.sign(required))
    direction = int(np.sign(required)) if abs(required) > tol else int(np.sign(slope))
    return direction if direction * slope > 0.0 else 0


def _rubber_from_state(system: SdofSystem, friction: int, u: float, u_p: float) -> int:
    """Rubber mode when moving in direction ``friction`` from ``(u, u_p)``."""
    F_p = system.k_e * (u - u_p) - system.k_h * u_p
    tol = _FORCE_RTOL * (system.F_y + system.k_e * (abs(u) + abs(u_p)) + system.k_h * abs(u_p))
    if abs(F_p) > system.F_y + tol:
        raise ModelError(f"rubber state outside the yield surface: |F_p| = {abs(F_p)!r} > F_y = {system.F_y!r} kN")
    return friction if friction != 0 and friction * F_p >= system.F_y - tol else 0


def _trajectory(system: SdofSystem, initial: SdofState, load: PiecewiseLinearLoad, t_start: float, t_end: float):
    """Pieces and events from ``t_start`` to ``t_end`` (s)."""
    inner = load.times[(load.times > t_start) & (load.times < t_end)]
    breaks = np.concatenate(([t_start], inner, [t_end]))
    forces = load(breaks)
    slopes = np.diff(forces) / np.diff(breaks)

    t, u, v, u_p = float(t_start), initial.u, initial.v, initial.u_p
    j = 0
    F_e0 = system.k_e * (u - u_p)
    friction = int(np.sign(v)) if v != 0.0 else _friction_from_rest(system, float(forces[0]), float(slopes[0]), F_e0)
    rubber = _rubber_from_state(system, friction, u, u_p)
    pieces: list[Piece] = []
    events: list[Event] = []

    for _ in range(_MAX_STEPS):
        if t >= t_end:
            break
        t_break = float(breaks[j + 1])
        length = t_break - t
        p0 = float(forces[j] + slopes[j] * (t - breaks[j]))
        p1 = float(slopes[j])
        kind = None
        if friction == 0:
            F_e = system.k_e * (u - u_p)
            direction = int(np.sign(p1))
            tau = length
            if direction != 0:
                to_bound = (direction * system.F_f0 - (p0 - F_e)) / p1
                if to_bound < length:
                    tau = max(to_bound, 0.0)
                    friction = direction
                    rubber = _rubber_from_state(system, friction, u, u_p)
                    kind = "slip+" if direction > 0 else "slip-"
            u1, v1, u_p1 = u, 0.0, u_p
            piece_friction, piece_rubber = 0, 0
        else:
            k, q0 = _phase_law(system, friction, rubber, u_p, p0)
            scale = _natural_scale(system, k)
            s = friction

            def speed(x, k=k, q0=q0, s=s):
                motion = _motion(system, k, q0, p1, u, v, x)
                return s * motion[1], s * motion[2], s * motion[3]

            tau = length
            root = _first_root(speed, length, scale)
            if root is not None:
                tau, kind = root, "v=0"
            if rubber == 0 and system.F_y > 0.0:
                reserve = system.F_y + s * system.k_h * u_p

                def to_yield(x, k=k, q0=q0, s=s, reserve=reserve):
                    motion = _motion(system, k, q0, p1, u, v, x)
                    scaled = -s * system.k_e
                    return reserve + scaled * (motion[0] - u_p), scaled * motion[1], scaled * motion[2]

                root = _first_root(to_yield, tau, scale)
                if root is not None and (kind is None or root < tau):
                    tau, kind = root, ("yield+" if s > 0 else "yield-")
            u1, v1 = (float(x) for x in _motion(system, k, q0, p1, u, v, np.float64(tau))[:2])
            u_p1 = float(_yield_slip(system, rubber, u1)) if rubber != 0 else u_p
            piece_friction, piece_rubber = friction, rubber
            if kind == "v=0":
                v1 = 0.0
        if tau > 0.0:
            pieces.append(Piece(t, t + tau, piece_friction, piece_rubber, u, v, u_p, u1, v1, u_p1, p0, p1))
        t, u, v, u_p = t + tau, u1, v1, u_p1
        snap = _SNAP_SLIP_S if kind is not None and kind.startswith("slip") else _SNAP_S
        if kind is None or t_break - t <= snap * max(1.0, abs(t_break)):
            t = t_break
            j += 1
        if kind is not None and kind.startswith("slip") and t == t_break and j < slopes.size:
            # breakaway on a load breakpoint: the next slope decides
            friction = _friction_from_rest(system, float(load(t)), float(slopes[j]), system.k_e * (u - u_p))
            rubber = _rubber_from_state(system, friction, u, u_p)
            kind = None if friction == 0 else ("slip+" if friction > 0 else "slip-")
        if kind is None or kind.startswith("slip"):
            if kind is not None:
                events.append(Event(t, kind, u, friction, rubber))
            continue
        if kind.startswith("yield"):
            rubber = friction
        else:
            slope = float(slopes[j]) if j < slopes.size else 0.0
            before = friction
            friction = _friction_from_rest(system, float(load(t)), slope, system.k_e * (u - u_p))
            rubber = _rubber_from_state(system, friction, u, u_p)
            kind = "stick" if friction == 0 else ("reversal" if friction == -before else "v0")
        events.append(Event(t, kind, u, friction, rubber))
    else:
        raise SolverError(f"sdof oracle: more than {_MAX_STEPS} pieces and events before t = {t!r} s (chattering?)")
    if pieces:
        last = pieces[-1]
        pieces[-1] = replace(last, t1=t_end)
    return tuple(pieces), tuple(events)


# --- sampling -----------------------------------------------------------------------------------


def _sample(system: SdofSystem, pieces: tuple[Piece, ...], time: np.ndarray) -> dict[str, np.ndarray]:
    """Response arrays at ``time`` (s) from the pieces."""
    starts = np.array([piece.t0 for piece in pieces])
    owner = np.clip(np.searchsorted(starts, time, side="right") - 1, 0, len(pieces) - 1)
    out = {name: np.empty_like(time) for name in ("u", "v", "F_e", "F_f", "u_p", "p")}
    for index in np.unique(owner):
        piece = pieces[index]
        where = owner == index
        tau = time[where] - piece.t0
        p = piece.p0 + piece.p1 * tau
        if piece.friction == 0:
            u = np.full_like(tau, piece.u0)
            v = np.zeros_like(tau)
            u_p = np.full_like(tau, piece.u_p0)
        else:
            k, q0 = _phase_law(system, piece.friction, piece.rubber, piece.u_p0, piece.p0)
            u, v = _motion(system, k, q0, piece.p1, piece.u0, piece.v0, tau)[:2]
            u_p = _yield_slip(system, piece.rubber, u) if piece.rubber != 0 else np.full_like(tau, piece.u_p0)
        F_e = system.k_e * (u - u_p)
        out["u"][where], out["v"][where], out["u_p"][where], out["F_e"][where], out["p"][where] = u, v, u_p, F_e, p
        out["F_f"][where] = p - F_e if piece.friction == 0 else piece.friction * system.F_f0
    out["F_p"] = out["F_e"] - system.k_h * out["u_p"]
    out["a"] = (out.pop("p") - system.c * out["v"] - out["F_e"] - out["F_f"]) / system.m
    return out


def simulate(
    system: SdofSystem,
    initial: SdofState,
    load: PiecewiseLinearLoad | None = None,
    *,
    t_end: float,
    dt: float,
    t_start: float = 0.0,
) -> SdofSolution:
    """Exact response of Eq 3.3 from ``t_start`` to ``t_end`` (s), sampled every ``dt`` (s).

    Parameters
    ----------
    system : SdofSystem
        Lumped mass, rubber, friction and damping.
    initial : SdofState
        State at ``t_start``. At rest (``v = 0``) the friction mode follows from Eq 3.5 and the
        load's slope: a block held exactly at the friction bound stays stuck unless the load
        pushes outwards. Moving on the yield surface in its direction means yielding.
    load : PiecewiseLinearLoad, optional
        External force ``p(t)`` (kN); zero when omitted.
    t_end, dt, t_start : float
        Time span and output step, s; ``(t_end - t_start) / dt`` must be a whole number.

    Returns
    -------
    SdofSolution
        Response on ``t_start + dt * arange(n + 1)`` with all pieces and events.
    """
    for name, value in (("t_end", t_end), ("dt", dt), ("t_start", t_start)):
        _finite("simulate", name, value)
    if dt <= 0.0 or t_end <= t_start:
        raise ModelError(
            f"simulate needs dt > 0 and t_end > t_start, got dt={dt!r}, t_start={t_start!r}, t_end={t_end!r}"
        )
    steps = round((t_end - t_start) / dt)
    if abs(steps * dt - (t_end - t_start)) > 1e-9 * max(1.0, abs(t_end)):
        raise ModelError(f"simulate: t_end - t_start = {t_end - t_start!r} s is not a multiple of dt = {dt!r} s")
    load = PiecewiseLinearLoad((t_start,), (0.0,)) if load is None else load
    pieces, events = _trajectory(system, initial, load, float(t_start), float(t_end))
    time = t_start + dt * np.arange(steps + 1)
    time[-1] = t_end
    return SdofSolution(system=system, time=time, events=events, pieces=pieces, **_sample(system, pieces, time))


def evaluate(solution: SdofSolution, time: np.ndarray | float) -> SdofSolution:
    """The same trajectory sampled at other times (s, inside the simulated span)."""
    time = np.array(time, dtype=float, ndmin=1)
    first, last = solution.pieces[0].t0, solution.pieces[-1].t1
    if time.size and (time.min() < first or time.max() > last):
        raise ModelError(f"evaluate: times must lie in [{first!r}, {last!r}] s, got [{time.min()!r}, {time.max()!r}]")
    return SdofSolution(
        system=solution.system, time=time, events=solution.events, pieces=solution.pieces,
        **_sample(solution.system, solution.pieces, time),
    )


# --- the Augusta cases --------------------------------------------------------------------------


@dataclass(frozen=True)
class RigidCase:
    """A ready case: ``simulate(case.system, case.initial, case.load, t_end=..., dt=...)``."""

    system: SdofSystem
    initial: SdofState
    load: PiecewiseLinearLoad


def push_release_case(system: SdofSystem, u0: float, t_ramp: float) -> RigidCase:
    """Release from a static push to ``u0`` (m, ≠ 0), the load falling to zero over ``t_ramp`` (s).

    At ``t = 0`` the block is at rest at ``u0``, the rubber at the end of a monotonic loading
    branch from zero, the friction at ``sign(u0) F_f0`` (it resisted the push), and the push load
    ``P0 = F_e(u0) + sign(u0) F_f0`` starts to fall linearly (Sec 4.7.2, Fig 4.5).
    """
    if _finite("push_release_case", "u0", u0) == 0.0:
        raise ModelError("push_release_case u0 must be non-zero")
    u_p = monotonic_plastic_slip(system, u0)
    P0 = system.k_e * (u0 - u_p) + math.copysign(system.F_f0, u0)
    return RigidCase(system, SdofState(u=u0, v=0.0, u_p=u_p), release_load(P0, t_ramp))


def augusta_rigid_case(
    *,
    u0: float = 0.1011,
    mu: float = 0.0113,
    t_ramp: float = 0.02,
    m: float = 2400.0,
    k0: float = 2116.0,
    k1: float = 600.0,
    Q: float = 40.2,
    n_bearings: int = 16,
    N: float = 13_900.0,
    c: float = 0.0,
) -> RigidCase:
    """Augusta test 9 on a rigid superstructure (Table 3.3, Sec 4.7.2).

    Parameters
    ----------
    u0 : float
        Displacement at release, m.
    mu : float
        Friction coefficient (fraction, 0.0113 = 1.13 %) on the axial load ``N``.
    t_ramp : float
        Duration of the linear fall of the push load, s.
    m : float
        Mass, t.
    k0, k1 : float
        Elastic and post-yield stiffness of one bearing, kN/m.
    Q : float
        Characteristic strength of one bearing, kN.
    n_bearings : int
        Number of rubber bearings lumped together.
    N : float
        Axial load on all sliders, kN.
    c : float
        Viscous coefficient of the whole system, kN·s/m.
    """
    system = SdofSystem(m=m, k0=n_bearings * k0, k1=n_bearings * k1, Q=n_bearings * Q, F_f0=mu * N, c=c)
    return push_release_case(system, u0, t_ramp)


def low_friction_case(*, mu: float = 0.001, **kwargs: float) -> RigidCase:
    """Test 9 with little friction (0.1 % by default): every reversal is direct, without rest
    (the default case reverses 31 times and first stops at t = 27.06 s). Other keywords as
    :func:`augusta_rigid_case`."""
    return augusta_rigid_case(mu=mu, **kwargs)


def stick_slip_case(
    *,
    P: float = 1200.0,
    period: float = 8.0,
    cycles: int = 2,
    zeta: float = 0.10,
    **kwargs: float,
) -> RigidCase:
    """The test-9 system from rest at ``u = 0`` under a triangular push ``±P`` (kN), ``cycles``
    periods of ``period`` (s), ending at zero load; viscous ratio ``zeta`` on ``k0``.

    With the defaults every velocity reversal passes through a stick phase (5 of them, the last
    one final at t ≈ 16.28 s) and the rubber yields in each half cycle. The load is slow next to
    the natural period (1.67 s elastic), and the damping keeps the velocity after a breakaway
    away from a tangential zero. Other keywords as :func:`augusta_rigid_case` (not ``c``).
    """
    base = augusta_rigid_case(**kwargs).system
    system = replace(base, c=damping_coefficient(zeta, base.m, base.k0))
    if _finite("stick_slip_case", "period", period) <= 0.0 or int(cycles) != cycles or cycles < 1:
        raise ModelError(f"stick_slip_case needs period > 0 s and a whole cycles >= 1, got {period!r}, {cycles!r}")
    quarter = period / 4.0
    times = np.concatenate(([0.0], quarter * np.arange(1, 4 * cycles, 2), [period * cycles]))
    values = np.concatenate(([0.0], P * (-1.0) ** np.arange(2 * cycles), [0.0]))
    return RigidCase(system, SdofState(u=0.0), PiecewiseLinearLoad(times, values))
