"""Issue 30's holes, each closed: a folder armsync did not write survives `run` and `batch`;
no file is written outside the chosen folder whatever a scenario is named; control characters
never reach the terminal raw; a full disk ends in one line and exit 2 with the old folder
whole. (The sweep scheduler's authentication: tests/test_sweep_security.py.)"""

from __future__ import annotations

import collections
import json
import os
import re
import shutil
import subprocess
import unicodedata
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import armsync.cli.simulate
import armsync.scenario
from armsync.cli import EXIT_BAD_INPUT
from armsync.cli.terminal import terminal_text
from armsync.errors import ArmsyncError, FolderError
from armsync.io import TEMP_SUFFIX, file_component, path_inside, staged_folder
from armsync.scenario import load_scenario
from armsync.scenario.edit import export_toml
from armsync.sweep.chunks import clean_sweep_leftovers

from cli_run import run_cli

# Names that would leave the output folder if they became paths.
HOSTILE_NAMES = ["../../../../tmp/armsync-escape", "/tmp/armsync-escape-abs", "a/../../b",
                 "..", ".hidden", "-rf", "x\x00y", "café\u202eexe.gnp"]


def listing(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def every_file(root: Path) -> set[str]:
    return {p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file()}


def fig4_named(name: str, description: str | None = None) -> str:
    text = export_toml(load_scenario("paper-fig4"))
    for key, value in (("name", name), ("description", description)):
        if value is not None:
            text, count = re.subn(rf'^{key} = ".*"$', lambda m: f"{key} = {json.dumps(value)}",
                                  text, count=1, flags=re.M)
            assert count == 1
    return text


# --- 1. a folder armsync did not write survives run and batch ---------------------------
def foreign_folders(root: Path) -> dict[str, Path]:
    """The issue's folders: metrics.json beside a thesis, a web app's manifest.json, a
    folder holding chunks/chunk-00000.parquet and *.tmp files of its own."""
    made = {}
    for name, files in {
        "thesis": {"metrics.json": '{"accuracy": 0.93}\n', "thesis.tex": "draft\n"},
        "webapp": {"manifest.json": '{"name": "app", "start_url": "/"}\n',
                   "index.html": "<p>app</p>\n"},
        "data": {"chunks/chunk-00000.parquet": "not armsync's\n", "a.tmp": "mine\n",
                 ".b.tmp": "mine\n", "chunks/.write-test": "mine\n"},
    }.items():
        for path, text in files.items():
            (root / name / path).parent.mkdir(parents=True, exist_ok=True)
            (root / name / path).write_text(text)
        made[name] = root / name
    run = root / "run"
    with staged_folder(run) as staging:
        (staging / "result.nc").write_text("a run")
    made["run"] = run
    return made


@pytest.mark.parametrize("command", ["run", "batch"])
def test_a_foreign_folder_survives_run_and_batch(tmp_path, monkeypatch, capsys,
                                                 no_simulation, command):
    monkeypatch.chdir(tmp_path)
    folders = foreign_folders(tmp_path)
    before = {name: listing(folder) for name, folder in folders.items()}
    for name, folder in folders.items():
        if command == "run" and name == "run":
            continue  # an armsync run folder is what run may replace
        argv = (["run", "paper-fig4", "--out", folder] if command == "run" else
                ["batch", "paper-fig4", "--vary", "control.k=1,2", "--workers", "1",
                 "--out", folder])
        code, _, err = run_cli(argv, capsys)
        assert code == EXIT_BAD_INPUT, (name, err)
        assert "Traceback" not in err
        assert listing(folder) == before[name], name
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(folders)
    if command == "batch":
        code, _, err = run_cli(["batch", "paper-fig4", "--vary", "control.k=1,2",
                                "--workers", "1", "--out", folders["run"]], capsys)
        assert "it is the folder of a run (`armsync run`), not of a sweep" in err


def test_a_sweep_removes_only_its_own_temporary_files(tmp_path):
    (tmp_path / "chunks").mkdir()
    ours = [tmp_path / f".sweep.json.abcd1234{TEMP_SUFFIX}",
            tmp_path / "chunks" / f".chunk-00003.parquet.x_y12345{TEMP_SUFFIX}"]
    theirs = [tmp_path / "a.tmp", tmp_path / ".notes.tmp",
              tmp_path / "chunks" / ".chunk-00003.parquet.abcd1234.tmp",
              tmp_path / f".thesis.tex.abcd1234{TEMP_SUFFIX}"]
    for path in ours + theirs:
        path.write_text("x")
    assert sorted(clean_sweep_leftovers(tmp_path)) == sorted(ours)
    assert all(p.exists() for p in theirs)


# --- 2. a scenario's name never becomes a path ------------------------------------------
@settings(max_examples=300, deadline=None)
@given(st.text(max_size=300))
def test_a_name_becomes_one_safe_component(text):
    name = file_component(text)
    assert 1 <= len(name) <= 100
    assert re.fullmatch(r"[A-Za-z0-9_+][A-Za-z0-9._+-]*", name), name
    folder = Path("/nonexistent/out")
    assert path_inside(folder, name + ".png").parent == folder


@pytest.mark.parametrize("name", ["../x", "a/b", "..", ".", "", "a\\b", "/etc/passwd"])
def test_path_inside_refuses_a_path(tmp_path, name):
    with pytest.raises(FolderError):
        path_inside(tmp_path, name)


def test_path_inside_refuses_a_link_out(tmp_path):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "x.png").symlink_to(tmp_path / "elsewhere.png")
    with pytest.raises(FolderError, match="leads outside"):
        path_inside(tmp_path / "out", "x.png")


