"""Stage 2: mode completion, K_ss/C_ss against Eq 3.24, exact response, energies, identification."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg as sl
from scipy import signal
from scipy.optimize import minimize as scipy_minimize

from hbis.errors import ConfigError, ModelError, RecordError
from hbis.identify.datasets import SuperstructureData, load_processed, superstructure_data
from hbis.identify.fitness import nrmse
from hbis.identify.stage2 import (
    SPECTRAL_SEGMENT_S,
    THESIS_TABLE_3_5,
    ModalSuperstructure,
    SuperstructureFitness,
    complete_modes,
    energies,
    identify_superstructure,
    modal_superstructure,
    modes_in_order,
    repaired_starts,
    node_reference_shapes,
    parameter_names,
    relative_response,
    roof_normalised,
    sign_changes,
    spectral_periods,
    superstructure_space,
    superstructure_table,
    unheld_peaks,
)
from hbis.identify.pipeline import superstructure_search
from hbis.identify.cmaes import ParameterSpace
from conftest import shared_path, twin09_path
from buildings import BUILDINGS, write_dataset
from loop_injection import LIGHT as LIGHT_SPECIMEN

# Table 3.6, test 9
M9 = np.array([667.0, 536.0, 254.0])  # t
F9 = np.array([3.7, 11.6, 18.1])  # Hz
Z9 = np.array([0.032, 0.063, 0.025])
PHI1_9 = np.array([0.452, 0.812, 1.0])
# Eq 3.24
K324 = np.array([[4.22, -2.45, 0.25], [-2.45, 3.73, -1.68], [0.25, -1.68, 1.39]]) * 1e6  # kN/m
C324 = np.array([[4.65, -0.62, -1.14], [-0.62, 2.02, -0.70], [-1.14, -0.70, 1.47]]) * 1e3  # kN s/m


def eq324_modes() -> np.ndarray:
    """The thesis' completed test-9 modes: eigenvectors of the printed K_ss with Table 3.6 masses."""
    _, V = sl.eigh(K324, np.diag(M9))
    return V / V[-1]


def rounding_bound(build, p, delta, printed_half_unit):
    """Linearised effect of the inputs' rounding (half a printed unit) on build(p), + print rounding."""
    base = build(p)
    bound = np.zeros_like(base)
    for i in range(p.size):
        dp = np.zeros_like(p)
        dp[i] = 1e-3 * delta[i]
        bound += np.abs(build(p + dp) - base) / 1e-3
    return base, bound + printed_half_unit


def test_node_reference_shapes():
    np.testing.assert_array_equal(node_reference_shapes(3), [[-1, 1], [0, -1], [1, 1]])
    for n in range(2, 8):
        np.testing.assert_array_equal(sign_changes(node_reference_shapes(n)), np.arange(1, n))


@pytest.mark.parametrize("n", [1, 2, 3, 5, 8])
def test_completed_modes_are_mass_orthonormal(n):
    rng = np.random.default_rng(n)
    masses = rng.uniform(100, 900, size=(4, n))
    phi1 = np.sort(rng.uniform(0.05, 1, size=(4, n)), axis=1)
    phi1[:, -1] = 1.0
    modes = complete_modes(masses, phi1)
    assert modes.shape == (4, n, n)
    for m, Phi, p in zip(masses, modes, phi1):
        np.testing.assert_allclose(Phi.T @ np.diag(m) @ Phi, np.eye(n), atol=1e-10)
        np.testing.assert_allclose(Phi[:, 0] / Phi[-1, 0], p, rtol=1e-12)


def test_completion_solves_the_constrained_problem():
    # independent reference: SLSQP on  min sum ||phi_n - r_n||_M^2  s.t. Phi^T M Phi = I, phi_1 given
    M = np.diag(M9)
    phi1 = PHI1_9 / np.sqrt(PHI1_9 @ M @ PHI1_9)
    R = node_reference_shapes(3)
    R = R / np.sqrt(np.einsum("ik,ij,jk->k", R, M, R))

    def obj(z):
        Y = z.reshape(3, 2)
        return np.einsum("ik,ij,jk->", Y - R, M, Y - R)

    def cons(z):
        Phi = np.column_stack([phi1, z.reshape(3, 2)])
        G = Phi.T @ M @ Phi - np.eye(3)
        return G[np.triu_indices(3)][1:]  # all except the fixed (0, 0)

    sol = scipy_minimize(obj, R.ravel(), constraints={"type": "eq", "fun": cons}, method="SLSQP",
                         options={"ftol": 1e-14, "maxiter": 500})
    assert sol.success
    np.testing.assert_allclose(complete_modes(M9, PHI1_9)[:, 1:], sol.x.reshape(3, 2), atol=1e-6)


