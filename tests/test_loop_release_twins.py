"""The release-test loop on the public twins: each names the family of its undeclared effect with
the truth's parameters (truth.json), the exported model reruns from its file, the declared-only
twin gets nothing through the command, and a twin sampled at 250 Hz starts from a stage 1 that
was searched again."""

import gzip
import json

import numpy as np
import pytest

from conftest import shared_path
from hbis.cli import main
from hbis.config import load_config
from hbis.identify.datasets import isolation_data, load_processed
from hbis.loop.release.diagnose import diagnose_release, identify_base
from hbis.loop.release.export import config_errors, model_configs
from loop_injection import no_negative_probe


#: Public twins and the family of their undeclared effect (the appendage twin, whose stage-2 modes
#: absorb the appendage, is not found today: docs/loop_release.md).
TWINS = {
    "augusta-twin-vfriction": "friction.velocity",
    "augusta-twin-breakaway": "friction.breakaway",
}


@pytest.fixture(scope="module", params=sorted(TWINS))
def twin(request):
    folder = shared_path(request.param)
    truth = json.loads((folder / "truth.json").read_text())
    return request.param, diagnose_release(folder, progress=False), truth


@pytest.mark.slow
def test_twin_names_its_family_and_cuts_the_heldout_error(twin):
    name, d, truth = twin
    assert d.effects and d.effects[0].effect.family == TWINS[name], [(c.name, c.score, c.reason) for c in d.candidates]
    before, after = d.heldout_error_before, d.heldout_error_after
    assert after <= 0.85 * before and before - after >= 1.0, (before, after)
    no_negative_probe(d)


@pytest.mark.slow
def test_twin_parameters_against_the_truth(twin):
    name, d, truth = twin
    effect = d.effects[0]
    v = effect.values
    if name == "augusta-twin-vfriction":
        u = truth["undeclared_effect"]
        for iso in d.final.isolation.values():
            mu_max = iso.muN_m * iso.m / iso.N
            found = {"mu_max": mu_max, "mu_min": v["mu_min_ratio"] * mu_max, "v_ref": v["v_ref_mps"]}
            for k, x in found.items():
                assert abs(x / u[k] - 1) <= 0.25, (k, x, u[k])
        (held,) = d.heldout_before
        for ch in ("u_b", "v_b"):
            assert d.heldout_after[held][ch] <= 0.5 * d.heldout_before[held][ch], ch
    else:
        (ratio,) = {t["effect"]["ratio_mu_s_over_mu"] for t in truth["tests"].values()}
        assert abs(v["mu_static_ratio"] / ratio - 1) <= 0.25, v


@pytest.mark.slow
def test_twin_model_reruns_from_its_config_file(twin, tmp_path):
    # the exported config, simulated by the single-run engine (not the loop's batched path) and
    # read through its [[sensors]], gives the loop's own after-error to 0.1 pp on every test
    name, d, _ = twin
    tests = [*d.final.isolation, *d.heldout_isolation]
    data = {pr.test_id: isolation_data(pr) for pr in load_processed(shared_path(name), tests)}
    after = {**d.final.errors, **d.heldout_after}
    for t, texts in model_configs(d, data).items():
        path = tmp_path / f"{t}.toml"
        path.write_text(texts["final"])
        errors = config_errors(load_config(path), data[t])
        assert np.mean(list(errors.values())) == pytest.approx(np.mean(list(after[t].values())), abs=0.1), t


@pytest.mark.slow
def test_twin_without_missing_effect_gets_nothing_through_the_cli(tmp_path, capsys):
    # the command a user runs: strict JSON, nothing added, the split echoed, each test's model
    # written as a config whose rerun gives the base model's own errors (0.1 pp)
    report = tmp_path / "report"
    assert main(["diagnose", str(shared_path("augusta-twin")), "--json", "--report", str(report)]) == 0
    out = json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(f"non-strict JSON: {c}"))
    assert out["effects"] == [] and out["families"] == [], [(c["name"], c["decision"]) for c in out["candidates"]]
    assert out["train"] == ["06"] and out["validate"] == ["05"]
    assert all(c["status"] != "optimiser failure" and (c["score"] is None or c["score"] >= 0)
               for c in out["candidates"])
    # stage 1 ends with ζ on its zero bound on both tests, but the loop holds ζ at 0: no finding
    assert not [f for f in out["findings"] if f["what"] == "zeta"], out["findings"]
    for t, files in out["model_files"].items():
        rerun = np.mean(list(files["final"]["errors"].values()))
        loop = np.mean(list((out["train_errors"]["after"].get(t) or out["heldout_errors"]["after"][t]).values()))
        assert rerun == pytest.approx(loop, abs=0.1), t
    assert (report / "index.html").exists() and (report / "06_model.toml").exists()


def _decimated(src, folder, factor):
    """The tests of ``src`` sampled ``factor`` times more coarsely (every ``factor``-th sample, as a
    slower logger records them), in the same record format."""
    folder.mkdir()
    for sidecar in sorted(src.glob("[0-9]*.json")):
        meta = json.loads(sidecar.read_text())
        with gzip.open(sidecar.with_suffix(".csv.gz"), "rt") as f:
            header = f.readline()
            rows = np.loadtxt(f, delimiter=",")[::factor]
        with gzip.open(folder / f"{sidecar.stem}.csv.gz", "wt") as f:
            f.write(header)
            np.savetxt(f, rows, delimiter=",", fmt="%.9g")
        meta["sampling_rate_hz"] = meta["sampling_rate_hz"] / factor
        (folder / sidecar.name).write_text(json.dumps(meta))
    return folder


def test_a_stage1_start_stuck_on_its_bounds_is_searched_again(tmp_path):
    # the breakaway twin at 250 Hz: one IPOP run of stage 1 on test 10 ends at k0 = 5413 kN/m,
    # Q = 7.7 kN, m = 1160 t (on their bounds, misfit 0.72 against 0.017); the loop repeats it and
    # starts within 5 % of the truth on every parameter (the loosest stage-1 target of the
    # identification, k0's; docs/identification.md)
    src = shared_path("augusta-twin-breakaway")
    truth = json.loads((src / "truth.json").read_text())["tests"]["10"]["params"]
    records = {pr.test_id: pr for pr in load_processed(_decimated(src, tmp_path / "250hz", 4))}
    _, start, found = identify_base([records["06"], records["10"]])
    assert [f.what for f in found if f.detail.startswith("test 10: stage 1 with 1 run")] == ["restart"]
    p = start["10"]
    got = {"m": p.m, "k0": p.k0_m * p.m, "k1": p.k1_m * p.m, "Q": p.Q_m * p.m, "mu_pct": 100 * p.muN_m * p.m / p.N}
    want = {k: truth["m_total" if k == "m" else k] for k in got}
    for k in got:
        assert got[k] == pytest.approx(want[k], rel=0.05), (k, got[k], want[k])