def test_design_and_its_synthesis_stay_inside_the_output_folder(tmp_path, monkeypatch, capsys):
    """The default folder out/design-NAME and the synthesised NAME-synth-c.toml, for a name
    that climbs out of the working directory."""
    work = tmp_path / "work" / "deep" / "er"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    (work / "hostile.toml").write_text(fig4_named("../../../../escape/x"))
    code, stdout, err = run_cli(["design", "hostile.toml", "--synthesize", "c", "--k-max",
                                 "5000", "--no-simulate"], capsys)
    assert code == 0, err
    out = work / "out" / "design-_.._.._.._escape_x"
    assert every_file(tmp_path) == {
        f"work/deep/er/{p}" for p in ["hostile.toml", *(
            f"out/design-_.._.._.._escape_x/{f}" for f in
            ["design.json", "design.md", "_.._.._.._escape_x-synth-c.toml"])]}
    assert str(out.relative_to(work) / "design.json") in stdout


@pytest.mark.parametrize("name", HOSTILE_NAMES)
def test_file_names_from_hostile_names_stay_inside(tmp_path, name):
    out = tmp_path / "out"
    out.mkdir()
    path = path_inside(out, f"{file_component(name)}-messages.png")
    assert path.parent == out and path.resolve().parent == out.resolve()


# --- 4. control characters never reach the terminal raw ---------------------------------
HOSTILE_TEXT = ("arm\x1b]0;pwned\x07 \x1b[2J\x1b[31mred\r\u202eevil\u2066\x9b\x7f"
                "\u200b\u2028end")


def raw_controls(text: str) -> list[str]:
    """The characters of ``text`` a terminal would act on (but newline and tab)."""
    return [c for c in text if c not in "\n\t" and unicodedata.category(c) in
            ("Cc", "Cf", "Zl", "Zp")]


def test_terminal_text_escapes_every_control_as_repr_does():
    shown = terminal_text(HOSTILE_TEXT)
    assert raw_controls(shown) == []
    assert shown == ("arm\\x1b]0;pwned\\x07 \\x1b[2J\\x1b[31mred\\r\\u202eevil\\u2066"
                     "\\u009b\\x7f\\u200b\\u2028end")
    assert terminal_text("line\n\ttab é 中 ✓") == "line\n\ttab é 中 ✓"