def test_test9_modes_against_eq_3_24():
    modes = roof_normalised(complete_modes(M9, PHI1_9))
    ref = eq324_modes()
    # mode 1 is the identified phi_1 of Table 3.6 (given to 3 decimals)
    np.testing.assert_allclose(modes[:, 0], PHI1_9, atol=5e-4)
    np.testing.assert_allclose(ref[:, 0], PHI1_9, atol=2e-3)
    # modes 2, 3: Eq 3.17 does not determine them (a rotation in their plane is free) and the
    # thesis does not state how fmincon chose; the node-pattern rule lands within 0.02 of the
    # thesis' modes (measured: |diff| max 0.0192, at phi_13 0.652 vs 0.632)
    np.testing.assert_allclose(modes[:, 1:], ref[:, 1:], atol=0.02)
    np.testing.assert_array_equal(sign_changes(modes), [0, 1, 2])
    # ... and the difference is that free rotation only: in M-orthonormal modes, Phi^T M Phi_thesis
    # is [[1, 0, 0], [0, c, s], [0, -s, c]] up to the difference of the two first modes (the
    # thesis' is an eigenvector of the rounded K_ss); Cauchy-Schwarz bounds each coupling to mode 1
    # by |phi_1 - phi_1,thesis|_M = 8.3e-4 (measured couplings 8.2e-4 and 1.3e-4; the bound is
    # nearly reached because the two first modes differ almost along mode 2)
    W = np.diag(M9)
    Phi = complete_modes(M9, PHI1_9)
    _, V = sl.eigh(K324, W)
    V = V * np.sign(V[-1])
    G = Phi.T @ W @ V
    d1 = Phi[:, 0] - V[:, 0]
    coupling = np.sqrt(d1 @ W @ d1)
    assert np.all(np.abs([G[0, 1], G[0, 2], G[1, 0], G[2, 0]]) <= coupling), (G, coupling)
    assert G[1, 1] == pytest.approx(G[2, 2], abs=coupling) and G[1, 2] == pytest.approx(-G[2, 1], abs=coupling)
    assert G[1, 1] ** 2 + G[1, 2] ** 2 == pytest.approx(1.0, abs=2 * coupling)


def test_stiffness_and_damping_matrices_eq_3_24():
    # Eqs 3.21/3.23 with the thesis' own modes reproduce the printed K_ss and C_ss within the
    # rounding of Table 3.6 (m 1 t, f 0.1 Hz, zeta 0.1 %) and of Eq 3.24 (0.01 x 10^6, 10^3)
    modes = eq324_modes()

    def build(p, which):
        s = ModalSuperstructure(p[:3], p[3:6], p[6:9], modes).superstructure
        return s.K if which == "K" else s.C

    p = np.concatenate([M9, F9, Z9])
    delta = np.array([0.5] * 3 + [0.05] * 3 + [0.0005] * 3)
    K, bK = rounding_bound(lambda q: build(q, "K"), p, delta, 0.005e6)
    C, bC = rounding_bound(lambda q: build(q, "C"), p, delta, 0.005e3)
    assert np.all(np.abs(K - K324) <= bK), (K - K324) / 1e6
    assert np.all(np.abs(C - C324) <= bC), (C - C324) / 1e3
    # with the modes completed here: C within the rounding bound (measured at most 0.71 of it).
    # K is not (measured |diff| 0.045e6 at k12 against a rounding bound of 0.028e6 there): modes
    # 2, 3 here are the thesis' turned by theta = 0.0105 rad in their plane (the freedom Eq 3.17
    # leaves, test above), and with a = M phi_2, b = M phi_3 (thesis' M-orthonormal modes) that turn
    # changes K_ss = sum w_n^2 (M phi_n)(M phi_n)^T by, exactly,
    #   dK = (w3^2 - w2^2) [s^2 (a a^T - b b^T) - s c (a b^T + b a^T)],  s, c = sin, cos theta.
    # K324 + dK is what Eq 3.21 must give with these modes, within the rounding bound
    # (measured at most 0.77 of it)
    s = modal_superstructure(M9, 1 / F9, Z9, PHI1_9).superstructure
    assert np.all(np.abs(s.C - C324) <= bC)
    W = np.diag(M9)
    _, V = sl.eigh(K324, W)
    V = V * np.sign(V[-1])
    Phi = complete_modes(M9, PHI1_9)
    sin, cos = Phi[:, 1] @ W @ V[:, 2], Phi[:, 1] @ W @ V[:, 1]
    a, b = W @ V[:, 1], W @ V[:, 2]
    w2, w3 = (2 * np.pi * F9[1:]) ** 2
    dK = (w3 - w2) * (sin**2 * (np.outer(a, a) - np.outer(b, b)) - sin * cos * (np.outer(a, b) + np.outer(b, a)))
    assert abs(np.arcsin(sin)) > 0.005  # the turn is real: without dK the rounding bound is exceeded
    assert np.all(np.abs(s.K - (K324 + dK)) <= bK), (s.K - K324 - dK) / bK


