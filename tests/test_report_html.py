"""Self-contained HTML reports (armsync.report.html) of a run folder, a reproduce folder and
a sweep folder: what they hold, checked in Python, and how they render, checked in a real
headless Chromium through selenium (skipped where chromium or its driver is missing).

The run is paper-fig4 to t = 1.3 s (it stops singular at 1.1669 s after six passages); the
reproduce folder is built from it with the reproduce code's writers; the sweep is a real
two-run ``run_sweep``."""

import base64
import copy
import dataclasses
import io
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from armsync import plots, plots_run
from armsync.errors import ArmsyncError
from armsync.io import write_json, write_text_atomic
from armsync.plots import blank_figure
from armsync.report.html import render_report, report_kind, write_report
from armsync.report.reproduce import format_claims, format_stops
from armsync.report.run_outputs import format_traffic, write_run
from armsync.scenario import load_scenario, run_scenario
from armsync.sweep import parse_vary, run_sweep

FRAMES = 6  # frames of the inline animations here (each costs ~0.1 s to draw)
# An image that shows something: more than one colour and more than this share of pixels
# that are not white (a plot's axes, curves and labels cover several percent).
INK_SHARE = 0.01
CHROMIUM, CHROMEDRIVER = "/usr/bin/chromium", "/usr/bin/chromedriver"
INLINE_IMAGE = re.compile(r'src="data:(image/[a-z+]+);base64,([A-Za-z0-9+/=]+)"')


def short_scenario(t1: float, settle: float):
    raw = copy.deepcopy(load_scenario("paper-fig4").raw)
    raw["simulation"]["t1"] = t1
    raw["output"]["settle_time"] = settle
    return load_scenario(raw)


@pytest.fixture(scope="module")
def stopped_run(tmp_path_factory):
    """(scenario, result, run folder) of paper-fig4 to 1.3 s."""
    scenario = short_scenario(1.3, 0.5)
    result = run_scenario(scenario)
    folder = tmp_path_factory.mktemp("run")
    write_run(result, folder, settle_time=scenario.settle_time)
    return scenario, result, folder


@pytest.fixture(scope="module")
def reproduce_folder(stopped_run, tmp_path_factory):
    """A reproduce folder as ``armsync reproduce`` lays it out, for the one stopped run:
    DIR/paper-fig4/exact.nc and exact-metrics.json, DIR/figures/*.png, reproduce.json
    (one claim with its verdict and figures) and reproduce.md."""
    scenario, result, _ = stopped_run
    out = tmp_path_factory.mktemp("reproduce")
    metrics = write_run(result, out / "paper-fig4", settle_time=scenario.settle_time,
                        stem="exact")
    metrics.update(label=result.metadata["label"], pinned=result.metadata["pinned"])
    runs = {"paper-fig4": {"exact": metrics}}
    figures = [str(p) for p in plots.plot_reproduction({"paper-fig4-exact": result},
                                                        out / "figures")]
    claims = [
        dict(claim="Fig. 4: all errors <= 0.03 after the transient [exact inverse]",
             paper="<= 0.03", measured=f"run stops: {metrics['status_message']}",
             verdict="does not hold", note="the law cannot continue past a singular J",
             figures=["figures/paper-fig4-exact-errors.png",
                      "figures/paper-fig4-exact-paths.png"]),
        dict(claim="the run reaches the settling time", paper="t >= 0.5 s",
             measured=f"t = {metrics['status_t']:.4g} s",
             verdict="holds" if metrics["status_t"] >= 0.5 else "does not hold", note="",
             figures=[]),
    ]
    write_json(out / "reproduce.json", dict(claims=claims, runs=runs, figures=figures))
    write_text_atomic(out / "reproduce.md",
                      "# Reproduction (test)\n\nOne short run of paper-fig4.\n\n"
                      + format_claims(claims) + "\n\n## Where each run ended\n\n"
                      + format_stops(runs) + "\n")
    return out


@pytest.fixture(scope="module")
def sweep_folder(tmp_path_factory):
    """A sweep folder of two 0.2 s runs of paper-fig4 (lambda = 20 and 60)."""
    out = tmp_path_factory.mktemp("sweep")
    run_sweep(short_scenario(0.2, 0.1), [parse_vary("control.lambda=[20, 60]")], out,
              workers=1, progress=False, log=lambda *_: None)
    return out


@pytest.fixture(scope="module")
def reports(stopped_run, reproduce_folder, sweep_folder, tmp_path_factory):
    """kind -> (report path, HTML text) of the three reports."""
    out = tmp_path_factory.mktemp("reports")
    paths = {"run": write_report(stopped_run[2], out / "run.html", animation_frames=FRAMES),
             "reproduce": write_report(reproduce_folder, out / "reproduce.html"),
             "sweep": write_report(sweep_folder, out / "sweep.html")}
    return {kind: (path, path.read_text()) for kind, path in paths.items()}


