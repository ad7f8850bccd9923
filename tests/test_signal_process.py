"""The processing chain on the augusta-twin records, checked against truth.json.

Targets: e² ≤ 0.02 % of the adjusted vs measured base displacement,
boundary conditions met, u_res recovered, peak base velocity within 1 % of the
noise-free truth, automatic window within 0.01 s (start) / 0.2 s (end) of the
truth's motion, the two relative routes within 2 % in peak acceleration and
velocity, and plain double integration visibly wrong.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from hbis.errors import ConfigError, RecordError
from hbis.io.records import load_dataset
from hbis.io.units import G
from hbis.signal import baseline_fit, integrate, log_decrement, process_test

IDS = ["01", "04", "05", "06", "09", "10"]


@pytest.fixture(scope="module")
def twin():
    """Records, processed records and truth of the twin tests: all six from ../shared, or test 09
    alone from the bundled copy (the tests of another test then skip, :func:`need`)."""
    from conftest import twin09_path

    truth = json.loads(twin09_path("truth.json").read_text())["tests"]
    records = {r.test_id: r for r in load_dataset(twin09_path())}
    return records, {tid: process_test(r) for tid, r in records.items()}, truth


def need(twin, tid):
    """Skip unless twin test ``tid`` is available (without ../shared only 09 is)."""
    if tid not in twin[0]:
        pytest.skip(f"shared dataset not available: augusta-twin test {tid}")


@pytest.mark.parametrize("tid", IDS)
def test_base_displacement_matches_measured_channel(twin, tid):
    need(twin, tid)
    _, processed, _ = twin
    p = processed[tid]
    assert p.e2 is not None and p.e2 <= 0.02, f"e2 = {p.e2:.4f} %"


@pytest.mark.parametrize("tid", IDS)
def test_boundary_conditions_and_residual(twin, tid):
    need(twin, tid)
    records, processed, truth = twin
    p, r = processed[tid], records[tid]
    for lev, name in enumerate(p.channels):
        n = round(p.windows[name].td / p.dt)
        assert abs(p.acc[lev, 0]) < 1e-15 and abs(p.acc[lev, n]) < 1e-12, name
        assert abs(p.vel[lev, 0]) < 1e-15 and abs(p.vel[lev, n]) < 1e-12, name
        assert p.disp[lev, 0] == r.u0_m and p.disp[lev, -1] == pytest.approx(r.u_res_m, abs=1e-12)
    # the sidecar's u_res is the truth rounded to 0.1 mm
    assert p.disp[0, -1] == pytest.approx(truth[tid]["true_response"]["u_res_end_of_record_m"], abs=6e-5)
    # time 0 is t1, between two samples: every channel is the record read there and every dt on
    # (linear interpolation of the record's own samples)
    assert p.time[0] == 0
    j = np.arange(200)
    for lev, name in enumerate(p.channels):
        np.testing.assert_allclose(p.raw_acc[lev, :200], np.interp(p.t1 + j * r.dt, r.time, r.data[name]),
                                   rtol=0, atol=1e-9 * np.abs(r.data[name]).max())


@pytest.mark.parametrize("tid", IDS)
def test_peak_base_velocity_within_one_percent(twin, tid):
    need(twin, tid)
    _, processed, truth = twin
    peak = processed[tid].peaks()["GFL-25X"]["vel_mps"]
    assert peak == pytest.approx(truth[tid]["true_response"]["peak_base_velocity_mps"], rel=0.01)


@pytest.mark.parametrize("tid", IDS)
def test_peak_accelerations_within_the_noise(twin, tid):
    """Peaks of a noisy record cannot beat its noise: |error| ≤ 4σ of the channel."""
    need(twin, tid)
    _, processed, truth = twin
    p = processed[tid]
    true = truth[tid]["true_response"]["peak_abs_acc_g"]
    for name, row in p.peaks().items():
        sigma_g = truth[tid]["noise"][name]["white_rms_mg"] * 1e-3
        assert abs(row["acc_g"] - true[name]) <= 4 * sigma_g, name


@pytest.mark.parametrize("tid", IDS)
def test_automatic_window_lands_on_the_true_motion(twin, tid):
    need(twin, tid)
    _, processed, truth = twin
    p = processed[tid]
    t_rel = truth[tid]["scenario"]["t_release_s"]
    t_end = t_rel + truth[tid]["true_response"]["motion_end_after_release_s"]
    assert abs(p.t1 - t_rel) <= 0.01
    assert abs(p.t2_base - t_end) <= 0.2
    # t1 is the onset of the base motion: the end of the stick while the push load
    # drops by twice the friction force (truth's first event, ~3.5 ms after the ramp starts)
    t_slip = t_rel + truth[tid]["true_response"]["events"][0]["t"]
    assert abs(p.t1 - t_slip) <= 0.0005  # within half a sample, which no onset on a sample can be
    assert p.windows["GFL-25X"].automatic and p.windows["GFL-25X"].t2 == p.t2_base
    # floors ring on after the base sticks: they never end before it
    assert all(w.t2 >= p.t2_base for w in p.windows.values())


@pytest.mark.parametrize("tid", IDS)
def test_two_relative_routes_agree(twin, tid):
    need(twin, tid)
    _, processed, _ = twin
    for name, row in list(processed[tid].peaks().items())[1:]:
        assert row["rel_acc_g_b"] == pytest.approx(row["rel_acc_g"], rel=0.02), name
        assert row["rel_vel_mps_b"] == pytest.approx(row["rel_vel_mps"], rel=0.02), name


def test_drifts_follow_story_heights(twin):
    _, processed, _ = twin
    p = processed["09"]
    np.testing.assert_allclose(p.drift[0], p.rel_disp[1] / 4.25)
    np.testing.assert_allclose(p.drift[2], (p.rel_disp[3] - p.rel_disp[2]) / 3.0)


def test_plain_double_integration_misses_the_residual(twin):
    """Fig 2.5: raw integration gives a residual far from the measured one; the fit does not."""
    records, processed, truth = twin
    r, p = records["09"], processed["09"]
    i1 = round((p.t1 - r.time[0]) / r.dt)
    i2 = round((p.t2_base - r.time[0]) / r.dt)
    raw = r.data["GFL-25X"][i1:i2 + 1]
    u_plain = integrate(integrate(raw, r.dt), r.dt, r.u0_m)
    u_true = truth["09"]["true_response"]["u_res_end_of_record_m"]
    assert abs(u_plain[-1] - u_true) > 0.01  # off by more than 1 cm (~60 % of u_res)
    assert abs(p.disp[0, round(p.windows["GFL-25X"].td / p.dt)] - u_true) < 1e-4


def test_single_sample_end_conditions_are_what_fails(twin):
    """The literal recipe (end levels from single samples) is far worse than the robust one."""
    records, processed, _ = twin
    worst = 0.0
    for tid in records:  # all six tests with ../shared, 09 alone without
        r, p = records[tid], processed[tid]
        i1 = round((p.t1 - r.time[0]) / r.dt)
        i2 = round((p.t2_base - r.time[0]) / r.dt)
        raw = r.data["GFL-25X"][i1:i2 + 1]
        _, _, d, _ = baseline_fit(raw, r.dt, u_start=r.u0_m, u_end=r.u_res_m,
                                  a_start=raw[0], a_end=raw[-1])
        meas = r.data["X1-25"][i1:i2 + 1]
        worst = max(worst, 100 * np.sum((meas - d) ** 2) / np.sum(meas**2))
    assert worst > 5 * max(p.e2 for p in processed.values())


def test_manual_overrides_are_used_and_reported(twin):
    records, processed, _ = twin
    r, auto = records["09"], processed["09"]
    p = process_test(r, t1_s=auto.t1, t2_s=auto.t2_base + 0.3, story_heights_m=(4.0, 3.0, 3.0))
    assert p.t1 == auto.t1 and p.t2_base == pytest.approx(auto.t2_base + 0.3)
    assert not p.windows["GFL-25X"].automatic
    np.testing.assert_allclose(p.drift[0], p.rel_disp[1] / 4.0)
    with pytest.raises(RecordError, match="story heights"):
        process_test(r, story_heights_m=(4.25, 3.0))
    with pytest.raises(RecordError, match="outside the record"):
        process_test(r, t1_s=1e6)
    with pytest.raises(ConfigError, match="unknown processing option"):
        process_test(r, eps_1=0.1)


def test_damped_period_and_damping_from_the_adjusted_base_displacement(twin):
    """Table 1.2 from the processed record of test 09: T_1D between the first two positive
    peaks (u0 at release, then the second base reversal, where the base sticks for 35 ms:
    the peak may lie anywhere on that plateau) and ζ from Eq 1.1."""
    _, processed, truth = twin
    p, true = processed["09"], truth["09"]["true_response"]
    res = log_decrement(p.disp[0], p.dt, from_start=True)
    t_stick = true["base_reversal_times_after_release_s"][1]
    t_slip = min(e["t"] for e in true["events"] if e["t"] > t_stick and e["kind"].startswith("slip"))
    since_release = res.period_s + p.t1 - truth["09"]["scenario"]["t_release_s"]
    assert t_stick - 0.01 <= since_release <= t_slip + 0.01
    delta = np.log(true["u0_m"] / true["u_max_after_first_reversal_m"])
    assert res.delta == pytest.approx(delta, rel=0.01)
    # truth: ζ = 20.1 % (the real test 9 gave 20.8 %, thesis Table 1.2)
    assert res.zeta_exact == pytest.approx(delta / np.sqrt(4 * np.pi**2 + delta**2), rel=0.01)


def _superstructure_matrices(truth_all, tid):
    """M, K, C of the floors from the twin's declared modal model (K = M Σ ω²φφᵀ/M_n M)."""
    model = truth_all["declared_model"]["superstructure"]
    scale = truth_all["tests"][tid]["params"]["m_total"] / 2400.0
    M = np.diag(np.array(model["masses_t_at_2400"][1:]) * scale)
    phi = np.array(model["mode_shapes_columns"])  # rows: floors, columns: modes
    K, C = np.zeros((3, 3)), np.zeros((3, 3))
    for j in range(3):
        p = phi[:, j]
        w = 2 * np.pi * model["fixed_base_freq_hz"][j]
        P = M @ np.outer(p, p) @ M / (p @ M @ p)
        K += w**2 * P
        C += 2 * model["damping_ratio"][j] * w * P
    return M, K, C