def model_n(n: int, seed: int = 0) -> ModalSuperstructure:
    rng = np.random.default_rng(seed)
    masses = rng.uniform(200, 800, n)
    freqs = np.sort(rng.uniform(2, 40, n))
    phi1 = np.sort(rng.uniform(0.2, 1, n))
    phi1[-1] = 1
    return modal_superstructure(masses, 1 / freqs, rng.uniform(0.005, 0.08, n), phi1)


def base_input(n_t=1500, dt=0.002, seed=3):
    rng = np.random.default_rng(seed)
    t = np.arange(n_t) * dt
    return t, np.exp(-t) * np.sin(2 * np.pi * 0.7 * t) * 1.5 + 0.3 * rng.standard_normal(n_t)


@pytest.mark.parametrize("n", [3, 4])
def test_response_matches_lsim_of_the_full_model(n):
    # independent reference: scipy.signal.lsim (matrix exponential, linear interpolation of the
    # input) on the coupled M, C, K of Eq 3.13 from hbis.model
    model = model_n(n)
    t, ab = base_input()
    dt = t[1] - t[0]
    resp = relative_response(model, ab, dt)
    ss = model.superstructure
    Minv = np.diag(1 / ss.masses)
    Z, I = np.zeros((n, n)), np.eye(n)
    A = np.block([[Z, I], [-Minv @ ss.K, -Minv @ ss.C]])
    B = np.r_[np.zeros(n), -np.ones(n)][:, None]
    Cm = np.block([[I, Z], [Z, I], [-Minv @ ss.K, -Minv @ ss.C]])
    D = np.r_[np.zeros(2 * n), -np.ones(n)][:, None]
    _, y, _ = signal.lsim((A, B, Cm, D), ab, t, interp=True)
    for k, got in enumerate((resp.u, resp.v, resp.a)):
        ref = y[:, k * n:(k + 1) * n].T
        assert np.abs(got - ref).max() <= 1e-8 * np.abs(ref).max()


def test_mass_scale_is_not_identifiable():
    model = model_n(3)
    t, ab = base_input()
    scaled = ModalSuperstructure(model.masses * 1.7, model.frequencies_hz, model.damping, model.modes)
    a, b = relative_response(model, ab, t[1]), relative_response(scaled, ab, t[1])
    assert np.abs(a.a - b.a).max() <= 1e-12 * np.abs(a.a).max()


def test_energy_balance_and_modal_energies():
    model = model_n(3)
    t, ab = base_input(n_t=4000, dt=0.001)
    resp = relative_response(model, ab, 0.001)
    E = energies(model, resp, ab)
    # Eq 3.19: E_K + E_S + E_D = E_I; trapezoidal integrals, O(h^2)
    scale = np.abs(E.input).max()
    assert np.abs(E.kinetic + E.strain + E.damped - E.input).max() <= 1e-3 * scale
    # Eq 3.20: the modal input energies add up to E_I (each computed from its own mode)
    np.testing.assert_allclose(E.modal_input.sum(axis=0), E.input, atol=1e-12 * scale)
    # the kinetic energy from modal velocities: E_K = 1/2 sum_n M_n qdot_n^2 (M-orthogonality)
    np.testing.assert_allclose(
        E.kinetic, 0.5 * np.einsum("n,nt->t", model.modal_masses, resp.q_dot**2), rtol=1e-9, atol=1e-12 * scale
    )


def test_identify_twin_test09_after_signal_processing():
    """Stage 2 on the raw twin record 09, processed by hbis.signal, against truth.json.

    Measured: f 4.102 / 12.803 / 19.889 Hz (truth 4.1 / 12.8 / 19.9), zeta 3.68 / 7.03 / 2.89 %
    (3.52 / 6.97 / 2.80), phi1 [0.453, 0.813] ([0.452, 0.812]); 2 of 4 runs reach it, the other
    two end in the switched-off-mode-3 minimum.
    """
    process = pytest.importorskip("hbis.signal.process")
    from hbis.io.records import load_test

    rec = load_test(twin09_path("09.json"))
    truth = json.loads(twin09_path("truth.json").read_text())["declared_model"]["superstructure"]
    p = process.process_test(rec)
    # the fit fixes mass ratios only; the penalty's m_s is the designer's 1390 t (Sec 3.5.3)
    res = identify_superstructure(p.acc[0], p.rel_vel[1:], p.rel_acc[1:], p.dt, table35_space(),
                                  total_mass=1390.0, runs=4, seed=1, scheduler=None)
    m = res.model
    np.testing.assert_allclose(m.frequencies_hz, truth["fixed_base_freq_hz"], rtol=0.03)
    np.testing.assert_allclose(m.damping, truth["damping_ratio"], atol=0.015)
    np.testing.assert_allclose(m.modes[:, 0], np.array(truth["mode_shapes_columns"])[:, 0], atol=0.05)
    ratios = np.array(truth["masses_t_at_2400"][1:]) / np.sum(truth["masses_t_at_2400"][1:])
    np.testing.assert_allclose(m.masses / m.masses.sum(), ratios, atol=0.02)


