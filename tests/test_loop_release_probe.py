"""The release loop's probe of an effect the isolation ratios absorb: a Maxwell branch of the
candidate's own form, far from its null start, and a breakaway friction, injected into synthetic
tests (:mod:`loop_injection`). References: the injected model's own misfit and parameters."""

import dataclasses
import math

import numpy as np
import pytest

from hbis.identify.stage1 import IsolationParameters
from hbis.loop.release.diagnose import (
    SPREAD_DECADES,
    ReleaseSettings,
    _followed_ratios,
    _spread_points,
    _with,
    diagnose_release_data,
    fit_model,
    heldout_errors,
    probe_fit,
)
from hbis.loop.release.effects import AppliedEffect, model_effects, superstructure_scale, with_node
from loop_injection import AUGUSTA, synthetic

KAPPA, TAU = 1.0, 0.3
MAXWELL = next(e for e in model_effects() if e.name == "maxwell_rubber")


def _truth(base, train):
    """The injected model on the training test: its declared isolation and the branch."""
    tid, _, k0, k1, q, mu, _ = AUGUSTA.tests[0]
    m, n = AUGUSTA.mass_t, AUGUSTA.slider_load_kN
    effects = (AppliedEffect(superstructure_scale(), {"scale": 1.0}),
               AppliedEffect(MAXWELL, {"stiffness_ratio": KAPPA, "tau_s": TAU}))
    return fit_model(base, train, effects, {tid: IsolationParameters(k0 / m, k1 / m, q / m, mu * n / m, 0.0, m=m)},
                     max_evaluations=0)


def _branch(b):
    k_m = KAPPA * sum(g.k1 * g.count for g in b.bearings)
    return with_node(b, 0, 1e-5 * b.total_mass, k_m, 0.0, TAU * k_m)


def test_spread_points_lie_at_sizes_that_matter():
    # kappa (log, null at its lower bound 1e-5, upper 2): within the middle 80 % of
    # log10 [2e-2, 2]; tau (log, no null bound): within the middle 80 % of log10 [0.005, 5]
    pts = _spread_points(MAXWELL, 16, seed=1)
    assert pts.shape == (16, 2)
    for col, (lo, hi) in enumerate([(2.0 * 10**-SPREAD_DECADES, 2.0), (0.005, 5.0)]):
        u = (np.log10(pts[:, col]) - math.log10(lo)) / (math.log10(hi) - math.log10(lo))
        assert np.all((u >= 0.1 - 1e-12) & (u <= 0.9 + 1e-12))
        assert u.min() < 0.3 and u.max() > 0.7  # spread over the range, not bunched


def test_spread_points_of_a_narrow_strength_stay_in_its_range():
    # the highest yield ratio of the distributed rubber (log, null at its lower bound 1, upper 10)
    # spans one decade, less than SPREAD_DECADES: its points fill the middle 80 % of [1, 10]
    spread = next(e for e in model_effects() if e.name == "distributed_rubber")
    pts = _spread_points(spread, 16, seed=1)
    for col, (lo, hi) in ((1, (0.1, 1.0)), (2, (1.0, 10.0))):
        u = (np.log10(pts[:, col]) - math.log10(lo)) / (math.log10(hi) - math.log10(lo))
        assert np.all((u >= 0.1 - 1e-12) & (u <= 0.9 + 1e-12)), col


@pytest.fixture(scope="module")
def case():
    base, data, start, _ = synthetic(None, inject=_branch)
    return base, data, {t: dataclasses.replace(p, zeta=0.0) for t, p in start.items()}


def test_the_ratios_follow_a_branch_put_in_at_its_size(case):
    # the base optimum's ratios (20-30 % off the truth: they absorbed the branch) with the
    # injected branch put back: the followed ratios are the declared ones to 2 % (the record's
    # noise moves the optimum) and fit at least as well as the injected model itself
    base, data, start = case
    train = data[:1]
    tid = train[0].test_id
    neutral = (AppliedEffect(superstructure_scale(), {"scale": 1.0}),)
    absorbed = fit_model(base, train, neutral, start, max_evaluations=1200).isolation[tid]
    truth = _truth(base, train)
    declared = np.array(truth.isolation[tid].ratios[:4])
    assert np.max(np.abs(np.array(absorbed.ratios[:4]) / declared - 1)) > 0.2
    ratios, n = _followed_ratios(base, train[0], truth.effects, absorbed, seed=1)
    np.testing.assert_allclose(ratios, declared, rtol=0.02)
    followed = fit_model(base, train, truth.effects, {tid: _with(absorbed, ratios)}, max_evaluations=0)
    assert followed.total_sse <= truth.total_sse
    assert n > 0


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_spread_starts_find_a_branch_the_ratios_absorbed(case, seed):
    # the base optimum has taken the branch into k0, Q and muN (20-30 % off the truth): every
    # branch added to it at those ratios raises the misfit, so a probe from its null ends there;
    # the spread starts let the ratios follow. The probe is a screen: it must pass it clearly
    # (five times the least score that is refitted) on every seed, the refit does the rest
    # (next test). The injected model's own score is the scale of the effect
    base, data, start = case
    train = data[:1]
    neutral = (AppliedEffect(superstructure_scale(), {"scale": 1.0}),)
    base_fit = fit_model(base, train, neutral, start, max_evaluations=1200)
    truth = _truth(base, train)
    reference = 1 - truth.total_sse / base_fit.total_sse
    assert reference > 0.5  # the branch is a large effect of these records
    st = ReleaseSettings(seed=seed)
    probe = probe_fit(base, train, base_fit, base_fit.effects + (AppliedEffect(MAXWELL, MAXWELL.start()),), st)
    assert 1 - probe.total_sse / base_fit.total_sse > 5 * st.min_score