def inline_images(html: str) -> list[tuple[str, bytes]]:
    return [(mime, base64.b64decode(data, validate=True))
            for mime, data in INLINE_IMAGE.findall(html)]


def shows_something(image: Image.Image) -> bool:
    pixels = np.asarray(image.convert("RGB"))
    several_colours = bool((pixels != pixels[0, 0]).any())
    return several_colours and float((pixels.min(axis=-1) < 245).mean()) > INK_SHARE


def text_of(html: str) -> str:
    """The visible text, roughly: tags dropped, whitespace collapsed."""
    return " ".join(re.sub(r"<[^>]+>", " ", INLINE_IMAGE.sub("", html)).split())


# --- what the reports hold ---------------------------------------------------------------
def test_report_kind_from_the_files(stopped_run, reproduce_folder, sweep_folder, tmp_path):
    _, result, folder = stopped_run
    assert report_kind(folder) == "run"
    assert report_kind(folder / "result.nc") == "run"
    assert report_kind(result) == "run"
    assert report_kind(reproduce_folder) == "reproduce"
    assert report_kind(sweep_folder) == "sweep"
    (tmp_path / "notes.txt").write_text("nothing here")
    with pytest.raises(ArmsyncError, match=r"not an armsync output folder: expected result\.nc"
                                           r".*reproduce\.json.*sweep\.json.*notes\.txt"):
        report_kind(tmp_path)
    with pytest.raises(ArmsyncError, match="does not exist"):
        report_kind(tmp_path / "missing")
    with pytest.raises(ArmsyncError, match="expected a run, reproduce or sweep folder"):
        report_kind(tmp_path / "notes.txt")


def test_run_report_holds_scenario_metrics_passages_figures_animation(stopped_run, reports):
    _, result, folder = stopped_run
    _, html = reports["run"]
    text = text_of(html)
    metrics = json.loads((folder / "metrics.json").read_text())
    assert "[robots.arm_a]" in html and "link_lengths = [1.5, 1.2]" in html  # the TOML
    assert "stopped: singular, agent 3, t = 1.1669 s" in text and "t = 1.1669 s, agent 3" in text
    for label in ("max error after T0", "final error", "control effort", "transmission",
                  "traffic", "singular passages", "joint limits", "min |det J|"):
        assert label in text, label
    assert f"{metrics['overall']['final_error']:.4g} m" in text
    traffic = format_traffic(metrics["communication"]["summary"]).removeprefix("traffic: ")
    assert traffic.startswith("leader ") and traffic in text
    passages = re.search(r'id="passages".*?<tbody>(.*?)</tbody>', html, re.S).group(1)
    assert passages.count("<tr>") == len(result.passages) == 6
    for name in plots_run.applicable(result):
        assert f'id="fig-{name}"' in html, name
    assert 'id="fig-arms"' in html
    gifs = [data for mime, data in inline_images(html) if mime == "image/gif"]
    assert len(gifs) == 1
    with Image.open(io.BytesIO(gifs[0])) as gif:
        assert gif.n_frames == FRAMES
    assert f"{FRAMES} frames of {result.t.size} saved instants" in text


def test_reports_are_self_contained(reports):
    for kind, (_, html) in reports.items():
        assert "<script" not in html, kind
        assert not re.search(r'(src|href)="(?!data:|#)', html), kind  # only data: and #anchors
        assert "default-src 'none'" in html, kind  # the page forbids fetching anything
        assert "http://" not in html and "https://" not in html, kind
        for mime, data in inline_images(html):
            with Image.open(io.BytesIO(data)) as image:
                assert shows_something(image), (kind, mime)


def test_animation_can_be_left_out_and_a_result_in_memory_is_reported(stopped_run, tmp_path):
    scenario, result, _ = stopped_run
    # Without scenario_toml in the metadata, the scenario given stands in for it.
    meta = {k: v for k, v in result.metadata.items() if k != "scenario_toml"}
    bare = dataclasses.replace(result, metadata=meta)
    out = write_report(bare, tmp_path, scenario=scenario, animation=False)
    assert out == tmp_path / "report.html"
    html = out.read_text()
    assert "image/gif" not in html and "left out (animation = False)" in html
    assert "[robots.arm_a]" in html and 'id="fig-arms"' in html
    assert "max error after T0" in text_of(html)


def test_a_new_figure_shows_up_and_one_that_does_not_apply_is_listed(stopped_run,
                                                                     monkeypatch):
    _, result, _ = stopped_run

    def plot_blank_square(result, path=None, **options):
        """A grey square. Drawn for the test."""
        fig = blank_figure((2, 2))
        fig.add_subplot().fill([0, 1, 1, 0], [0, 0, 1, 1], color="0.5")
        return fig

    def plot_needs_more(result, path=None, **options):
        raise ValueError("needs a thing this run does not have")

    figures = {**plots_run.FIGURES, "square": plot_blank_square, "fussy": plot_needs_more}
    monkeypatch.setattr(plots_run, "FIGURES", figures)
    html = render_report(result, animation=False)
    assert 'id="fig-square"' in html and "square: A grey square" in text_of(html)
    assert 'id="fig-fussy"' not in html
    assert "fussy: needs a thing this run does not have" in text_of(html)


