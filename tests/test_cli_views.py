"""The commands that read saved runs and scenarios: plot, animate, report, compare of run
folders, init, show --toml, and the help text (examples, exit codes)."""

import io
import json
import tomllib
from contextlib import redirect_stderr, redirect_stdout

import pytest

from armsync.cli import EXIT_BAD_INPUT, EXIT_OK, EXIT_RUN_STOPPED, build_parser, main
from armsync.scenario import builtin_names, load_scenario

# paper-fig4 (exact inverse) stops singular at 1.1669 s; a 1.3 s horizon keeps the stop and
# costs little. net-event cut to 0.4 s keeps its messages.
STOPPED = [('t1 = 10.0', 't1 = 1.3'), ('settle_time = 5.0', 'settle_time = 0.5')]


def call(*argv):
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def builtin_text(name, edits):
    from importlib import resources

    text = resources.files("armsync.scenario.builtin").joinpath(f"{name}.toml").read_text()
    for old, new in edits:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    return text


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("views")
    stopped = root / "fig4-short.toml"
    stopped.write_text(builtin_text("paper-fig4", STOPPED))
    raw = tomllib.loads(builtin_text("net-event", []))
    event = root / "event-short.toml"
    event.write_text(builtin_text("net-event", [
        (f"t1 = {raw['simulation']['t1']}", "t1 = 0.4"),
        (f"settle_time = {raw['output']['settle_time']}", "settle_time = 0.2")]))
    code_stopped = call("run", stopped, "--out", root / "fig4", "--quiet")[0]
    code_event = call("run", event, "--out", root / "event", "--quiet")[0]
    return dict(root=root, fig4=root / "fig4", event=root / "event",
                codes=(code_stopped, code_event))


def test_runs_end_as_expected(runs):
    assert runs["codes"] == (EXIT_RUN_STOPPED, EXIT_OK)


def test_plot_writes_the_chosen_figures_in_each_format(runs, tmp_path):
    code, out, err = call("plot", runs["fig4"], "--what", "errors,manipulability",
                          "--format", "png,svg", "--out", tmp_path, "--bound", "0.03")
    assert code == EXIT_OK, err
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["errors.png", "errors.svg", "manipulability.png", "manipulability.svg"]
    assert all(p.stat().st_size > 1000 for p in tmp_path.iterdir())


def test_plot_of_everything_skips_what_does_not_apply(runs, tmp_path):
    code, out, err = call("plot", runs["event"], "--out", tmp_path, "--format", "png")
    assert code == EXIT_OK, err
    assert {"errors.png", "traffic.png", "graph.png"} <= {p.name for p in tmp_path.iterdir()}


def test_plot_refuses_an_unknown_figure_and_a_missing_run(runs, tmp_path):
    code, _, err = call("plot", runs["fig4"], "--what", "erors", "--out", tmp_path)
    assert code == EXIT_BAD_INPUT and "erors" in err
    code, _, err = call("plot", tmp_path / "nothing", "--out", tmp_path)
    assert code == EXIT_BAD_INPUT and "nothing" in err
    with pytest.raises(SystemExit):
        call("plot", runs["fig4"], "--format", "jpg")


def test_animate_writes_a_gif(runs, tmp_path):
    from PIL import Image

    out = tmp_path / "arms.gif"
    code, stdout, err = call("animate", runs["fig4"], "--out", out, "--max-frames", "6",
                             "--fps", "5")
    assert code == EXIT_OK, err
    with Image.open(out) as gif:
        assert gif.n_frames == 6


def test_report_of_a_run_is_one_html_file(runs, tmp_path):
    out = tmp_path / "report.html"
    code, _, err = call("report", runs["fig4"], "--out", out, "--no-animation")
    assert code == EXIT_OK, err
    text = out.read_text()
    assert text.lstrip().lower().startswith("<!doctype html")
    assert "data:image/png;base64," in text and "singular" in text
    assert "http://" not in text.replace("http://www.w3.org", "")


def test_compare_of_run_folders_tables_the_differences(runs, tmp_path):
    # The runs' own T0 (0.5 s and 0.2 s): the largest lies beyond net-event's 0.4 s horizon.
    code, _, err = call("compare", runs["fig4"], runs["event"], "--out", tmp_path)
    assert code == EXIT_BAD_INPUT and "T0 = 0.5 s" in err
    assert "lies outside net-event's horizon [0, 0.4] s" in err
    code, stdout, err = call("compare", runs["fig4"], runs["event"], "--out", tmp_path,
                             "--settle-time", "0.2")
    assert code == EXIT_RUN_STOPPED, err  # the first run stopped
    report = json.loads((tmp_path / "compare.json").read_text())
    assert [r["status"] for r in report["runs"]] == ["singular", "ok"]
    errors = next(d for d in report["differences"] if d["quantity"] == "max_error_after_t0")
    first, second = errors["values"]
    assert errors["minus_first"][1] == pytest.approx(second - first)
    assert (tmp_path / "compare.png").stat().st_size > 1000
    assert "max error after T0" in stdout


def test_compare_refuses_run_folders_mixed_with_scenarios(runs, tmp_path):
    code, _, err = call("compare", runs["fig4"], "paper-fig5", "--out", tmp_path)
    assert code == EXIT_BAD_INPUT and "paper-fig5" in err


def test_init_writes_a_scenario_that_loads(tmp_path):
    out = tmp_path / "mine.toml"
    code, stdout, err = call("init", "mine", "--out", out)
    assert code == EXIT_OK, err
    assert load_scenario(str(out)).name == "mine"
    code, _, err = call("init", "mine", "--out", out)  # no silent overwrite
    assert code == EXIT_BAD_INPUT and "exists" in err
    code, _, err = call("init", "other", "--from", "paper-fig4", "--out", out, "--force")
    assert code == EXIT_OK, err
    assert load_scenario(str(out)).name == "other"


@pytest.mark.parametrize("name", ["paper-fig4", "net-event"])
def test_show_toml_loads_back(name, tmp_path):
    code, text, err = call("show", name, "--toml")
    assert code == EXIT_OK, err
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    assert load_scenario(str(path)).raw == load_scenario(name).raw


COMMANDS = ("run", "batch", "compare", "design", "reproduce", "exosystem", "list", "show",
            "init", "plot", "animate", "report", "ik")


def test_the_list_of_commands_is_the_parsers():
    import argparse
    subparsers = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    assert sorted(subparsers[0].choices) == sorted(COMMANDS)


def test_every_command_documents_examples_and_the_top_level_the_exit_codes():
    top = build_parser().format_help()
    assert "exit codes:" in top and "1  a run stopped early" in top
    for name in COMMANDS:
        out = io.StringIO()
        with redirect_stdout(out), pytest.raises(SystemExit):
            main([name, "--help"])
        assert "examples:\n  armsync " + name in out.getvalue(), name


def test_builtins_are_listed():
    code, stdout, _ = call("list")
    assert code == EXIT_OK
    assert [line.split(":")[0] for line in stdout.splitlines()] == builtin_names()
