"""Report pages and figures.

``index.html`` of a ``--report`` folder opens from disk in headless Chromium with every image
loaded; the page escapes its text and embeds its figures; the plot functions return (or draw
into) :class:`matplotlib.figure.Figure` objects, and neither importing ``hbis.reports.*`` nor
writing a report imports ``matplotlib.pyplot`` or changes the backend a user chose.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import textwrap

import pytest

from conftest import DATA, ROOT, twin09_path
from hbis.cli import main

CONFIG = ROOT / "examples" / "augusta_test9.toml"
RECORD = DATA / "ground_motions" / "elcentro_ns_chopra.csv"
SITE = ["--ag-g", "0.289", "--F0", "2.4", "--TC-star", "0.5", "--soil", "C", "--T-is", "2.44", "--zeta-is", "0.187"]
REPORT_MODULES = ("html", "earthquake_plots", "identify_plots", "loop_plots", "signal_plots", "simulation_plots")

#: Figures the earthquake report of one scaled record writes (5 of the record, 2 of the set).
N_EARTHQUAKE_FIGURES = 7

#: Counts the images that decoded once the page has loaded and writes them into the DOM.
IMAGE_CHECK = """<script>
window.addEventListener("load", () => {
  const imgs = Array.from(document.images);
  const ok = imgs.filter((i) => i.complete && i.naturalWidth > 0 && i.naturalHeight > 0);
  const p = document.createElement("pre");
  p.id = "image-check";
  p.textContent = `images loaded ${ok.length} of ${imgs.length}`;
  document.body.appendChild(p);
});
</script>
"""


def _chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        path = shutil.which(name)
        if path:
            return path
    pytest.skip("no chromium binary on PATH (.ci/run installs Debian's `chromium` package)")


def _browse(url: str, profile, *options: str) -> subprocess.CompletedProcess:
    """Run headless Chromium on ``url`` with no network services and a throw-away profile."""
    cmd = [_chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           "--disable-dev-shm-usage", f"--user-data-dir={profile}", *options, url]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=180)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """The ``--report`` folder of a one-record scaled earthquake study (the cheapest report)."""
    out = tmp_path_factory.mktemp("earthquake") / "report"
    argv = ["earthquake", str(CONFIG), str(RECORD), "--tail", "1", "--report", str(out), "--scale-to-code", *SITE]
    assert main(argv) == 0  # the command line the report records is the argv given to main
    return out


@pytest.fixture(scope="module")
def study():
    """A one-record study with histories, 1 s of free vibration after the record."""
    import hbis
    from hbis.earthquake.response import run_study
    from hbis.io.ground_motion import read_ground_motion

    return run_study(hbis.load_config(CONFIG), [read_ground_motion(RECORD)], tail_s=1.0, keep_histories=True)


# ---------------------------------------------------------------------------------------------
# index.html


def test_index_embeds_every_figure_and_the_command(report):
    page = (report / "index.html").read_text(encoding="utf-8")
    pngs = sorted(p.name for p in report.glob("*.png"))
    assert len(pngs) == N_EARTHQUAKE_FIGURES
    srcs = re.findall(r'<img src="([^"]*)"', page)
    assert len(srcs) == len(pngs) and all(s.startswith("data:image/png;base64,") for s in srcs)
    assert all(f"<figcaption>{name}</figcaption>" in page for name in pngs)
    assert f'<pre class="command"><code>hbis earthquake {CONFIG} {RECORD} --tail 1' in page
    assert not re.search(r'(src|href)="(https?:)?//', page)  # nothing fetched from the network
    assert "peak_base_displacement_m" in page and "code_demand_m" in page  # the tables of study.json
    assert '<a href="study.json">' in page


def test_index_escapes_text_and_can_refer_to_the_files(tmp_path):
    from matplotlib.figure import Figure

    from hbis.reports.html import Section, write_index

    fig = Figure(figsize=(2, 1))
    fig.subplots().plot([0, 1], [1, 0])
    fig.savefig(tmp_path / "a b.png")
    evil = "<script>alert('x')</script>"
    index = write_index(tmp_path, f"title {evil}", f"hbis identify 'x' && {evil}",
                        [Section(evil, text=evil, tables=[(evil, {evil: evil, "nested": {"k": [1.5, None, True]}}),
                                                          ("rows", [{"a": 1}, {"a": 2, "b": evil}])],
                                 figures=["a b.png"])], embed=False)
    page = index.read_text(encoding="utf-8")
    assert "<script>" not in page and page.count("&lt;script&gt;") >= 6
    assert '<img src="a%20b.png"' in page
    assert "1.5, —, true" in page


def test_release_report_writes_json_and_index(tmp_path):
    from hbis.reports.loop_plots import write_release_report

    out = {"model": "coulomb+vfriction", "error_before": 9.3, "error_after": 5.3, "heldout_error_before": 8.2,
           "heldout_error_after": 5.3, "error_unit": "NRMSE % <mean over channels>",
           "effects": [{"name": "vfriction", "description": "friction grows with velocity",
                        "parameters": {"mu_max": {"value": 0.04, "unit": "-", "meaning": "fast friction"}}}],
           "candidates": [{"name": "vfriction", "round": 1, "score": 0.5, "decision": "added"}],
           "isolation": {"09": {"k1_m": 1.2, "m": None}}, "heldout_identified_error": float("nan")}
    paths = write_release_report(out, tmp_path / "rep", command="hbis diagnose data --report rep")
    assert [p.name for p in paths] == ["diagnosis.json", "index.html"]
    strict = json.loads(paths[0].read_text(), parse_constant=lambda c: pytest.fail(f"{c} is not JSON"))
    assert strict == {**out, "heldout_identified_error": None}
    page = paths[1].read_text(encoding="utf-8")
    assert "mu_max" in page and "fast friction" in page and "&lt;mean over channels&gt;" in page
    assert "hbis diagnose data --report rep" in page and "<td>added</td>" in page


def test_identify_index_covers_every_test_in_the_folder(tmp_path):
    from matplotlib.figure import Figure

    from hbis.reports.identify_plots import write_index

    for test in ("09", "10"):
        summary = {"test_id": test, "stage": "isolation", "parameters": {"k1": 500.0 + float(test), "mu": 1.1},
                   "error": 0.01, "repeat": "1/1", "on_bound": {}, "weak_directions": [], "nrmse_disp": 1.0,
                   "nrmse_vel": 2.0, "evaluations_per_s": 1e3, "derived": None}
        (tmp_path / f"{test}_isolation.json").write_text(json.dumps(summary))
        for kind in ("response", "profiles"):
            fig = Figure(figsize=(2, 1))
            fig.subplots().plot([0, 1])
            fig.savefig(tmp_path / f"{test}_isolation_{kind}.png")
    page = write_index(tmp_path, "hbis identify data --report x").read_text(encoding="utf-8")
    assert page.count("<h2>test ") == 2 and "509" in page and "510" in page
    assert page.count('<img src="data:image/png;base64,') == 4
    assert page.index("09_isolation_response.png") < page.index("09_isolation_profiles.png")


def test_index_loads_every_image_in_headless_chromium(report, tmp_path):
    """The page opens from disk; every ``img`` decodes (naturalWidth > 0); the screenshot is a
    full-size, non-blank picture."""
    page = (report / "index.html").read_text(encoding="utf-8")
    check = report / "index_image_check.html"  # beside index.html, so relative paths would resolve the same
    check.write_text(page.replace("</body>", IMAGE_CHECK + "</body>"), encoding="utf-8")
    run = _browse(check.as_uri(), tmp_path / "profile-dom", "--virtual-time-budget=10000", "--dump-dom")
    assert run.returncode == 0, run.stderr[-2000:]
    found = re.search(r"images loaded (\d+) of (\d+)", run.stdout)
    assert found, run.stdout[-2000:] + run.stderr[-2000:]
    loaded, total = map(int, found.groups())
    assert total == N_EARTHQUAKE_FIGURES and loaded == total

    shot = tmp_path / "shot.png"
    run = _browse((report / "index.html").as_uri(), tmp_path / "profile-shot", f"--screenshot={shot}",
                  "--window-size=1200,2000", "--hide-scrollbars")
    assert run.returncode == 0 and shot.exists(), run.stderr[-2000:]
    assert shot.stat().st_size > 20_000
    import matplotlib.image

    pixels = matplotlib.image.imread(shot)[..., :3]
    assert pixels.shape[:2] == (2000, 1200)
    ink = (pixels.min(axis=2) < 0.9).mean()  # share of the page that is not white
    assert 0.02 < ink < 0.9, ink


# ---------------------------------------------------------------------------------------------
# figures without pyplot


def test_earthquake_figures_are_returned_and_drawn_into_a_given_figure(study):
    from matplotlib.figure import Figure

    from hbis.earthquake.code import ntc08_spectrum
    from hbis.earthquake.scaling import scale_to_code
    from hbis.io.ground_motion import read_ground_motion
    from hbis.reports.earthquake_plots import record_figures, scaled_spectra_figure, study_figure

    figs = record_figures(study.histories[0], study.drift_limit)
    assert list(figs) == ["accelerations", "displacements", "drifts", "hysteresis", "energy"]
    assert all(isinstance(f, Figure) and f.axes for f in figs.values())
    mine = Figure(figsize=(6, 3))
    assert study_figure(study, fig=mine) is mine and len(mine.axes) == 3
    spectrum = ntc08_spectrum(0.289, 2.4, 0.5, "C")
    scaling = scale_to_code([read_ground_motion(RECORD)], spectrum, 2.44)
    fig = scaled_spectra_figure(scaling, spectrum, 2.44, ["elcentro"])
    assert isinstance(fig, Figure) and len(fig.axes) == 1


def test_simulation_figure_is_returned_and_saved(tmp_path):
    from matplotlib.figure import Figure

    import hbis
    from hbis.reports.simulation_plots import plot_simulation, simulation_figure

    res = hbis.simulate(hbis.load_config(CONFIG), duration=0.5)
    fig = simulation_figure(res, "test 9")
    assert isinstance(fig, Figure) and len(fig.axes) == 4 and fig.get_suptitle() == "test 9"
    mine = Figure()
    assert simulation_figure(res, fig=mine) is mine
    path = plot_simulation(res, tmp_path / "sub" / "sim.png")
    assert path.stat().st_size > 10_000


def test_processed_figures_are_returned():
    from matplotlib.figure import Figure

    from hbis.io.records import load_test
    from hbis.reports.signal_plots import processed_figures
    from hbis.signal.process import process_test

    record = load_test(twin09_path("09.json"))  # any release record
    figs = processed_figures(record, process_test(record))
    assert list(figs) == ["acceleration", "velocity", "displacement", "csa", "relative"]
    assert all(isinstance(f, Figure) and f.axes for f in figs.values())


def _python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=300, cwd=ROOT)


@pytest.mark.parametrize("module", REPORT_MODULES)
def test_importing_a_report_module_imports_no_matplotlib(module):
    # identify_plots too: the identification imports pycma (which imports pyplot) only when a
    # search starts
    run = _python(f"""
        import sys
        import hbis, hbis.reports.{module}
        print(sorted(m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")))
    """)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "[]"


def test_writing_a_report_keeps_the_users_backend_and_never_imports_pyplot(tmp_path):
    """A notebook user's backend (here ``svg``) survives a whole earthquake report, and pyplot
    (with its global figure registry) is never loaded."""
    run = _python(f"""
        import sys
        import matplotlib
        matplotlib.use("svg")
        import hbis
        from hbis.earthquake.response import run_study
        from hbis.io.ground_motion import read_ground_motion
        from hbis.reports import html, earthquake_plots, loop_plots, signal_plots, simulation_plots
        from hbis.reports.earthquake_plots import write_report

        study = run_study(hbis.load_config({str(CONFIG)!r}), [read_ground_motion({str(RECORD)!r})], tail_s=0.5,
                          keep_histories=True)
        paths = write_report({str(tmp_path)!r}, study, None, ["elcentro"], study.to_dict(), command="test")
        hbis.reports.simulation_plots.simulation_figure(hbis.simulate(hbis.load_config({str(CONFIG)!r}),
                                                                      duration=0.2))
        print(matplotlib.get_backend(), "matplotlib.pyplot" in sys.modules, len(paths))
    """)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["svg", "False", "8"]
    assert (tmp_path / "index.html").exists()


def test_index_takes_figures_of_a_report_folder_given_by_a_relative_path(tmp_path, monkeypatch):
    # the README's main job writes its report to a relative folder: the figures the writers pass
    # ("out/x/a.png") and bare names ("b.png") must both be found, and embedded once each
    from hbis.reports.html import Section, write_index

    monkeypatch.chdir(tmp_path)
    folder = tmp_path / "out" / "x"
    folder.mkdir(parents=True)
    png = bytes.fromhex("89504e470d0a1a0a0000000d4948445200000001000000010806000000"
                        "1f15c4890000000d49444154789c6360000002000154a24f5f0000000049454e44ae426082")
    for name in ("a.png", "b.png"):
        (folder / name).write_bytes(png)
    page = write_index("out/x", "t", None, [Section("s", figures=["out/x/a.png", "b.png"])]).read_text()
    assert page.count("data:image/png;base64,") == 2
