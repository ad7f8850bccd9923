"""Self-tests of the closed-form SDOF oracle (tests/oracles/sdof_piecewise.py) against
independent references: matrix exponentials, the energy balance, and an event-driven
DOP853 integration written here from the constitutive laws alone."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from conftest import twin09_path
from oracles.sdof_piecewise import (
    PiecewiseLinearLoad,
    SdofState,
    SdofSystem,
    augusta_rigid_case,
    damping_coefficient,
    evaluate,
    ground_acceleration_load,
    low_friction_case,
    push_release_case,
    simulate,
    stick_slip_case,
)
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from hbis.errors import ModelError

# --- independent references ---------------------------------------------------------------------


def _expm_linear(m, c, k, u0, v0, load, time):
    """u(t) of m ü + c u̇ + k u = p(t), p linear between the uniform output samples, by the
    exact exponential of the augmented system (u, v, p, ṗ) stepped sample to sample."""
    A = np.array([[0.0, 1.0, 0.0, 0.0], [-k / m, -c / m, 1.0 / m, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0]])
    h = time[1] - time[0]
    step = expm(A * h)
    p = load(time)
    u = np.empty_like(time)
    state = np.array([u0, v0])
    u[0] = u0
    for i in range(time.size - 1):
        z = step @ np.array([state[0], state[1], p[i], (p[i + 1] - p[i]) / h])
        state = z[:2]
        u[i + 1] = state[0]
    return u


def _ivp_reference(system, initial, load, t_end, time):
    """Event-driven DOP853 (rtol 1e-11) integration of (u, v, u_p) with the modes switched at
    located events; returns u on ``time`` and the events as (t, kind, u)."""
    m, c, k_e, k_h, F_y, F_f0 = system.m, system.c, system.k_e, system.k_h, system.F_y, system.F_f0
    breaks = [t for t in load.times if 0.0 < t < t_end] + [t_end]
    options = dict(method="DOP853", rtol=1e-11, atol=1e-14, dense_output=True)

    def plastic_force(y):
        return k_e * (y[0] - y[2]) - k_h * y[2]

    def rhs(t, y, s, r):
        F_e = k_e * (y[0] - y[2])
        return [y[1], (load(t) - c * y[1] - F_e - s * F_f0) / m, k_e / (k_e + k_h) * y[1] if r else 0.0]

    t, y = 0.0, np.array([initial.u, initial.v, initial.u_p])
    s, r = 0, 0
    required = load(0.0) - k_e * (y[0] - y[2])
    pushing_out = np.sign(load(1e-9) - load(0.0)) == np.sign(required)
    if abs(required) > F_f0 + 1e-9 or (abs(required) > F_f0 - 1e-9 and pushing_out):
        s = int(np.sign(required))
    segments, events = [], []
    while t < t_end - 1e-12:
        t_stop = min(b for b in breaks if b > t + 1e-12)
        if s == 0:
            F_e = k_e * (y[0] - y[2])

            def slip_up(tt, yy):
                return load(tt) - F_e - F_f0

            def slip_down(tt, yy):
                return load(tt) - F_e + F_f0

            slip_up.terminal = slip_down.terminal = True
            slip_up.direction, slip_down.direction = 1, -1
            sol = solve_ivp(lambda tt, yy: [0.0], (t, t_stop), [0.0], events=[slip_up, slip_down], **options)
            segments.append((t, sol.t[-1], None, y.copy()))
            if sol.status == 1:
                hit = 0 if sol.t_events[0].size else 1
                t, s = float(sol.t[-1]), 1 if hit == 0 else -1
                r = s if s * plastic_force(y) >= F_y * (1 - 1e-9) else 0
                events.append((t, "slip+" if s > 0 else "slip-", y[0]))
            else:
                t = t_stop
            continue

        def reverse(tt, yy, s=s, r=r):
            return s * yy[1]

        def yielding(tt, yy, s=s, r=r):
            return F_y - s * plastic_force(yy) if r == 0 else 1.0

        reverse.terminal = yielding.terminal = True
        reverse.direction = yielding.direction = -1
        sol = solve_ivp(rhs, (t, t_stop), y, events=[reverse, yielding], args=(s, r), **options)
        segments.append((t, float(sol.t[-1]), sol.sol, None))
        t, y = float(sol.t[-1]), sol.y[:, -1].copy()
        if sol.status != 1:
            continue
        if sol.t_events[1].size:
            r = s
            events.append((t, "yield+" if s > 0 else "yield-", y[0]))
            continue
        y[1] = 0.0
        required = load(t) - k_e * (y[0] - y[2])
        if abs(required) <= F_f0:
            s, r = 0, 0
            events.append((t, "stick", y[0]))
        else:
            s, r = int(np.sign(required)), 0
            events.append((t, "reversal", y[0]))
    u = np.empty_like(time)
    for t0, t1, dense, state in segments:
        where = (time >= t0) & (time <= t1)
        u[where] = state[0] if dense is None else dense(time[where])[0]
    return u, events


def _event_rows(events):
    return [(float(e.t), e.kind, e.u) for e in events]


def _assert_events_match(oracle, reference, *, dt_tol, du_tol):
    assert [kind for _, kind, _ in oracle] == [kind for _, kind, _ in reference]
    t_err = max(abs(a[0] - b[0]) for a, b in zip(oracle, reference))
    u_err = max(abs(a[2] - b[2]) for a, b in zip(oracle, reference))
    assert t_err <= dt_tol, f"event times differ by {t_err:.3e} s"
    assert u_err <= du_tol, f"event displacements differ by {u_err:.3e} m"


# --- (1) linear case against matrix exponentials ------------------------------------------------

LINEAR = dict(m=2400.0, k0=33_856.0, k1=9600.0, Q=1e9, F_f0=0.0)


@pytest.mark.parametrize("zeta, m", [(0.0, 2400.0), (0.05, 2400.0), (1.0, 2400.0), (2.5, 2400.0), (0.0, 1.0)])
def test_linear_free_vibration_matches_exponential(zeta, m):
    """m = 1 t: a 29 Hz oscillator with ~350 reversals in 6 s, one sampling window each."""
    system = SdofSystem(**{**LINEAR, "m": m}, c=damping_coefficient(zeta, m, LINEAR["k0"]))
    sol = simulate(system, SdofState(u=0.08, v=-0.2), t_end=6.0, dt=1e-3)
    exact = _expm_linear(system.m, system.c, system.k0, 0.08, -0.2, PiecewiseLinearLoad((0.0,), (0.0,)), sol.time)
    assert np.max(np.abs(sol.u - exact)) <= 1e-12  # m; the exponentials agree to rounding
    assert all(event.kind == "reversal" for event in sol.events)


@pytest.mark.parametrize("zeta", [0.02, 1.5])
def test_linear_ground_motion_matches_exponential(zeta):
    rng = np.random.default_rng(7)
    ag = np.convolve(rng.normal(0.0, 2.0, 800), np.ones(5) / 5, mode="same")  # m/s², dt = 5 ms
    system = SdofSystem(**LINEAR, c=damping_coefficient(zeta, LINEAR["m"], LINEAR["k0"]))
    load = ground_acceleration_load(system.m, ag, 0.005)
    sol = simulate(system, SdofState(u=0.01, v=0.05), load, t_end=3.995, dt=0.005)
    exact = _expm_linear(system.m, system.c, system.k0, 0.01, 0.05, load, sol.time)
    assert np.max(np.abs(sol.u - exact)) <= 1e-12
    assert np.allclose(sol.a * system.m, load(sol.time) - system.c * sol.v - system.k0 * sol.u, atol=1e-9)


# --- (2) energy balance of the free bilinear + Coulomb + viscous motion -------------------------


def _viscous_work(sol, nodes=48, longest=0.05):
    """∫ c v² dt piece by piece with Gauss-Legendre (the integrand is analytic in a piece)."""
    x, w = np.polynomial.legendre.leggauss(nodes)
    total = 0.0
    for piece in sol.pieces:
        if piece.friction == 0:
            continue
        edges = np.linspace(piece.t0, piece.t1, max(2, int(np.ceil((piece.t1 - piece.t0) / longest)) + 1))
        for a, b in zip(edges[:-1], edges[1:]):
            t = 0.5 * (b - a) * x + 0.5 * (a + b)
            v = evaluate(sol, np.clip(t, a, b)).v
            total += 0.5 * (b - a) * np.sum(w * sol.system.c * v**2)
    return total


@pytest.mark.parametrize("zeta", [0.0, 0.04])
def test_energy_balance_closes(zeta):
    base = augusta_rigid_case().system
    system = replace(base, c=damping_coefficient(zeta, base.m, base.k0))
    u0, v0, u_p0 = 0.03, 0.35, 0.004
    sol = simulate(system, SdofState(u=u0, v=v0, u_p=u_p0), t_end=8.0, dt=1e-3)
    kinds = {event.kind for event in sol.events}
    assert {"yield+", "yield-", "reversal", "stick"} <= kinds

    def stored(u, v, u_p):
        return 0.5 * system.m * v**2 + 0.5 * system.k_e * (u - u_p) ** 2 + 0.5 * system.k_h * u_p**2

    initial = stored(u0, v0, u_p0)
    plastic = system.F_y * sum(abs(p.u_p1 - p.u_p0) for p in sol.pieces)
    friction = system.F_f0 * sum(abs(p.u1 - p.u0) for p in sol.pieces if p.friction != 0)
    viscous = _viscous_work(sol)
    final = stored(sol.u[-1], sol.v[-1], sol.u_p[-1])
    assert abs(initial - final - plastic - friction - viscous) <= 1e-9 * initial
    assert (viscous > 0.01 * initial) == (zeta > 0)


# --- (3) against an event-driven DOP853 integration ----------------------------------------------


def test_stick_slip_case_rests_at_every_reversal():
    case = stick_slip_case()
    kinds = [event.kind for event in simulate(case.system, case.initial, case.load, t_end=20.0, dt=1e-3).events]
    assert "reversal" not in kinds and kinds.count("stick") == 5 and kinds.count("yield+") == 2


@pytest.mark.parametrize("k1", [600.0, 0.0])  # 0: yielding with k = 0, the relaxation kernels
def test_stick_slip_case_matches_dop853(k1):
    case = stick_slip_case(k1=k1)
    sol = simulate(case.system, case.initial, case.load, t_end=20.0, dt=1e-3)
    u_ref, events_ref = _ivp_reference(case.system, case.initial, case.load, 20.0, sol.time)
    assert np.max(np.abs(sol.u - u_ref)) <= 1e-7
    _assert_events_match(_event_rows(sol.events), events_ref, dt_tol=1e-8, du_tol=1e-9)


def test_ground_motion_with_yield_and_stick_matches_dop853():
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 4.0, 0.01)
    noise = np.convolve(rng.normal(0, 1.5, t.size), np.ones(4) / 4, "same")
    ag = 3.0 * np.sin(2 * np.pi * 0.7 * t) * np.exp(-0.3 * t) + noise  # m/s²
    base = augusta_rigid_case().system
    system = replace(base, c=damping_coefficient(0.02, base.m, base.k0))
    load = ground_acceleration_load(system.m, ag, 0.01)
    sol = simulate(system, SdofState(0.0), load, t_end=3.99, dt=1e-3)
    kinds = {event.kind for event in sol.events}
    assert {"slip+", "slip-", "yield+", "yield-", "reversal", "stick"} <= kinds
    u_ref, events_ref = _ivp_reference(system, SdofState(0.0), load, 3.99, sol.time)
    assert np.max(np.abs(sol.u - u_ref)) <= 1e-7
    _assert_events_match(_event_rows(sol.events), events_ref, dt_tol=1e-8, du_tol=1e-9)


def test_tangential_velocity_zero_keeps_sliding():
    """Undamped breakaway under a steady ramp: v = v_qs (1 - cos ωτ) touches zero every period
    with the friction at its bound and the load pushing on: a ``v0`` event each period, no rest."""
    system = SdofSystem(m=2400.0, k0=33_856.0, k1=9600.0, Q=1e7, F_f0=157.07)
    load = PiecewiseLinearLoad((0.0, 10.0), (0.0, 10_000.0))
    sol = simulate(system, SdofState(0.0), load, t_end=10.0, dt=1e-3)
    slip, *touches = sol.events
    assert slip.kind == "slip+" and [event.kind for event in touches] == ["v0"] * 5
    period = 2.0 * np.pi * np.sqrt(system.m / system.k0)
    touch_times = np.array([event.t for event in touches])
    assert np.max(np.abs(touch_times - slip.t - period * np.arange(1, 6))) <= 1e-9
    u_ref, events_ref = _ivp_reference(system, SdofState(0.0), load, 10.0, sol.time)
    assert np.max(np.abs(sol.u - u_ref)) <= 1e-7
    _assert_events_match(_event_rows([slip]), events_ref, dt_tol=1e-8, du_tol=1e-9)


@pytest.mark.parametrize("excess", [0.0, 1e-13, -1e-13])
def test_load_peaking_at_the_friction_bound_keeps_rest(excess):
    """A push that just reaches F_f0 at a load breakpoint and falls again must not move the block."""
    system = augusta_rigid_case().system
    load = PiecewiseLinearLoad((0.0, 1.0, 2.0), (0.0, system.F_f0 * (1.0 + excess), 0.0))
    sol = simulate(system, SdofState(0.0), load, t_end=3.0, dt=1e-3)
    assert sol.events == () and np.all(sol.u == 0.0) and np.all(sol.a == 0.0)
    assert np.max(np.abs(sol.F_f - load(sol.time))) <= 1e-12


# --- (4) the Augusta test-9 release on a rigid superstructure ------------------------------------


def test_augusta_rigid_case_sanity():
    case = augusta_rigid_case()
    sol = simulate(case.system, case.initial, case.load, t_end=6.0, dt=1e-3)
    kinds = [event.kind for event in sol.events]
    # one full cycle: away, back, away again, then rest (Sec 3.4.2, Fig 3.17)
    assert kinds == ["slip-", "yield-", "reversal", "reversal", "stick"]
    rest = sol.events[-1]
    assert 0.0155 <= rest.u <= 0.0165  # m; the thesis' rigid model rests at 1.59 cm
    assert rest.t < 3.0
    second_positive_peak = sol.events[3].t
    assert abs(second_positive_peak - 1.95) <= 0.05 * 1.95  # s, Table 1.2 T_1D
    after = sol.time >= rest.t
    assert np.all(sol.v[after] == 0.0) and np.all(sol.u[after] == rest.u) and np.all(sol.a[after] == 0.0)
    assert sol.F_f[0] == pytest.approx(case.system.F_f0, rel=1e-12)
    assert sol.F_p[0] == pytest.approx(case.system.F_y, rel=1e-12)


@pytest.mark.parametrize("builder", [augusta_rigid_case, low_friction_case])
def test_release_cases_match_dop853(builder):
    case = builder()
    sol = simulate(case.system, case.initial, case.load, t_end=6.0, dt=1e-3)
    u_ref, events_ref = _ivp_reference(case.system, case.initial, case.load, 6.0, sol.time)
    assert np.max(np.abs(sol.u - u_ref)) <= 1e-7
    _assert_events_match(_event_rows(sol.events), events_ref, dt_tol=1e-8, du_tol=1e-9)


def test_low_friction_case_reverses_without_rest():
    case = low_friction_case()
    sol = simulate(case.system, case.initial, case.load, t_end=6.0, dt=1e-3)
    kinds = [event.kind for event in sol.events]
    assert kinds[0] == "slip-" and "stick" not in kinds and kinds.count("reversal") >= 6


def test_release_breakaway_matches_truth():
    """While the base is stuck the undeformed superstructure stays at rest, so the first slip of
    the flexible twin happens when 2 F_f0 of the push load are gone, as in the rigid model."""
    truth = json.loads(twin09_path("truth.json").read_text())["tests"]["09"]
    first = truth["true_response"]["events"][0]
    case = augusta_rigid_case(u0=truth["params"]["u0"], t_ramp=truth["scenario"]["release_ramp_s"])
    sol = simulate(case.system, case.initial, case.load, t_end=0.1, dt=1e-3)
    assert sol.events[0].kind == first["kind"]
    assert sol.events[0].t == pytest.approx(first["t"], abs=1e-9)
    assert case.load.values[0] == pytest.approx(truth["scenario"]["isolation_at_release"]["P0"], abs=0.01)


# --- inputs -------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "fields, message",
    [
        (dict(m=0.0), "SdofSystem.m"),
        (dict(k1=40_000.0), "SdofSystem.k1"),
        (dict(Q=-1.0), "SdofSystem.Q"),
        (dict(c=float("nan")), "SdofSystem.c"),
    ],
)
def test_bad_system_is_rejected(fields, message):
    with pytest.raises(ModelError, match=message):
        replace(augusta_rigid_case().system, **fields)


def test_bad_inputs_are_rejected():
    system = augusta_rigid_case().system
    with pytest.raises(ModelError, match="increase strictly"):
        PiecewiseLinearLoad((0.0, 0.0), (1.0, 2.0))
    with pytest.raises(ModelError, match="multiple of dt"):
        simulate(system, SdofState(0.01), t_end=1.0, dt=0.3)
    with pytest.raises(ModelError, match="yield surface"):
        simulate(system, SdofState(0.2, 0.1), t_end=1.0, dt=0.1)
    with pytest.raises(ModelError, match="u0"):
        push_release_case(system, 0.0, 0.02)
