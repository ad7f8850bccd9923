"""Device-test mode: every model against a closed-form case (tolerances stated per test)."""

import numpy as np
import pytest

from hbis.errors import ConfigError
from hbis.loop.device_models import (
    DeviceInput,
    bouc_wen_force,
    coulomb_force,
    dahl_force,
    device_force,
    element_force,
    iwan_elements,
    lugre_force,
)

DT = 1 / 1024


def triangle(peaks, step=1e-5):
    """Piecewise-linear stroke through 0 and the given peaks [m] with a fixed step."""
    pts = [0.0, *peaks]
    return np.concatenate([[0.0]] + [np.linspace(a, b, max(int(abs(b - a) / step), 1) + 1)[1:]
                                     for a, b in zip(pts[:-1], pts[1:])])


def test_coulomb_is_the_sign_of_the_stroke_increment_and_holds_in_stick():
    u = np.concatenate([np.linspace(0, 1e-2, 50), np.full(20, 1e-2), np.linspace(1e-2, -1e-2, 80)])
    F = coulomb_force(u, 3.0, 5.0)[0]
    du = np.diff(u, prepend=u[0])
    expect = np.zeros_like(u)
    last = 0.0
    for k, d in enumerate(du):  # set-valued law: stick keeps the previous force
        last = 3.0 if d > 0 else -5.0 if d < 0 else last
        expect[k] = last
    assert np.array_equal(F, expect)
    assert np.all(F[50:70] == 3.0)  # stick at the top: still on the positive level, not sign(0) = 0


def test_single_element_is_elastic_perfectly_plastic_exactly():
    k, fp, fn = 2000.0, 3.0, 5.0
    u = triangle([0.01, -0.01, 0.004])
    F = element_force(u, [[k]], [[fp]], [[fn]])[0]
    # closed form of the elastic-perfectly-plastic slider by legs
    expect, p = np.empty_like(u), 0.0
    for i, x in enumerate(u):
        f = k * (x - p)
        if f > fp:
            p = x - fp / k
        elif f < -fn:
            p = x + fn / k
        expect[i] = np.clip(f, -fn, fp)
    np.testing.assert_allclose(F, expect, rtol=0, atol=1e-12)
    i_top = int(np.argmax(u))
    assert F[i_top] == pytest.approx(fp, abs=1e-12)
    # after the reversal the force falls with slope k until it reaches -fn
    s = u[i_top] - u[i_top:i_top + 100]
    np.testing.assert_allclose(F[i_top:i_top + 100], np.maximum(fp - k * s, -fn), atol=1e-12)


def test_backlash_transmits_nothing_inside_the_gap():
    k, g = 1000.0, 0.002
    u = triangle([0.006, -0.006])
    F = element_force(u, [[k]], [[50.0]], [[50.0]], gap=g)[0]  # strong slider: elastic with dead zone
    expect = k * np.where(u > g, u - g, np.where(u < -g, u + g, 0.0))
    np.testing.assert_allclose(F, expect, atol=1e-12)


def test_iwan_transition_after_reversal_is_the_masing_curve():
    fp, fn, delta, q = 4.0, 6.0, 0.01, 0.7
    k, f_pos, f_neg = iwan_elements(fp, fn, delta, q)
    u = triangle([0.03, -0.01])  # full slip at the top, then a reversal of 0.04
    F = element_force(u, k, f_pos, f_neg)[0]
    i_top = int(np.argmax(u))
    assert F[i_top] == pytest.approx(fp, rel=1e-12)
    s = u[i_top] - u[i_top:]
    n = k.shape[1]
    d = delta * np.arange(1, n + 1) / n
    w = (f_pos / fp)[0]
    expect = fp - (fp + fn) * np.sum(w[None, :] * np.minimum(s[:, None] / d[None, :], 1.0), axis=1)
    np.testing.assert_allclose(F[i_top:], expect, atol=1e-10)
    assert F[-1] == pytest.approx(-fn, rel=1e-12)  # fully slipping after δ


def test_breakaway_peaks_at_r_times_the_kinetic_force_then_drops():
    k, fp, r = 1000.0, 2.0, 1.5
    u = triangle([0.01])
    F = element_force(u, [[k]], [[fp]], [[fp]], breakaway_ratio=r)[0]
    assert F.max() == pytest.approx(r * fp, abs=k * 1e-5)  # within one 10-µm stroke step of the peak
    assert F[-1] == pytest.approx(fp, abs=1e-12)
    np.testing.assert_allclose(F[u < r * fp / k - 1e-9], k * u[u < r * fp / k - 1e-9], atol=1e-12)


def test_bouc_wen_n1_loading_branch_closed_form():
    uy = 0.004
    u = np.linspace(0, 0.02, 200)  # 100 µm steps, 1/40 of u_y: RK4 sub-steps of 0.05 u_y
    F = bouc_wen_force(u, 5.0, 5.0, uy, 1.0, 0.5)[0]
    np.testing.assert_allclose(F, 5.0 * (1 - np.exp(-u / uy)), rtol=1e-7, atol=1e-9)