def test_twin_superstructure_reproduces_independent_simulator():
    # ../shared/data/reference/test09_free.npz: noise-free test 9 of the augusta twin from its
    # independent event-driven simulator. Driven by its base acceleration, the fixed-base model
    # with the declared superstructure must give its relative floor response.
    ref = np.load(shared_path("reference", "test09_free.npz"))
    truth = json.loads(twin09_path("truth.json").read_text())["declared_model"]["superstructure"]
    masses = np.array(truth["masses_t_at_2400"][1:])  # test 9: m_total = 2400 t, no scaling
    model = ModalSuperstructure(masses, np.array(truth["fixed_base_freq_hz"]), np.array(truth["damping_ratio"]),
                                np.array(truth["mode_shapes_columns"]))
    dt = ref["time"][1] - ref["time"][0]
    resp = relative_response(model, ref["a_abs"][:, 0], dt)
    rel = {k: (ref[k][:, 1:] - ref[k][:, [0]]).T for k in ("u", "v", "a_abs")}
    # measured NRMSE 0.44-0.46 % (u), 0.58-0.68 % (v), 0.42-0.55 % (a): the base acceleration is
    # sampled at 1 kHz but jumps at stick/slip events, which a linear-between-samples input
    # smooths over one step; lsim of the twin's own K, C gives the same figures
    for got, key in ((resp.u, "u"), (resp.v, "v"), (resp.a, "a_abs")):
        assert np.all(nrmse(rel[key], got) < 1.0), (key, nrmse(rel[key], got))


def floors_under_test9(model, noise=0.02, seed=0):
    """(base acceleration, dt, u, v, a): the relative floor response of ``model`` driven by the
    base acceleration of the independent simulator's test 9, with white noise of ``noise`` times
    each floor's RMS."""
    ref = np.load(shared_path("reference", "test09_free.npz"))
    ab = ref["a_abs"][:, 0]
    dt = float(ref["time"][1] - ref["time"][0])
    resp = relative_response(model, ab, dt)
    rng = np.random.default_rng(seed)

    def noisy(x):
        return x + noise * np.sqrt(np.mean(x**2, axis=1, keepdims=True)) * rng.standard_normal(x.shape)

    return ab, dt, noisy(resp.u), noisy(resp.v), noisy(resp.a)


def synthetic_test9(noise=0.02, seed=0):
    true = modal_superstructure([733.3, 589.5, 279.6], 1 / np.array([4.1, 12.8, 19.9]),
                                [0.0352, 0.0697, 0.028], [0.452, 0.812, 1.0])
    return (true, *floors_under_test9(true, noise, seed))


def table35_space(free_total_mass=False):
    pick = (lambda d: d) if free_total_mass else (lambda d: {k: v for k, v in d.items() if k != "m_s"})
    return superstructure_space(pick(THESIS_TABLE_3_5["x0"]), pick(THESIS_TABLE_3_5["lower"]),
                                pick(THESIS_TABLE_3_5["upper"]))


def test_identify_synthetic_superstructure():
    # Eq 3.18 has a second minimum in which mode 3 is switched off (T3 on its lower bound 0.02 s,
    # zeta3 on its upper bound 10 %, fitness 0.0123 vs 0.0003): measured, 3 of 9 runs (seeds 1-3,
    # 3 runs each) reach the optimum, which is what the IPOP restarts are for; seed 2 does in
    # its runs 2 and 3
    true, ab, dt, u, v, a = synthetic_test9()
    res = identify_superstructure(ab, v, a, dt, table35_space(), rel_disp=u, total_mass=true.masses.sum(),
                                  runs=3, seed=2, scheduler=None)
    got = res.model
    # targets: frequencies within 1 %, first mode within 0.02 (measured 0.01 % and 2e-4);
    # damping within 0.5 points (measured 0.004 points); mass ratios within 1 % (measured 0.1 %)
    np.testing.assert_allclose(got.frequencies_hz, true.frequencies_hz, rtol=0.01)
    np.testing.assert_allclose(got.modes[:, 0], true.modes[:, 0], atol=0.02)
    np.testing.assert_allclose(got.damping, true.damping, atol=0.005)
    np.testing.assert_allclose(got.masses / got.masses.sum(), true.masses / true.masses.sum(), rtol=0.01)
    assert res.node_pattern_ok and res.periods_decreasing and not res.mass_scale_identified
    assert len(res.nrmse_vel) == 3 and res.nrmse_disp is not None
    assert res.identification.best_f < 1e-3
    # the runs caught in the switched-off-mode minimum end with T3 and zeta3 on their bounds
    trapped = [r for r in res.identification.runs if r.f > 10 * res.identification.best_f]
    space = table35_space()
    for r in trapped:
        sides = dict(zip(space.names, space.on_bound(np.array(r.x))))
        assert sides["T3"] == "lower" and sides["zeta3"] == "upper"
    assert res.identification.repeat.k == 3 - len(trapped)
    d = json.loads(json.dumps(res.as_dict()))
    np.testing.assert_allclose(d["parameters"]["frequencies"], got.frequencies_hz)
    np.testing.assert_allclose(d["parameters"]["damping"], 100 * got.damping)
    np.testing.assert_allclose(np.array(d["parameters"]["modes"])[0], got.modes[:, 0])
    assert d["repeat"] == str(res.identification.repeat) and len(d["runs"]) == 3