@pytest.mark.slow
def test_the_loop_names_the_branch_with_its_parameters(case):
    base, data, start = case
    d = diagnose_release_data(base, data[:1], data[1:], start, settings=ReleaseSettings(max_rounds=1))
    assert [a.effect.name for a in d.effects] == ["maxwell_rubber"], [(c.name, c.status, c.reason)
                                                                      for c in d.candidates]
    values = d.effects[0].values
    assert values["stiffness_ratio"] == pytest.approx(KAPPA, rel=0.1)
    assert values["tau_s"] == pytest.approx(TAU, rel=0.1)
    assert d.heldout_error_after < 0.6 * d.heldout_error_before
    # reference: the injected model itself on the held-out test (its isolation refitted as the
    # loop refits every model's): the loop's model within 0.1 pp of it or better
    held, _ = heldout_errors(base, _truth(base, data[:1]), data[1:], {x.test_id: start[x.test_id] for x in data[1:]})
    assert d.heldout_error_after <= np.mean([np.mean(list(e.values())) for e in held.values()]) + 0.1


def test_the_breakaway_probe_lets_the_ratios_follow():
    # the draw of the injection bench where the breakaway's plain probe scored 0.0009 (Augusta,
    # small, seed 7: mu_s/mu 1.42): at the base optimum's ratios a slider that sticks harder
    # raises the misfit whatever its size (checked here: the absorption is what is tested), while
    # the injected law with its ratios refitted removes 13 % of it. The probe must reach a tenth of
    # the misfit (five times the least refitted score) near the injected ratio
    base, data, start, truth = synthetic("friction.breakaway", "small", 7, AUGUSTA)
    train = data[:1]
    start = {t: dataclasses.replace(p, zeta=0.0) for t, p in start.items()}
    neutral = (AppliedEffect(superstructure_scale(), {"scale": 1.0}),)
    base_fit = fit_model(base, train, neutral, start, max_evaluations=1200)
    e = next(x for x in model_effects() if x.name == "breakaway_friction")
    assert "isolation" in e.interacts
    for r in (1.2, truth["mu_static_ratio"], 1.8):
        held = fit_model(base, train, base_fit.effects + (AppliedEffect(e, {"mu_static_ratio": r}),),
                         base_fit.isolation, max_evaluations=0)
        assert held.total_sse > base_fit.total_sse, r
    st = ReleaseSettings()
    probe = probe_fit(base, train, base_fit, base_fit.effects + (AppliedEffect(e, e.start()),), st)
    assert 1 - probe.total_sse / base_fit.total_sse > 5 * st.min_score
    assert probe.effects[-1].values["mu_static_ratio"] == pytest.approx(truth["mu_static_ratio"], rel=0.1)


def test_the_followed_scan_finds_one_branch_in_two_injected_ones():
    # the injection bench's Augusta medium draw of seed 3 (two Maxwell branches, kappa 0.12 in all,
    # tau 0.086 and 1.70 s: another law than the one-branch candidate), where the probe from four
    # spread starts, each run before its ratios had followed, ended at the null. Reference: the
    # one-branch candidate fitted from the injected long branch (kappa 0.12, tau 1.7 s) with a
    # refit's budget; the probe, which does not know it, must reach half of its gain
    base, data, start, truth = synthetic("rubber.viscoelastic", "medium", 3, AUGUSTA)
    train = data[:1]
    neutral = (AppliedEffect(superstructure_scale(), {"scale": 1.0}),)
    base_fit = fit_model(base, train, neutral, start, max_evaluations=1500, sigma0=0.05)
    informed = fit_model(base, train, base_fit.effects + (AppliedEffect(MAXWELL, {"stiffness_ratio": 0.12,
                                                                                   "tau_s": 1.7}),),
                         base_fit.isolation, max_evaluations=1500, sigma0=(0.05, 0.1), sigma0_effects=0.05)
    reference = 1 - informed.total_sse / base_fit.total_sse
    assert reference > 0.05
    probe = probe_fit(base, train, base_fit, base_fit.effects + (AppliedEffect(MAXWELL, MAXWELL.start()),),
                      ReleaseSettings())
    assert 1 - probe.total_sse / base_fit.total_sse > 0.5 * reference