def test_smooth_cores_start_from_their_initial_state():
    uy, z0 = 0.004, -0.6
    u = np.linspace(0, 0.02, 200)
    F = bouc_wen_force(u, 5.0, 5.0, uy, 1.0, 0.5, z0=z0)[0]
    # n = 1, β = 0.5, loading from z0 < 0: dz/du = 1/u_y until z = 0, then (1 − z)/u_y
    z = np.where(u < -z0 * uy, z0 + u / uy, 1 - np.exp(-(u + z0 * uy) / uy))
    # the RK4 step across z = 0 (where the rate law switches branch) is first order: 1e-5 of F_a
    np.testing.assert_allclose(F, 5.0 * z, rtol=0, atol=5e-5)
    y = dahl_force(u, 4.0, 4.0, 3000.0, 1.0, z0=0.5)[0] / 4.0
    np.testing.assert_allclose(y, 1 - 0.5 * np.exp(-3000.0 * u / 4.0), atol=1e-12)
    still = lugre_force(np.zeros(5), DT, 3.0, 3.0, 5000.0, 2.0, 1.0, 0.1, z0=0.4)[0]
    np.testing.assert_allclose(still, 0.4 * 3.0, rtol=1e-12)  # no motion: the bristles hold their force


def test_bouc_wen_converged_at_the_sampling_rate():
    t = np.arange(0, 2, DT)
    u = 0.01 * np.sin(2 * np.pi * t)
    t2 = np.arange(0, 2, DT / 4)
    F1 = bouc_wen_force(u, 5.0, 7.0, 0.002, 2.5, 0.7)[0]
    F4 = bouc_wen_force(np.interp(t2, t, u), 5.0, 7.0, 0.002, 2.5, 0.7)[0][::4]
    assert np.max(np.abs(F1 - F4)) < 1e-6 * 7.0


def test_lugre_constant_velocity_closed_form():
    s0, s1, fc, v = 5000.0, 2.0, 3.0, 0.05
    t = np.arange(0, 0.05, DT)
    F = lugre_force(v * t, DT, fc, fc, s0, s1, 1.0, 0.1)[0]
    a = s0 * v / fc
    z = (fc / s0) * (1 - np.exp(-a * t))
    zdot = (z[1:] - z[:-1]) / DT  # the kernel's step-averaged bristle rate
    np.testing.assert_allclose(F[1:], s0 * z[1:] + s1 * zdot, rtol=1e-10)


@pytest.mark.parametrize("alpha", [1.0, 2.0, 0.5])
def test_dahl_loading_branch_closed_form(alpha):
    sigma, fa = 3000.0, 4.0
    u = np.linspace(0, 0.01, 301)
    y = dahl_force(u, fa, fa, sigma, alpha)[0] / fa
    x = sigma * u / fa
    if alpha == 1.0:
        expect = 1 - np.exp(-x)
    elif alpha == 2.0:
        expect = 1 - 1 / (1 + x)
    else:  # w^(1/2) = 1 - x/2 until w reaches 0
        expect = 1 - np.maximum(1 - x / 2, 0) ** 2
    np.testing.assert_allclose(y, expect, atol=1e-12)


def test_device_force_terms_add_up():
    t = np.arange(0, 1, DT)
    u = 0.004 * t  # constant velocity: Coulomb level plus viscous, spring and offset exactly
    inp = DeviceInput(u, DT, {"a": np.sin(t)})
    F = device_force({"F_pos_kN": 2.0, "F_neg_kN": 3.0, "c_kNs_per_m": 100.0, "k_par_kN_per_m": 50.0,
                      "offset_kN": 0.25, "gain_a": 0.5}, inp)[0]
    np.testing.assert_allclose(F[1:], (2.0 + 100 * 0.004 + 50 * u + 0.25 + 0.5 * np.sin(t))[1:], rtol=1e-12)
    lagged = device_force({"F_pos_kN": 2.0, "F_neg_kN": 3.0, "k_par_kN_per_m": 50.0, "lag_s": 3 * DT}, inp)[0]
    np.testing.assert_allclose(lagged[4:], (2.0 + 50 * u)[1:-3], rtol=1e-12)


def test_device_force_rejects_mixed_cores_and_unknown_parameters():
    inp = DeviceInput(np.linspace(0, 1e-3, 10), DT)
    with pytest.raises(ConfigError, match="several cores"):
        device_force({"F_pos_kN": 1, "F_neg_kN": 1, "transition_m": 0.001, "bw_uy_m": 0.01, "bw_n": 1,
                      "bw_beta": 0.5}, inp)
    with pytest.raises(ConfigError, match="unknown parameter"):
        device_force({"F_pos_kN": 1, "F_neg_kN": 1, "mu": 0.1}, inp)
    with pytest.raises(ConfigError, match="required"):
        device_force({"F_pos_kN": 1}, inp)
    with pytest.raises(ConfigError, match="measured input"):
        device_force({"F_pos_kN": 1, "F_neg_kN": 1, "gain_b": 1.0}, inp)