def test_fitness_and_validation():
    true, ab, dt, u, v, a = synthetic_test9(noise=0.0)
    space = table35_space()
    fit = SuperstructureFitness(ab[:2001], v[:, :2001], a[:, :2001], dt, space.names, total_mass=true.masses.sum())
    x_true = np.concatenate([true.masses, true.periods, true.damping, true.modes[:2, 0]])
    swapped = x_true.copy()
    swapped[[3, 4]] = swapped[[4, 3]]  # T1 < T2: the nodeless mode gets the shorter period
    f = fit(np.stack([x_true, swapped]))
    assert f[0] < 1e-20 and f[1] > 0.1
    with pytest.raises(ConfigError, match="total_mass"):
        SuperstructureFitness(ab, v, a, dt, space.names)
    with pytest.raises(ConfigError, match="do not match the 3 floors"):
        SuperstructureFitness(ab, v, a, dt, parameter_names(2), total_mass=1.0)
    with pytest.raises(ConfigError, match="must both be"):
        SuperstructureFitness(ab, v[:, :10], a, dt, space.names, total_mass=1.0)
    with pytest.raises(ConfigError, match="missing"):
        superstructure_space({"m1": 1, "T1": 1}, {"m1": 0}, {"m1": 2})
    with pytest.raises(ModelError, match="damping"):
        ModalSuperstructure([1.0], [1.0], [1.2], [[1.0]])
    with pytest.raises(RecordError, match="non-finite"):  # the signal check of the spectra too
        relative_response(true, np.array([0.0, np.nan, 1.0]), dt)
    # with m_s as a parameter (Table 3.5) the penalty uses it
    free = table35_space(free_total_mass=True)
    assert free.names[3] == "m_s"
    fit_free = SuperstructureFitness(ab[:2001], v[:, :2001], a[:, :2001], dt, free.names)
    x_free = np.insert(x_true, 3, 2 * true.masses.sum())  # penalty (2S - S)^2/(2S)^2 = 1/4
    assert fit_free(x_free[None])[0] == pytest.approx(0.25, abs=1e-12)


#: The injection bench's light building (a three-storey shear frame of 3.0/6.8/9.5 Hz) and the four-storey frame
#: of tests/buildings.py
LIGHT = LIGHT_SPECIMEN.superstructure
FOUR = BUILDINGS["four"][0]


@pytest.mark.parametrize("frame", [LIGHT, FOUR], ids=["3 floors", "4 floors"])
def test_turned_completion_holds_a_shear_frames_modes(frame):
    # reference: the frame's eigenvectors (scipy); the rule alone is far from them, the angles
    # reach them to round-off, and zero angles are the rule to the bit
    m, true = frame.masses, frame.modes
    rule = roof_normalised(complete_modes(m, true[:, 0]))
    assert np.abs(rule - true).max() > 0.1
    n_rot = (len(m) - 1) * (len(m) - 2) // 2
    assert np.array_equal(roof_normalised(complete_modes(m, true[:, 0], np.zeros(n_rot))), rule)

    def distance(angles):
        return float(np.sum((roof_normalised(complete_modes(m, true[:, 0], angles)) - true) ** 2))
    best = min((scipy_minimize(distance, x0, method="Nelder-Mead", options={"xatol": 1e-12, "fatol": 1e-20,
                                                                          "maxiter": 20000})
                for x0 in np.random.default_rng(0).uniform(-0.6, 0.6, (6, n_rot))), key=lambda r: r.fun)
    assert np.all(np.abs(best.x) < np.pi / 4)  # within the search's bound
    np.testing.assert_allclose(roof_normalised(complete_modes(m, true[:, 0], best.x)), true, atol=1e-6)
    M = np.diag(m)
    turned = complete_modes(m, true[:, 0], best.x)
    np.testing.assert_allclose(turned.T @ M @ turned, np.eye(len(m)), atol=1e-10)


