"""The release loop on a rubber of three yield displacements (another form than either rubber
candidate), on the second synthetic building (:mod:`loop_injection`). Reference: the injected
model itself, its held-out test refitted as the loop refits every model."""

import pytest

from hbis.loop.release.diagnose import ReleaseSettings, diagnose_release_data
from loop_injection import LIGHT, injected_heldout, synthetic

FAMILY, SIZE, SEED = "rubber.smooth_hysteresis", "medium", 3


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
    reference = injected_heldout(FAMILY, SIZE, SEED, LIGHT, base, data, start)
    assert reference < d.heldout_error_before - 1.0  # the effect is large on these records
    assert d.heldout_error_before - d.heldout_error_after >= 0.75 * (d.heldout_error_before - reference)
