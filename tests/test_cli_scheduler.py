"""``hbis identify --scheduler ADDRESS``: a run on a Dask cluster gives the serial result."""

from __future__ import annotations

import json

import pytest

from conftest import DATA
from hbis.cli import main

#: Fields of the identify JSON that are measurements of the run, not results.
TIMING = ("wall_s", "evaluations_per_s")


def _identify(capsys, scheduler: str) -> dict:
    code = main(["identify", str(DATA / "augusta-twin"), "--test", "09", "--stage", "isolation", "--runs", "1",
                 "--scheduler", scheduler, "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    result = json.loads(out)
    for key in TIMING:
        result.pop(key)
    return result


def test_identify_on_a_cluster_address_equals_sync(capsys):
    """One worker with two threads in this process, reached by its address: each generation is
    split into two chunks evaluated concurrently. CMA-ES is deterministic given the fitness
    values and each candidate's fitness does not depend on the batch it is evaluated in, so the
    result must be the same to the last bit (compared with ==), not within a tolerance."""
    distributed = pytest.importorskip("dask.distributed")
    serial = _identify(capsys, "sync")
    # the scheduler's HTTP endpoint on an ephemeral loopback port: with dashboard_address=None
    # alone it binds 8787, which a concurrent run may hold
    with distributed.LocalCluster(processes=False, n_workers=1, threads_per_worker=2, dashboard_address=None,
                                  scheduler_kwargs={"dashboard_address": "127.0.0.1:0"}) as cluster:
        assert sum(w.state.nthreads for w in cluster.workers.values()) == 2
        on_cluster = _identify(capsys, cluster.scheduler_address)
    assert on_cluster == serial
    assert serial["evaluations"] > 0 and serial["repeat"] == "1/1"