def test_stage2_identifies_a_shear_frame():
    # the light frame driven by the twin's test-9 base acceleration, 2 % noise, the default search
    # (Table 3.5), the targets of the synthetic test-9 case: with the angles freed the mass shares
    # come out within 1 % (measured 0.07 %), fitness 0.0003; the rule alone puts two floors 17 and
    # 20 % off, fitness 0.022
    ab, dt, _, v, a = floors_under_test9(LIGHT, seed=1)
    space, total = superstructure_search(3)
    share = LIGHT.masses / LIGHT.masses.sum()
    res = identify_superstructure(ab, v, a, dt, space, total_mass=total, runs=6, seed=1, scheduler=None)
    rule = identify_superstructure(ab, v, a, dt, space, total_mass=total, runs=6, seed=1, scheduler=None, turn_runs=0)
    got = res.model
    np.testing.assert_allclose(got.masses / got.masses.sum(), share, rtol=0.01)
    np.testing.assert_allclose(got.frequencies_hz, LIGHT.frequencies_hz, rtol=0.01)
    np.testing.assert_allclose(got.damping, LIGHT.damping, atol=0.005)
    np.testing.assert_allclose(got.modes, LIGHT.modes, atol=0.02)
    assert "rot1" in res.identification.space.names
    assert np.abs(rule.model.masses / rule.model.masses.sum() / share - 1).max() > 0.05
    assert res.identification.best_f < 0.5 * rule.identification.best_f


def test_default_search_for_other_numbers_of_floors():
    # Table 3.5 is for three floors; two and four get the same construction, and the periods start
    # from the record's fixed-base response spectrum (6 s of test 9's base acceleration): within
    # one frequency bin (1/SPECTRAL_SEGMENT_S = 0.5 Hz) of the frames' eigenfrequencies (scipy)
    for frame in (BUILDINGS["two"][0], FOUR):
        n = len(frame.masses)
        ab, dt, u, v, a = floors_under_test9(frame, noise=0.0)
        periods = spectral_periods(ab, a, dt, n)
        np.testing.assert_allclose(1 / np.array(periods), frame.frequencies_hz, atol=1 / SPECTRAL_SEGMENT_S)
        table = superstructure_table(n, periods)
        assert set(table["x0"]) == set(parameter_names(n, free_total_mass=True))
        assert all(table["lower"][k] <= table["x0"][k] <= table["upper"][k] for k in table["x0"])
        space, total = superstructure_search(n, data=SuperstructureData("09", dt, ab, u, v, a))
        assert space.names == parameter_names(n)
        assert [space.x0[space.index(f"T{i + 1}")] for i in range(n)] == list(periods)
        assert total == pytest.approx(1390.0)  # Table 3.5's superstructure mass, in equal floors
    assert superstructure_table(3) == {k: dict(v) for k, v in THESIS_TABLE_3_5.items()}


def raw_record_stage2(folder, building: str):
    """(the frame of ``tests/buildings.py``, stage 2 on test A of its raw record, seed 3, as a
    function of :func:`identify_superstructure`'s options): the whole chain from the record format
    to the default search started from the record's spectrum."""
    write_dataset(folder, building, None, "medium", 3)
    s = superstructure_data(load_processed(folder, ["A"])[0])
    space, total = superstructure_search(s.rel_vel.shape[0], data=s)
    return BUILDINGS[building][0], lambda **kw: identify_superstructure(
        s.base_acc, s.rel_vel, s.rel_acc, s.dt, space, total_mass=total, runs=6, seed=1, scheduler=None, **kw)


def assert_frame_recovered(got, true, shapes=lambda m: m):
    """The twin-record targets of stage 2 against the frame's eigenproblem: frequencies 3 %,
    damping 1.5 points, mode shapes 0.05 (as ``shapes`` normalises them; roof = 1 by default),
    mass shares 3 %."""
    np.testing.assert_allclose(got.frequencies_hz, true.frequencies_hz, rtol=0.03)
    np.testing.assert_allclose(got.damping, true.damping, atol=0.015)
    np.testing.assert_allclose(shapes(got.modes), shapes(true.modes), atol=0.05)
    np.testing.assert_allclose(got.masses / got.masses.sum(), true.masses / true.masses.sum(), rtol=0.03)


def test_stage2_on_a_two_storey_frames_raw_record(tmp_path):
    # measured 0.5 %, 0.3 points, 0.03, mass shares 1.3 %; the cold runs stop short (fitness
    # 0.042, shares 10-14 % off) of the optimum the warm restart reaches (0.0050)
    true, stage2 = raw_record_stage2(tmp_path, "two")
    res, cold = stage2(), stage2(turn_runs=0)
    assert_frame_recovered(res.model, true)
    assert res.identification.best_f < 0.5 * cold.identification.best_f