def test_show_and_run_never_print_a_control_character(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "hostile.toml").write_text(fig4_named(HOSTILE_TEXT, HOSTILE_TEXT))
    code, stdout, err = run_cli(["show", "hostile.toml"], capsys)
    assert code == 0, err
    assert raw_controls(stdout + err) == [] and "\\x1b]0;pwned" in stdout

    def stop_here(*args, **kwargs):  # run prints the name before it simulates
        raise ArmsyncError(f"stopped before simulating {HOSTILE_TEXT}")

    monkeypatch.setattr(armsync.scenario, "run_scenario", stop_here)
    code, stdout, err = run_cli(["run", "hostile.toml", "--out", "o"], capsys)
    assert code == EXIT_BAD_INPUT
    assert "\\x1b]0;pwned" in stdout and "\\x1b[2J" in err
    assert raw_controls(stdout + err) == []
    code, stdout, err = run_cli(["show", "hostile.toml", "--toml"], capsys)
    assert code == 0 and raw_controls(stdout) == []
    assert load_scenario_text(stdout).name == HOSTILE_TEXT  # the TOML still reads back


def load_scenario_text(text: str):
    import tomllib

    return load_scenario(tomllib.loads(text))


# --- a full disk: one line, exit 2, the old folder whole ----------------------------------
Usage = collections.namedtuple("Usage", "total used free")


def test_a_run_that_would_not_fit_is_refused_before_simulating(tmp_path, monkeypatch,
                                                               capsys, no_simulation):
    monkeypatch.setattr(shutil, "disk_usage", lambda path: Usage(10**9, 10**9 - 10**5, 10**5))
    code, _, err = run_cli(["run", "paper-fig4", "--out", tmp_path / "o", "--csv"], capsys)
    assert code == EXIT_BAD_INPUT
    assert f"--out '{tmp_path / 'o'}': this run's folder needs about" in err
    assert f"and the file system of '{tmp_path}' has 100 kB free" in err
    assert not (tmp_path / "o").exists()


@pytest.fixture
def full_disk(tmp_path):
    """A 256 kB tmpfs at tmp_path/full (root only; skipped where mount is refused)."""
    place = tmp_path / "full"
    place.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(place)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here ({done.stderr.strip()})")
    try:
        yield place
    finally:
        subprocess.run(["umount", "-l", str(place)], check=False)


def test_a_full_disk_ends_in_one_line_with_the_old_folder_whole(full_disk, monkeypatch,
                                                                capsys):
    """Real ENOSPC: the first run fits, the second (with the CSV) does not. Before, h5py
    ended the process with a segmentation fault (exit 139); --csv ended in a traceback."""
    scenario = full_disk.parent / "short.toml"  # paper-fig4 cut to 0.3 s
    raw = load_scenario("paper-fig4").raw
    scenario.write_text(export_toml(load_scenario(
        {**raw, "simulation": {**raw["simulation"], "t1": 0.3},
         "output": {**raw["output"], "settle_time": 0.2}})))
    out = full_disk / "run"
    code, _, err = run_cli(["run", scenario, "--out", out, "--quiet"], capsys)
    assert code == 0, err
    before = listing(out)
    # the estimate says it fits (plenty of space reported): the write itself meets the limit
    monkeypatch.setattr(armsync.cli.simulate.shutil, "disk_usage",
                        lambda path: Usage(10**12, 0, 10**12))
    code, _, err = run_cli(["run", scenario, "--out", out, "--quiet", "--csv", "--wide-csv"],
                           capsys)
    assert code == EXIT_BAD_INPUT
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("armsync: error: no space left on the "
                                                   f"device writing '{out}/"), err
    assert listing(out) == before
    assert sorted(os.listdir(full_disk)) == ["run"]


def test_a_numpy_warning_is_one_line_naming_where(monkeypatch, capsys):
    import numpy as np

    import armsync.cli.inspect

    def overflowing(args):
        print(np.float64(1e308) * 10)
        return 0

    monkeypatch.setattr(armsync.cli.inspect, "_cmd_list", overflowing)
    code, _, err = run_cli(["list"], capsys)
    assert code == 0
    assert err.splitlines() == ["armsync: warning: overflow encountered in scalar multiply "
                                "(RuntimeWarning in test_output_safety.py:"
                                f"{overflowing.__code__.co_firstlineno + 1})"]