def test_reproduce_report_holds_claims_with_their_figures(reproduce_folder, reports):
    _, html = reports["reproduce"]
    text = text_of(html)
    assert "Reproduction (test)" in text and "One short run of paper-fig4." in text
    claims = re.search(r'id="claims".*?<tbody>(.*?)</tbody>', html, re.S).group(1)
    rows = claims.split("</tr>")[:-1]
    assert len(rows) == 2
    assert 'class="fails">does not hold' in rows[0] and rows[0].count('class="thumb"') == 2
    assert 'href="#fig-figures-paper-fig4-exact-errors-png"' in rows[0]
    assert 'class="holds">holds' in rows[1] and 'class="thumb"' not in rows[1]
    pngs = sorted(p.name for p in (reproduce_folder / "figures").glob("*.png"))
    assert len(pngs) == 2
    for name in pngs:
        assert f"figures/{name}</figcaption>" in html
    stops = re.search(r'id="stops".*?<tbody>(.*?)</tbody>', html, re.S).group(1)
    assert "singular" in stops and "1.1669" in stops


def test_sweep_report_holds_what_varied_statuses_quantiles_worst(sweep_folder, reports):
    _, html = reports["sweep"]
    text = text_of(html)
    assert "--vary control.lambda=20,60" in text
    varied = re.search(r'id="varied".*?<tbody>(.*?)</tbody>', html, re.S).group(1)
    assert "control.lambda" in varied and ">20<" in varied and ">60<" in varied
    assert "2 ok" in text
    quantiles = re.search(r'id="quantiles".*?<tbody>(.*?)</tbody>', html, re.S).group(1)
    assert "max error after T0 [m]" in quantiles and "2 of 2" in quantiles
    worst = re.search(r'id="worst".*?<tbody>(.*?)</tbody>', html, re.S).group(1)
    assert worst.count("<tr>") == 2
    assert 'id="fig-distributions"' in html and 'id="fig-against-the-varied-values"' in html


def test_bad_out_and_unfinished_sweep_are_clear_errors(stopped_run, sweep_folder, tmp_path):
    with pytest.raises(ArmsyncError, match=r"out = .*report\.pdf.*expected an \.html file"):
        write_report(stopped_run[2], tmp_path / "report.pdf")
    empty = tmp_path / "sweep"
    empty.mkdir()
    shutil.copy(sweep_folder / "sweep.json", empty / "sweep.json")
    with pytest.raises(ArmsyncError, match="no runs.parquet and no chunks"):
        write_report(empty, tmp_path / "r.html")


# --- in a real browser -------------------------------------------------------------------
@pytest.fixture(scope="module")
def browser():
    """One headless Chromium for the module, quit at the end."""
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium not installed: "
                                    "pip install selenium")
    from selenium.webdriver.chrome.service import Service

    if not Path(CHROMIUM).exists() and shutil.which("chromium") is None:
        pytest.skip("chromium not found: apt-get install chromium chromium-driver")
    if not Path(CHROMEDRIVER).exists() and shutil.which("chromedriver") is None:
        pytest.skip("chromedriver not found: apt-get install chromium-driver")
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM if Path(CHROMIUM).exists() else shutil.which("chromium")
    for argument in ("--headless=new", "--no-sandbox", "--disable-gpu",
                     "--disable-dev-shm-usage", "--window-size=1280,1000"):
        options.add_argument(argument)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver_path = CHROMEDRIVER if Path(CHROMEDRIVER).exists() else shutil.which("chromedriver")
    driver = webdriver.Chrome(service=Service(driver_path), options=options)
    try:
        yield driver
    finally:
        driver.quit()


@pytest.mark.parametrize("kind", ["run", "reproduce", "sweep"])
def test_report_renders_in_chromium(browser, reports, kind):
    path, html = reports[kind]
    browser.get_log("browser")  # drop what earlier pages logged
    browser.get(path.resolve().as_uri())
    assert browser.title.endswith("armsync report")
    severe = [e for e in browser.get_log("browser") if e.get("level") == "SEVERE"]
    assert not severe, severe
    images = browser.execute_script(
        "return Array.from(document.images).map(i => [i.complete, i.naturalWidth, i.alt])")
    assert len(images) == html.count("<img ") >= 2
    broken = [alt for complete, width, alt in images if not (complete and width > 0)]
    assert not broken, broken
    shot = Image.open(io.BytesIO(browser.get_screenshot_as_png()))
    assert shot.width >= 1000 and shows_something(shot)