SMOOTH_WITH_GAP = {
    "dahl": lambda u, **kw: dahl_force(u, 3.0, 4.0, 3000.0, 0.7, **kw),
    "bouc_wen": lambda u, **kw: bouc_wen_force(u, 3.0, 4.0, 0.002, 1.5, 0.5, **kw),
    "lugre": lambda u, **kw: lugre_force(u, 0.01, 3.0, 4.0, 3000.0, 0.0, 1.0, 0.1, **kw),
}


@pytest.mark.parametrize("core", sorted(SMOOTH_WITH_GAP))
def test_smooth_core_behind_a_backlash_is_the_core_shifted_by_the_dead_zone(core):
    """Independent reference: the core without backlash driven by the stroke minus the dead zone
    crossed so far (loading from the gap's centre: u − g; after a reversal at u_r, the force
    reaches 0 at some u_0, stays 0 down to u_0 − 2g, then follows the unloaded core from there)."""
    law = SMOOTH_WITH_GAP[core]
    g = 0.002
    up = np.linspace(0.0, 0.02, 2001)  # steps of 10 µm
    F = law(up, gap_m=g)[0]
    ref = law(np.maximum(up - g, 0.0))[0]
    np.testing.assert_allclose(F, ref, atol=1e-12)  # first loading: exact shift
    down = 0.02 - np.linspace(0.0, 0.04, 4001)[1:]
    F2 = law(np.concatenate([up, down]), gap_m=g)[0][up.size:]
    i0 = int(np.flatnonzero(F2 <= 0.0)[0])  # the core has unloaded
    flat = np.flatnonzero(np.abs(F2) < 1e-12)
    inside = flat[(flat >= i0)]
    width = down[inside[0]] - down[inside[-1]]
    assert width == pytest.approx(2 * g, abs=2e-5)  # the dead zone, to two samples of 10 µm
    assert np.all(np.abs(F2[i0:inside[-1] + 1]) < 1e-12)  # nothing transmitted in the gap
    # after the gap: the core loaded from 0, to within one step's stiffness change (10 µm · k)
    j = inside[-1] + 1
    seg = down[j - 1:]
    ref2 = law(seg[0] - seg)[0]  # the unloaded core pushed the other way (sign mirrored below)
    assert np.all(F2[j:] < 0)
    assert np.max(np.abs(-F2[j:] / 4.0 - ref2[1:] / 3.0)) < 0.02  # normalised branch, one step of slack


def test_backlash_state_spans_every_consistent_initial_state():
    from hbis.loop.device_models import backlash_state

    assert backlash_state(0.5, 0.002) == (0.001, 0.0)
    assert backlash_state(1.5, 0.002) == (0.002, 0.5)
    assert backlash_state(-2.0, 0.002) == (-0.002, -1.0)
    # the kernel starts from it: s0 = 1.5 gives z = 0.5 at once, F = 0.5 F_pos
    F = dahl_force(np.zeros(5), 3.0, 4.0, 3000.0, 1.0, gap_m=0.002, s0=1.5)[0]
    np.testing.assert_allclose(F, 1.5)


def test_backlash_composes_with_every_core_through_device_force():
    u = triangle([0.01, -0.01, 0.01])
    inp = DeviceInput(u, DT)
    base = {"F_pos_kN": 3.0, "F_neg_kN": 4.0}
    for extra in ({}, {"transition_m": 0.002}, {"bw_uy_m": 0.001, "bw_n": 1.0, "bw_beta": 0.5},
                  {"dahl_sigma_kN_per_m": 3000.0, "dahl_alpha": 1.0},
                  {"lugre_sigma0_kN_per_m": 3000.0, "lugre_sigma1_kNs_per_m": 0.0, "lugre_fs_ratio": 1.0,
                   "lugre_vs_m_per_s": 0.1}):
        F0 = device_force({**base, **extra}, inp)[0]
        Fg = device_force({**base, **extra, "gap_m": 0.0}, inp)[0]
        # null value: the model unchanged (Bouc–Wen: its RK4 sub-steps restart where z crosses 0,
        # so to its stated accuracy, 1e-6 of the force)
        tol = 1e-6 * np.max(np.abs(F0)) if "bw_uy_m" in extra else 1e-9
        np.testing.assert_allclose(Fg, F0, atol=tol, err_msg=str(extra))
        F = device_force({**base, **extra, "gap_m": 0.001}, inp)[0]
        assert np.sum(np.abs(F) < 1e-12) > np.sum(np.abs(F0) < 1e-12) + 100, extra  # a dead zone appears
