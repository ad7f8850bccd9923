"""CMA-ES driver: analytic optima, bounds, IPOP seeds, checkpoint/resume, Dask, bad input."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from hbis.errors import ConfigError, HbisError
from hbis.identify.cmaes import ParameterSpace, default_popsize, ipop_seeds, minimize

SPHERE_OPT = np.array([0.3, -0.2, 1.5])


def sphere(X: np.ndarray) -> np.ndarray:
    return np.sum((X - SPHERE_OPT) ** 2, axis=1)


def rosenbrock(X: np.ndarray) -> np.ndarray:
    return np.sum(100 * (X[:, 1:] - X[:, :-1] ** 2) ** 2 + (1 - X[:, :-1]) ** 2, axis=1)


def sphere_space() -> ParameterSpace:
    return ParameterSpace(("a", "b", "c"), (0.5, 0.5, 0.5), (-1, -1, -1), (2, 2, 2), 0.3)


def test_sphere_optimum_and_repeatability():
    res = minimize(sphere, sphere_space(), runs=3, seed=3, scheduler=None)
    # analytic optimum SPHERE_OPT, f = 0
    np.testing.assert_allclose(res.best_x, SPHERE_OPT, atol=1e-6)
    assert res.best_f < 1e-12
    assert str(res.repeat) == "3/3" and res.repeat.k_x == 3 and res.repeat.k_f == 3
    assert res.on_bound == (None, None, None)
    # IPOP: population doubles, seeds derived from the base seed
    p0 = default_popsize(3)
    assert [r.popsize for r in res.runs] == [p0, 2 * p0, 4 * p0]
    assert tuple(r.seed for r in res.runs) == ipop_seeds(3, 3)
    assert all(r.stop for r in res.runs)
    assert res.evaluations == sum(r.evaluations for r in res.runs)
    d = json.loads(json.dumps(res.as_dict()))
    assert d["repeat"] == "3/3" and d["parameters"]["a"] == res.best_x[0] and len(d["runs"]) == 3
    assert d["runs"][1]["popsize"] == 2 * p0 and d["error"] == res.best_f


def test_extra_starts_run_as_they_would_alone():
    # the starts share the batches of the first run; each run must be the run it is alone (same
    # population and seed), to the last bit, and the best of them is returned
    import dataclasses

    a = sphere_space()
    b = dataclasses.replace(a, x0=(-0.5, 1.5, 0.0), sigma0=0.1)
    c = dataclasses.replace(a, x0=(1.8, -0.8, 1.9), sigma0=0.6)
    opts = {"maxfevals": 300}
    together = minimize(sphere, a, runs=1, seed=4, scheduler=None, options=opts, starts=(b, c))
    alone = [minimize(sphere, sp, runs=1, seed=4, scheduler=None, options=opts).runs[0] for sp in (a, b, c)]
    assert together.runs == tuple(alone)
    assert together.best_f == min(r.f for r in alone) and together.evaluations == sum(r.evaluations for r in alone)
    with pytest.raises(ConfigError, match="starts\\[0\\]"):
        minimize(sphere, a, runs=1, scheduler=None, starts=(dataclasses.replace(a, upper=(3, 3, 3)),))


def test_rosenbrock_known_optimum():
    space = ParameterSpace(tuple("abcd"), (0, 0, 0, 0), (-2,) * 4, (2,) * 4, 0.3)
    res = minimize(rosenbrock, space, runs=2, seed=5, scheduler=None)
    # global optimum of Rosenbrock: x = (1, ..., 1), f = 0
    np.testing.assert_allclose(res.best_x, np.ones(4), atol=1e-5)
    assert res.best_f < 1e-10


def test_optimum_on_bound_is_flagged():
    # unconstrained optimum at a = -0.3, b = 0.4; the box [0, 1]^2 puts a on its lower bound
    space = ParameterSpace(("a", "b"), (0.5, 0.5), (0, 0), (1, 1), 0.3)
    res = minimize(lambda X: np.sum((X - [-0.3, 0.4]) ** 2, axis=1), space, runs=2, seed=1, scheduler=None)
    assert res.on_bound == ("lower", None)
    assert res.bound_hits == {"a": "lower"}
    assert abs(res.best["b"] - 0.4) < 1e-6
    # every evaluated candidate lies inside the box (BoundTransform)
    seen = []

    def recording(X):
        seen.append(X.copy())
        return np.sum((X - [-0.3, 0.4]) ** 2, axis=1)

    minimize(recording, space, runs=1, seed=1, scheduler=None)
    X = np.concatenate(seen)
    assert X.min() >= 0 and X.max() <= 1


def test_repeatability_judged_on_parameters():
    # two minima with equal fitness (a = ±1): runs that land on different ones repeat the fitness
    # but not the parameters
    space = ParameterSpace(("a", "b"), (0.0, 0.0), (-2, -2), (2, 2), 0.5)
    res = minimize(lambda X: (X[:, 0] ** 2 - 1) ** 2 + X[:, 1] ** 2, space, runs=6, seed=2, scheduler=None)
    signs = {np.sign(r.x[0]) for r in res.runs}
    assert signs == {-1.0, 1.0}, "both minima should be found by some run for this test to mean anything"
    assert res.repeat.k_f == 6
    assert res.repeat.k_x == sum(np.sign(r.x[0]) == np.sign(res.best_x[0]) for r in res.runs) < 6


def test_writes_nothing_in_cwd(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    minimize(sphere, sphere_space(), runs=1, seed=1, scheduler=None)
    assert os.listdir(tmp_path) == []


def test_runs_independent_of_caller_rng():
    np.random.seed(0)
    state = np.random.get_state()
    a = minimize(sphere, sphere_space(), runs=2, seed=9, scheduler=None)
    # pycma draws from NumPy's global generator; the driver leaves the caller's state untouched
    after = np.random.get_state()
    assert all(np.array_equal(x, y) for x, y in zip(state, after))

    def noisy_caller(X):  # an evaluate that consumes the global generator
        np.random.rand(7)
        return sphere(X)

    b = minimize(noisy_caller, sphere_space(), runs=2, seed=9, scheduler=None)
    assert a.runs == b.runs


class Killed(Exception):
    pass


def test_resume_after_kill_matches_uninterrupted(tmp_path):
    space = ParameterSpace(tuple("abcd"), (0, 0, 0, 0), (-2,) * 4, (2,) * 4, 0.3)
    ref = minimize(rosenbrock, space, runs=3, seed=11, scheduler=None)

    ckpt = tmp_path / "ident.ckpt"
    calls = {"n": 0}

    def dies_after_generation_7(X):
        calls["n"] += 1
        if calls["n"] > 7:
            raise Killed
        return rosenbrock(X)

    with pytest.raises(Killed):
        minimize(dies_after_generation_7, space, runs=3, seed=11, scheduler=None, checkpoint=ckpt)
    assert ckpt.exists()
    resumed_calls = {"n": 0}

    def counting(X):
        resumed_calls["n"] += 1
        return rosenbrock(X)

    res = minimize(counting, space, runs=3, seed=11, scheduler=None, checkpoint=ckpt)
    assert res.best_x == ref.best_x  # bitwise
    assert res.best_f == ref.best_f
    assert res.runs == ref.runs
    # it resumed (generations 1-7 were not evaluated again), it did not start over
    assert resumed_calls["n"] == max(r.iterations for r in ref.runs) - 7
    # a finished checkpoint returns the result without evaluating
    again = minimize(counting, space, runs=3, seed=11, scheduler=None, checkpoint=ckpt)
    assert again.runs == ref.runs and resumed_calls["n"] == max(r.iterations for r in ref.runs) - 7
    # a checkpoint of other arguments is refused
    with pytest.raises(ConfigError, match="other arguments"):
        minimize(rosenbrock, space, runs=3, seed=12, scheduler=None, checkpoint=ckpt)


def test_dask_client_gives_the_same_result():
    distributed = pytest.importorskip("dask.distributed")
    ref = minimize(sphere, sphere_space(), runs=2, seed=4, scheduler=None)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        res = minimize(sphere, sphere_space(), runs=2, seed=4, scheduler=client)
        by_address = minimize(sphere, sphere_space(), runs=2, seed=4, scheduler=cluster.scheduler_address)
    assert res.runs == ref.runs
    assert by_address.runs == ref.runs


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(lower=(0, 5), upper=(1, 5)), "'b': lower bound 5.0 is not below upper bound 5.0"),
        (dict(lower=(0, 6), upper=(1, 5)), "'b': lower bound 6.0 is not below"),
        (dict(x0=(0.5, 7)), "'b': start point 7.0 is outside its bounds"),
        (dict(x0=(np.nan, 1)), "'a'.*must all be finite"),
        (dict(upper=(np.inf, 5)), "'a'.*must all be finite"),
        (dict(x0=(0.5,)), "x0 has 1 entries, expected 2"),
        (dict(sigma0=1.5), "'a': sigma0 1.5 must be in"),
        (dict(names=("a", "a")), "repeated parameter names"),
        (dict(units=("t",)), "units has 1 entries"),
    ],
)
def test_bad_space(kwargs, message):
    base = dict(names=("a", "b"), x0=(0.5, 2), lower=(0, 0), upper=(1, 5), sigma0=0.2)
    with pytest.raises(ConfigError, match=message):
        ParameterSpace(**{**base, **kwargs})


def test_bad_driver_arguments():
    space = sphere_space()
    with pytest.raises(ConfigError, match="set by the driver"):
        minimize(sphere, space, runs=1, scheduler=None, options={"seed": 3})
    with pytest.raises(ConfigError, match="unknown pycma options"):
        minimize(sphere, space, runs=1, scheduler=None, options={"maxiterr": 3})
    with pytest.raises(ConfigError, match="runs must be"):
        minimize(sphere, space, runs=0, scheduler=None)
    with pytest.raises(ConfigError, match="shape"):
        minimize(lambda X: np.zeros(len(X) + 1), space, runs=1, scheduler=None)
    with pytest.raises(HbisError, match="non-finite"):
        minimize(lambda X: np.full(len(X), np.nan), space, runs=1, scheduler=None)
    with pytest.raises(ConfigError, match="scheduler"):
        minimize(sphere, space, runs=1, scheduler=3.5)


def test_cross_test_statistics_table_3_3():
    from hbis.identify.stats import cross_test_statistics

    # Table 3.3, tests 1, 3, 4, 10, 9, 8, 5, 6
    names = ("m", "k0", "k1", "Q", "mu")
    values = np.array([
        [2226, 3269, 700, 28.8, 0.77],
        [2326, 2794, 834, 29.1, 0.96],
        [2282, 2728, 683, 31.6, 0.83],
        [2400, 2127, 600, 39.5, 1.15],
        [2400, 2116, 600, 40.2, 1.13],
        [2373, 2013, 701, 34.8, 1.30],
        [2387, 2093, 616, 41.8, 1.23],
        [2400, 2041, 600, 44.0, 1.33],
    ])
    s = cross_test_statistics(names, values)
    # printed avg 2349, 2398, 667, 36.2, 1.09; st.d. 66, 470, 82, 5.9, 0.21; c.o.v. 3, 20, 12, 16, 20 %
    assert np.all(np.abs(np.array(s.mean) - [2349, 2398, 667, 36.2, 1.09]) <= [0.5, 0.5, 0.5, 0.05, 0.005])
    # sample std (ddof 1). The inputs are printed to half a unit h, which moves a sample std by
    # at most h sqrt(n/(n-1)); plus the printed std's own rounding h (measured: m 65.4 vs 66,
    # k1 81.5 vs 82)
    h = np.array([0.5, 0.5, 0.5, 0.05, 0.005])
    assert np.all(np.abs(np.array(s.std) - [66, 470, 82, 5.9, 0.21]) <= h + h * np.sqrt(8 / 7))
    # c.o.v.: the same input rounding propagated through std/mean, plus half a printed percent
    mean, std = np.array(s.mean), np.array(s.std)
    dcov = 100 * (h * np.sqrt(8 / 7) / mean + std * h / mean**2) + 0.5
    assert np.all(np.abs(100 * np.array(s.cov) - [3, 20, 12, 16, 20]) <= dcov)
    with pytest.raises(ConfigError, match="at least 2"):
        cross_test_statistics(names, values[:1])


def test_repeatability_counts_by_hand():
    from hbis.identify.stats import repeatability

    xs = np.array([[100.0, 0.0], [100.4, 1e-9], [101.0, 0.0], [100.0, 0.5]])
    fs = np.array([1.000, 1.004, 1.000, 1.5])
    r = repeatability(xs, fs, scale=np.array([50.0, 1.0]), tol_x=0.005, tol_f=0.01)
    # run 0 best; run 1: |0.4|/100 = 0.4 % <= 0.5 %, second parameter ~0 judged on the range;
    # run 2: 1 % > 0.5 % (fitness equal); run 3: second parameter 0.5 of range 1 (and f off by 50 %)
    assert (r.n, r.k_x, r.k_f, r.k) == (4, 2, 3, 2)
    assert str(r) == "2/4"


def test_log_scaled_parameters():
    space = ParameterSpace(("T", "k"), (0.05, 5.0), (0.02, 1.0), (1.0, 10.0), 0.2, log_scale=(True, False))
    # normalised coordinates: log for T (0.02 -> 0, 1 -> 1, sqrt(0.02) -> 0.5), linear for k
    np.testing.assert_allclose(space.to_unit([np.sqrt(0.02), 5.5]), [0.5, 0.5], rtol=1e-12)
    np.testing.assert_allclose(space.from_unit(space.to_unit([0.0731, 2.5])), [0.0731, 2.5], rtol=1e-12)
    assert space.from_unit([0.0, 0.0])[0] >= 0.02 and space.from_unit([1.0, 1.0])[0] <= 1.0
    # optimum at T = 0.03 (near the bottom of a 50x range), k = 7
    res = minimize(lambda X: np.log(X[:, 0] / 0.03) ** 2 + (X[:, 1] - 7) ** 2, space, runs=1, seed=1, scheduler=None)
    np.testing.assert_allclose(res.best_x, [0.03, 7.0], rtol=1e-6)
    with pytest.raises(ConfigError, match="'k': log-scaled, so its lower bound -1.0 must be > 0"):
        ParameterSpace(("T", "k"), (0.05, 5.0), (0.02, -1.0), (1.0, 10.0), log_scale=(True, True))
    with pytest.raises(ConfigError, match="log_scale has 1 entries"):
        ParameterSpace(("T", "k"), (0.05, 5.0), (0.02, 1.0), (1.0, 10.0), log_scale=(True,))


def test_local_sensitivity_finds_the_trade_off():
    from hbis.identify.stats import local_sensitivity

    space = ParameterSpace(("x", "y", "w"), (0.5, 0.5, 0.5), (0, 0, 0), (2, 2, 1))
    # x and y trade against each other (only x + y is well determined); w is well determined.
    # In normalised coordinates z = x/2, y/2, w: f = 4 (z_x + z_y - 0.5)^2 + 4e-4 (z_x - z_y)^2 + (w - 0.3)^2
    def f(X):
        return (X[:, 0] + X[:, 1] - 1) ** 2 + 1e-4 * (X[:, 0] - X[:, 1]) ** 2 + (X[:, 2] - 0.3) ** 2

    s = local_sensitivity(f, space, (0.5, 0.5, 0.3))
    # exact Hessian in z: [[8 + 8e-4, 8 - 8e-4, 0], [8 - 8e-4, 8 + 8e-4, 0], [0, 0, 2]]
    np.testing.assert_allclose(s.hessian, [[8.0008, 7.9992, 0], [7.9992, 8.0008, 0], [0, 0, 2]], atol=1e-6)
    np.testing.assert_allclose(s.eigenvalues, [1.6e-3, 2.0, 16.0], rtol=1e-6)
    assert s.weak_directions(ratio=1e-3) == ("+0.71 x -0.71 y",)
    # a point on a bound: the stencil moves inside, every evaluated point is feasible
    seen = []
    local_sensitivity(lambda X: seen.append(X) or f(X), space, (0.0, 1.0, 1.0))
    assert seen[0].min() >= 0 and seen[0][:, 2].max() <= 1


def test_default_threads_and_local_processes_give_the_same_result():
    # the default scheduler (Dask threads in this process) and a LocalCluster of worker
    # processes, started and closed by the call
    pytest.importorskip("dask.distributed")
    ref = minimize(sphere, sphere_space(), runs=2, seed=4, scheduler=None)
    assert minimize(sphere, sphere_space(), runs=2, seed=4).runs == ref.runs
    assert minimize(sphere, sphere_space(), runs=2, seed=4, scheduler="processes").runs == ref.runs


def test_runs_equal_pycmas_own_bounded_runs_to_the_last_bit():
    # independent reference: pycma's CMAEvolutionStrategy with its BoundTransform handler on the
    # unit box, told the phenotypes one candidate at a time (what the driver does in bulk); the
    # optimum sits near a bound so that the transform and pycma's std cap both act
    cma = pytest.importorskip("cma")
    space = ParameterSpace(("a", "b", "c"), (0.5, 0.9, 0.2), (0.0, 0.0, 0.0), (1.0, 1.0, 1.0), sigma0=0.3)

    def f(X):
        X = np.atleast_2d(X)
        return ((X - np.array([0.99, 0.97, 0.3])) ** 2).sum(1) + 0.2 * np.sin(9 * X).sum(1)

    got = minimize(f, space, runs=1, seed=5, scheduler=None)
    opts = {"bounds": [0.0, 1.0], "BoundaryHandler": cma.BoundTransform, "popsize": default_popsize(3),
            "seed": np.nan, "randn": np.random.RandomState(ipop_seeds(5, 1)[0]).randn, "verbose": -9,
            "verb_log": 0, "verb_disp": 0, "CMA_stds": [1.0, 1.0, 1.0]}
    es = cma.CMAEvolutionStrategy(list(space.to_unit(space.x0)), 0.3, opts)
    while not es.stop():
        X = es.ask()
        es.tell(X, f(space.from_unit(np.asarray(X))).tolist())
    assert got.runs[0].iterations == es.result.iterations
    assert got.best_f == es.result.fbest
    np.testing.assert_array_equal(got.best_x, space.from_unit(np.asarray(es.result.xbest)))


def test_importing_the_identification_loads_neither_pycma_nor_pyplot():
    # pycma's cma.s imports matplotlib.pyplot; the driver imports pycma when a search starts
    import subprocess
    import sys

    code = ("import sys, hbis.identify.cmaes, hbis.identify.stage1; "
            "print([m for m in ('cma', 'matplotlib.pyplot') if m in sys.modules])")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def test_batches_are_chunked_per_dask_thread():
    # one worker with two threads: a batch goes out as two chunks (it was one per worker), and
    # the runs do not change
    distributed = pytest.importorskip("dask.distributed")
    ref = minimize(sphere, sphere_space(), runs=2, seed=4, scheduler=None)
    sizes = []

    def recording(X):
        sizes.append(len(X))
        return sphere(X)

    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None,
                                  scheduler_kwargs={"dashboard_address": "127.0.0.1:0"}) as cluster, \
            distributed.Client(cluster) as client:
        res = minimize(recording, sphere_space(), runs=2, seed=4, scheduler=client)
    assert res.runs == ref.runs
    first = default_popsize(3) + 2 * default_popsize(3)  # both runs' first generation
    assert sorted(sizes[:2]) == [first // 2, first - first // 2]


def test_local_scheduler_uses_dasks_thread_count():
    import dask

    from hbis.identify.cmaes import _Evaluator

    with dask.config.set(num_workers=3), _Evaluator(sphere, "local") as evaluator:
        assert evaluator.n_threads == 3
    with _Evaluator(sphere, None) as evaluator:
        assert evaluator.n_threads == 1


def test_processes_scheduler_takes_no_fixed_port(monkeypatch):
    # distributed's scheduler always serves HTTP; asked for no dashboard, it would still bind
    # port 8787 on every interface (distributed 2026.11), so the driver puts it on an ephemeral
    # loopback port
    distributed = pytest.importorskip("dask.distributed")
    made = []
    real = distributed.LocalCluster

    def spy(*args, **kwargs):
        kwargs["n_workers"] = 1  # one worker process is enough to see the ports
        made.append(real(*args, **kwargs))
        return made[-1]

    monkeypatch.setattr(distributed, "LocalCluster", spy)
    ref = minimize(sphere, sphere_space(), runs=1, seed=4, scheduler=None)
    assert minimize(sphere, sphere_space(), runs=1, seed=4, scheduler="processes").runs == ref.runs
    (cluster,) = made
    http = cluster.scheduler.http_server
    assert http.address == "127.0.0.1" and http.port != 8787