def test_stage2_switches_a_mode_back_on_on_a_four_storey_frames_raw_record(tmp_path):
    # the four-storey shear frame (2.69/6.65/9.75/12.58 Hz): the rule's search switches mode 4 off
    # (T4 on its 0.02-s bound, ζ4 on 10 %; fitness 0.0226) and the warm search from there leaves it
    # off; switched on again from the turned modes it comes back (measured 0.03 %, 0.01 points,
    # shares 1.9 %, fitness 0.0046). Mode 4's roof is a fifth of its largest floor: its shapes
    # are compared at their largest component
    true, stage2 = raw_record_stage2(tmp_path, "four")
    assert_frame_recovered(stage2().model, true, shapes=lambda m: m / np.abs(m).max(axis=0))


def _four_floor_space(**x):
    """A four-floor stage-2 space with angles, started at ``x`` (defaults: modes in order)."""
    names = parameter_names(4, rotations=True)
    x = {**{f"m{i}": 300.0 + i for i in range(1, 5)}, "T1": 0.37, "T2": 0.15, "T3": 0.10, "T4": 0.08,
         "zeta1": 0.03, "zeta2": 0.04, "zeta3": 0.031, "zeta4": 0.045, "phi1": 0.3, "phi2": 0.6, "phi3": 0.85,
         **{f"rot{i}": -0.7 for i in range(1, 4)}, **x}
    lower = {"m": 100.0, "T": 0.02, "z": 0.0, "p": -2.0, "r": -1.0}
    upper = {"m": 2000.0, "T": 1.0, "z": 0.1, "p": 2.0, "r": 1.0}
    return ParameterSpace(names, tuple(x[k] for k in names), lower=tuple(lower[k[0]] for k in names),
                          upper=tuple(upper[k[0]] for k in names), sigma0=0.1)


def test_modes_in_order_sorts_the_periods_with_their_damping():
    # modes 3 and 4 swapped (T3 < T4) and turned: sorted back, each damping with its period, the
    # angles at zero (the completion), the rest untouched; a point in order is returned as it is
    space = _four_floor_space(T3=0.08, T4=0.10, zeta3=0.045, zeta4=0.031)
    names, x = space.names, dict(zip(space.names, space.x0))
    got = dict(zip(names, modes_in_order(space, space.x0)))
    assert [got[f"T{i}"] for i in range(1, 5)] == [0.37, 0.15, 0.10, 0.08]
    assert [got[f"zeta{i}"] for i in range(1, 5)] == [0.03, 0.04, 0.031, 0.045]
    assert all(got[f"rot{i}"] == 0.0 for i in range(1, 4))
    assert all(got[k] == x[k] for k in names if k[0] in "mp")
    ordered = _four_floor_space()
    assert modes_in_order(ordered, ordered.x0) == ordered.x0


def test_repaired_starts_of_switched_off_parked_and_swapped_modes():
    start = _four_floor_space()
    names = start.names
    T, Z = names.index("T3"), names.index("zeta3")
    # in order, every mode on: nothing to repair
    assert repaired_starts(start, start.x0, start) == []
    # mode 3 parked at mode 1's frequency with its damping on the bound: switched on, i.e. back at
    # the start's period and damping, the angles kept; then in order: that one start
    parked = _four_floor_space(T3=0.40, zeta3=0.1)
    assert repaired_starts(parked, parked.x0, start) == [start.x0]
    # parked without the damping bound: out of order with modes 1 and 2; in order, and mode 3 alone
    # back at the start (which is the start itself; modes 1 and 2 back at it are the point itself)
    parked = _four_floor_space(T3=0.40, zeta3=0.05)
    got = repaired_starts(parked, parked.x0, start)
    assert got == [modes_in_order(parked, parked.x0), start.x0]
    assert dict(zip(names, got[0]))["T1"] == 0.40
    # switched off (T3 on its lower bound): switched on at each start given, each once
    off = _four_floor_space(T3=0.02, zeta3=0.1)
    record = _four_floor_space(T3=0.12)
    assert repaired_starts(off, off.x0, start, record, start) == [start.x0, record.x0]
    # two modes swapped, no bound hit: in order, and each of the two back at the start
    swapped = _four_floor_space(T3=0.08, T4=0.10)
    got = repaired_starts(swapped, swapped.x0, start)
    assert len(got) == 3
    assert got[0] == modes_in_order(swapped, swapped.x0)
    assert got[1][T] == 0.10 and got[2][names.index("T4")] == 0.08


