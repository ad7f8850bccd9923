"""The probes of a round in forked processes: the same results, in order, as one after the other
(reference: the serial map and the serial diagnosis, compared to the bit)."""

import json
import os

import pytest

from hbis.engine.batch import available_cpus
from hbis.loop.forkmap import fork_map
from hbis.loop.release.diagnose import ReleaseSettings, diagnose_release_data
from hbis.loop.release.effects import release_library
from hbis.loop.release.residuals import compared_channels
from loop_injection import synthetic

MANY = len(available_cpus()) > 1 and hasattr(os, "sched_getaffinity")


def _cpus_seen(x):
    return x * x, len(os.sched_getaffinity(0))


@pytest.mark.skipif(not MANY, reason="one CPU or no affinity: the map runs in this process")
def test_fork_map_keeps_the_order_and_pins_each_child_to_one_cpu():
    out = list(fork_map(_cpus_seen, range(7)))
    assert [v for v, _ in out] == [x * x for x in range(7)]
    assert {n for _, n in out} == {1}
    assert list(fork_map(_cpus_seen, range(3), workers=1)) == [(x * x, len(available_cpus())) for x in range(3)]


@pytest.mark.skipif(not MANY, reason="one CPU: both runs would be in this process")
def test_a_diagnosis_does_not_depend_on_the_probes_processes():
    # small budgets and four candidates: the decisions, scores and parameters to the bit
    base, data, start, _ = synthetic("friction.breakaway", "medium", 3)
    names = {"breakaway_friction", "velocity_friction", "second_rubber", "offset:u_b"}
    library = [e for e in release_library(compared_channels(data[0])) if e.name in names]
    small = dict(max_rounds=1, top_k=2, probe_scan=8, probe_evaluations=40, fit_evaluations=60,
                 heldout_evaluations=40, polish_evaluations=40)
    out = []
    for workers in (1, 2):
        d = diagnose_release_data(base, data[:1], data[1:], start, library=library,
                                  settings=ReleaseSettings(workers=workers, **small))
        got = d.as_dict()
        got.pop("wall_time_s", None)
        out.append(json.dumps(got, sort_keys=True, default=str))
    assert out[0] == out[1]
