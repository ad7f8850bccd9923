"""The release loop on a rubber of three yield displacements (another form than either rubber
candidate), on the second synthetic building (:mod:`loop_injection`). Reference: the injected
model itself, its held-out test refitted as the loop refits every model."""

import numpy as np
import pytest

from hbis.identify.stage1 import IsolationParameters
from hbis.loop.release.diagnose import ReleaseSettings, diagnose_release_data, fit_model, heldout_errors
from hbis.loop.release.effects import AppliedEffect, ReleaseEffect, superstructure_scale
from loop_injection import FAMILIES, LIGHT, synthetic

FAMILY, SIZE, SEED = "rubber.smooth_hysteresis", "medium", 3


def _injected_heldout(base, data, start):
    """Held-out error [%] of the injected model: the training test at its declared isolation with
    the three groups, the held-out test's isolation refitted from the loop's start."""
    inject, _ = FAMILIES[FAMILY](np.random.default_rng(SEED), SIZE)  # synthetic's first draws
    truth = ReleaseEffect("injected", FAMILY, "the injected rubber groups", (), augment=lambda b, _v: inject(b))
    tid, _, k0, k1, q, mu, _ = LIGHT.tests[0]
    m, n = LIGHT.mass_t, LIGHT.slider_load_kN
    fit = fit_model(base, data[:1], (AppliedEffect(superstructure_scale(), {"scale": 1.0}), AppliedEffect(truth, {})),
                    {tid: IsolationParameters(k0 / m, k1 / m, q / m, mu * n / m, 0.0, m=m)}, max_evaluations=0)
    held, _ = heldout_errors(base, fit, data[1:], {d.test_id: start[d.test_id] for d in data[1:]})
    return float(np.mean([np.mean(list(e.values())) for e in held.values()]))


@pytest.mark.slow
def test_a_spread_of_yield_displacements_is_named_where_one_second_group_fails():
    # 33 % of the rubber in two groups yielding at 0.27 and 3.6 times the rest: a second group
    # fitted on the larger push is a chord of that backbone that raises the smaller push's
    # held-out error (measured 8.24 -> 9.65 %, nothing was added); the spread of yields must be
    # named and remove at least three quarters of what the injected model itself removes
    base, data, start, truth = synthetic(FAMILY, SIZE, SEED, LIGHT)
    d = diagnose_release_data(base, data[:1], data[1:], start, settings=ReleaseSettings(max_rounds=1))
    assert [a.effect.name for a in d.effects] == ["distributed_rubber"], [(c.name, c.status, c.reason)
                                                                          for c in d.candidates]
    assert d.effects[0].effect.family == FAMILY
    reference = _injected_heldout(base, data, start)
    assert reference < d.heldout_error_before - 1.0  # the effect is large on these records
    assert d.heldout_error_before - d.heldout_error_after >= 0.75 * (d.heldout_error_before - reference)