def test_unheld_peaks_starts_a_mode_that_went_off_at_the_lowest_free_peak_of_its_slot():
    start = _four_floor_space()
    names = start.names
    col = {k: names.index(k) for k in ("T1", "T2", "T3", "T4")}
    # mode 4 off (T4 on its lower bound) above modes at 2.7, 6.8 and 9.8 Hz; the record's peaks,
    # highest first: a spurious 41.5 Hz, the peaks nearest the modes (which hold them), 13 and 20 Hz; the
    # result is the search's space (its start) with that mode at the peak
    off = _four_floor_space(T1=1 / 2.7, T2=1 / 6.8, T3=1 / 9.8, T4=0.02, zeta4=0.1)
    got = unheld_peaks(start, off.x0, (41.5, 2.5, 13.0, 7.5, 10.5, 20.0))
    assert got.x0[col["T4"]] == pytest.approx(1 / 13.0)
    assert [got.x0[col[k]] for k in ("T1", "T2", "T3")] == [start.x0[col[k]] for k in ("T1", "T2", "T3")]
    # modes 3 and 4 off: the slot above 6.8 Hz gives them the two lowest free peaks in order
    off2 = _four_floor_space(T1=1 / 2.7, T2=1 / 6.8, T3=0.02, T4=0.02, zeta3=0.1, zeta4=0.1)
    got = unheld_peaks(start, off2.x0, (41.5, 2.5, 13.0, 7.5, 10.5, 20.0))
    assert (got.x0[col["T3"]], got.x0[col["T4"]]) == pytest.approx((1 / 10.5, 1 / 13.0))
    # no free peak in the slot: the mode keeps the space's start; nothing off: the start itself
    got = unheld_peaks(start, off.x0, (2.5, 7.5, 10.5))
    assert got.x0 == start.x0
    assert unheld_peaks(start, start.x0, (41.5, 13.0)).x0 == start.x0


def test_stage2_repairs_a_mode_off_beside_a_roof_dof(tmp_path):
    # four storeys with a DOF on the roof (seed 7, small): the record's four highest peaks are
    # 2.5, 7.5, 13 and a spurious 41.5 Hz (where the base input is weak), its 10-Hz peak lower;
    # mode 3 takes the 13-Hz start down to 9.8 Hz and mode 4 goes off (50 Hz, fitness 0.0269),
    # and back on at the search's or the record's start it goes off again. Started at the record's
    # lowest peak above mode 3 that no mode holds (13 Hz) it comes back (measured 2.69/6.81/9.81/
    # 12.58 Hz for the frame's 2.69/6.65/9.75/12.58, fitness 0.0080); the roof DOF moves mode 2
    write_dataset(tmp_path, "four", "structure.dof", "small", 7)
    s = superstructure_data(load_processed(tmp_path, ["A"])[0])
    space, total = superstructure_search(s.rel_vel.shape[0], data=s)
    res = identify_superstructure(s.base_acc, s.rel_vel, s.rel_acc, s.dt, space, total_mass=total, runs=6, seed=1,
                                  scheduler=None)
    assert res.periods_decreasing
    assert not any(res.identification.on_bound[res.identification.space.index(f"T{i}")] for i in range(1, 5))
    np.testing.assert_allclose(res.model.frequencies_hz, BUILDINGS["four"][0].frequencies_hz, rtol=0.03)


@pytest.mark.parametrize("building,family", [("four", None), ("four", "friction.breakaway"), ("three", "sensor.offset")],
                         ids=["four declared", "four breakaway", "three offset"])
def test_stage2_repairs_its_optimum_on_shear_frames_raw_records(tmp_path, building, family):
    # records of seed 5 (test A) where the search and the first warm search end with a mode out
    # of place. Four storeys, declared effects only: mode 4 switched off (50 Hz, fitness 0.0226; in
    # another run modes 3 and 4 swapped, 12.5 and 9.8 Hz, 0.0147); with a breakaway slider: mode 3
    # parked at 2.48 Hz beside mode 1, its damping on the 10 % bound (0.065). Three storeys (Table
    # 3.5's start, 20 Hz for a 9.68-Hz mode): mode 3 switched off (0.057), and switched on at the
    # table's start it goes off again; at the record's spectral period it comes back. Before the
    # repairs the loop's base models were 12.8, 29.6 and 14.5 % off where the generator's are 6.6,
    # 6.6 and 4.5 %. Repaired (measured): frequencies within 0.25 %, fitness 0.0044, 0.0043, 0.0033
    write_dataset(tmp_path, building, family, "medium", 5)
    s = superstructure_data(load_processed(tmp_path, ["A"])[0])
    space, total = superstructure_search(s.rel_vel.shape[0], data=s)
    res = identify_superstructure(s.base_acc, s.rel_vel, s.rel_acc, s.dt, space, total_mass=total, runs=6, seed=1,
                                  scheduler=None)
    assert res.periods_decreasing
    assert_frame_recovered(res.model, BUILDINGS[building][0], shapes=lambda m: m / np.abs(m).max(axis=0))