@pytest.mark.parametrize("tid", IDS)
def test_relative_displacement_peaks_match_the_floor_equilibrium(twin, tid):
    """Reference without integration: M ü_abs + C u̇_rel + K u_rel = 0 for the floors of the
    linear superstructure, so u_rel = −K⁻¹(M ü_abs + C u̇_rel).  Over the first second (the
    strong part, Sec 2.6.1) the peaks of the integrated relative displacements must agree
    within 6 % (the reference carries the accelerometer noise, 2–4 % of the peak, unintegrated)."""
    need(twin, tid)
    from conftest import twin09_path

    truth_all = json.loads(twin09_path("truth.json").read_text())
    _, processed, _ = twin
    p = processed[tid]
    M, K, C = _superstructure_matrices(truth_all, tid)
    ref = -np.linalg.solve(K, M @ p.acc[1:] + C @ p.rel_vel[1:])
    first = slice(0, round(1.0 / p.dt))
    peak_ref = np.abs(ref[:, first]).max(axis=1)
    for rel in (p.rel_disp, p.rel_disp_filtered):
        np.testing.assert_allclose(np.abs(rel[1:, first]).max(axis=1), peak_ref, rtol=0.06)


def test_same_targets_on_the_vfriction_twins():
    """The undeclared velocity-dependent friction changes the motion, not the processing."""
    from conftest import shared_path

    folder = shared_path("augusta-twin-vfriction")
    truth = json.loads((folder / "truth.json").read_text())["tests"]
    for rec in load_dataset(folder):
        p, true = process_test(rec), truth[rec.test_id]
        t_rel = true["scenario"]["t_release_s"]
        assert p.e2 <= 0.02
        assert p.peaks()["GFL-25X"]["vel_mps"] == pytest.approx(
            true["true_response"]["peak_base_velocity_mps"], rel=0.01)
        assert abs(p.t1 - t_rel) <= 0.01
        assert abs(p.t2_base - t_rel - true["true_response"]["motion_end_after_release_s"]) <= 0.2


def test_a_record_without_motion_is_rejected_with_its_name(tmp_path):
    import gzip

    rng = np.random.default_rng(3)
    t = np.arange(0, 20, 0.001)
    rows = "\n".join(f"{ti:.3f},{x:.6g}" for ti, x in zip(t, 1e-3 * rng.standard_normal(t.size)))
    (tmp_path / "q.csv.gz").write_bytes(gzip.compress(("time,B\n" + rows).encode()))
    (tmp_path / "q.json").write_text(json.dumps({
        "test_id": "q", "kind": "release", "u0_m": 0.1, "u_res_m": 0.0,
        "channels": {"B": {"quantity": "acceleration", "unit": "g", "level": 0}}}))
    from hbis.io.records import load_test

    with pytest.raises(RecordError, match=r"q\.csv\.gz: channel 'B': no strong motion"):
        process_test(load_test(tmp_path / "q.json"), story_heights_m=())


@pytest.mark.parametrize("twin_name", ["augusta-twin-breakaway", "augusta-twin-vfriction", "augusta-twin-appendage"])
@pytest.mark.parametrize("every", [1, 4])
def test_onset_between_two_samples(twin_name, every):
    # the generator's slip onset from its truth: the ramp's start plus the stick while the push
    # falls by the friction it held and the breakaway capacity the other way, (F_f + F_s)/P0·t_r
    # (F_s = F_f, or μ_s/μ·F_f with breakaway friction). At 1 kHz within half a sample of it (the
    # breakaway's step included, which the former hinge put a sample early); every fourth sample
    # kept (250 Hz, no anti-alias filter), within half a sample too, where a hinge of a ramp alone
    # was 3–6 ms early (docs/signal.md §3.1)
    from conftest import shared_path
    from hbis.signal.window import detect_onset

    folder = shared_path(twin_name)
    truth = json.loads((folder / "truth.json").read_text())["tests"]
    for r in load_dataset(folder):
        sc = truth[r.test_id]["scenario"]
        held = sc["isolation_at_release"]
        ratio = (truth[r.test_id].get("effect") or {}).get("ratio_mu_s_over_mu", 1.0)
        t_slip = sc["t_release_s"] + (1 + ratio) * held["F_f"] / held["P0"] * sc["release_ramp_s"]
        base = r.data["GFL-25X"][::every]
        t1, _, _ = detect_onset(base, r.dt * every)
        assert abs(r.time[0] + t1 * r.dt * every - t_slip) <= 0.5 * r.dt * every, r.test_id
