"""Every bad command line found so far: exit 2 and a message that names the problem.

One table of (argv, expected part of the message), run in-process through
``armsync.cli.main`` in a folder prepared with bad files (``workspace``). None of them may
simulate: the simulation entry points are replaced by one that fails the test. Issue 17's
list (a non-UTF-8 scenario, solver.max_steps = 10**30, --out a file or not writable, a
range of 10**12 values, a folder given as the scenario) comes first; then every other bad
input found by trying.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from armsync.cli import EXIT_BAD_INPUT, EXIT_BROKEN_PIPE
from armsync.io import staged_folder
from armsync.robots.urdf import shipped_urdf
from armsync.scenario import load_scenario
from armsync.scenario.edit import export_toml

from cli_run import run_cli as shared_run_cli

# A read-only place for "--out not writable": /sys is mounted read-only for every user,
# root included (a chmod'ed folder would not stop root).
READ_ONLY = Path("/sys")

CATALOGUE = [
    # --- issue 17's list --------------------------------------------------------------
    ("show latin1.toml", "scenario file 'latin1.toml' is not UTF-8 text (byte e9 at line 1, "
                           "offset 11)"),
    ("run latin1.toml --out o", "expected a TOML file saved as UTF-8"),
    ("show max-steps.toml", "solver.max_steps = 1000000000000000000000000000000: expected a "
                            "positive integer below 2**31"),
    ("show max-steps-float.toml", "solver.max_steps = 1e+30: expected a positive integer"),
    ("run paper-fig4 --out afile", "--out 'afile' is a file: expected a folder"),
    ("run paper-fig4 --out afile/run", "'afile' is a file, so nothing can be created below it"),
    ("compare paper-fig4 paper-fig5 --out afile", "--out 'afile' is a file"),
    ("design paper-fig4 --out afile", "--out 'afile' is a file"),
    ("reproduce paper --out afile", "--out 'afile' is a file"),
    ("plot notarun --out afile", "--out 'afile' is a file"),
    ("report notarun --out folder", "--out 'folder' is a folder: expected a file name"),
    ("animate notarun --out folder", "--out 'folder' is a folder: expected a file name"),
    ("animate notarun --out afile/arms.gif", "'afile' is a file, so nothing can be created"),
    ("batch paper-fig4 --vary control.k=1,2 --out afile", "--out 'afile' is a file"),
    ("batch paper-fig4 --vary 'control.k=range(0, 1e12, 1)' --out sweep",
     "control.k=range(0, 1e12, 1)"),
    ("batch paper-fig4 --vary 'control.k=linspace(1, 2, 1e12)' --out sweep",
     "control.k=linspace(1, 2, 1e12)"),
    ("show folder", "scenario 'folder' is a folder: expected a TOML file or a built-in name"),
    ("run folder --out o", "scenario 'folder' is a folder"),
    # --- a run's folder is replaced whole: never one that holds other things ----------
    ("run paper-fig4 --out notarun", "--out 'notarun' is not a run folder that armsync may "
                                     "replace (no manifest.json; notes.txt: not written by "
                                     "armsync)"),
    ("run paper-fig4 --out .", "--out '.' holds the working directory"),
    # --- the size of result.nc, estimated before simulating ---------------------------
    ("run tiny-save-dt.toml --out o", "output.save_dt = 1e-07 s: result.nc would be about "
                                      "64.8 GB (100,000,001 saved instants x 6 agents)"),
    ("run tiny-save-dt.toml --out o --save metrics", "result.nc would be about 15.2 GB"),
    ("run tiny-save-dt.toml --out o --max-output-size 20GB", "above --max-output-size 20 GB"),
    ("run paper-fig4 --out o --max-output-size 0", "'0': expected a size > 0"),
    ("run paper-fig4 --out o --max-output-size lots", "'lots': expected a size > 0"),
    # --- run --------------------------------------------------------------------------
    ("run paper-fig4 --out o --settle-time nan", "--settle-time nan: expected a time in [0, 10]"),
    ("run paper-fig4 --out o --settle-time 99", "--settle-time 99: expected a time in [0, 10]"),
    ("run paper-fig4 --out o --settle-time -1", "--settle-time -1: expected a time in"),
    ("run paper-fig4 --out o --save metrics --csv", "--csv needs the trajectory"),
    ("run paper-fig4 --out o --save metrics --figures", "--figures needs the trajectory"),
    ("run paper-fig4 --out o --inverse pseudo", "invalid choice: 'pseudo'"),
    ("run nonexistent --out o", "scenario 'nonexistent' is neither a file nor a built-in"),
    ("run missing.toml --out o", "scenario file 'missing.toml' does not exist"),
    ("show not-toml.toml", "not-toml.toml: not valid TOML"),
    ("show paper-fig4 --json --toml", "argument --toml: not allowed with argument --json"),
    # --- batch ------------------------------------------------------------------------
    ("batch paper-fig4 --vary control.k=1,2 --runs 0 --out sweep",
     "--runs 0: expected an integer >= 1"),
    ("batch paper-fig4 --vary control.k=1,2 --chunk-size 0 --out sweep",
     "--chunk-size 0: expected an integer >= 1"),
    ("batch paper-fig4 --vary control.k=1,2 --workers 0 --out sweep",
     "--workers 0: expected an integer >= 1"),
    ("batch paper-fig4 --vary control.k=1,2 --workers 10000 --out sweep",
     "--workers 10000: this process may use"),
    ("batch paper-fig4 --vary control.k=1,2 --seed -1 --out sweep",
     "--seed -1: expected an integer in 0..2**63 - 1"),
    ("batch paper-fig4 --out sweep", "--vary: give at least one FIELD=SPEC"),
    ("batch paper-fig4 --vary control.bogus=1,2 --out sweep", "control.bogus"),
    ("batch paper-fig4 --vary 'control.k=uniform(2, 1)' --out sweep", "needs B > A"),
    # --- compare, design, exosystem ---------------------------------------------------
    ("compare nonexistent --out cmp", "scenario 'nonexistent' is neither a file nor"),
    ("compare paper-fig4 --settle-time nan --out cmp", "--settle-time nan: expected a finite"),
    ("design paper-fig4 --rho 0", "--rho: '0': expected a number > 0"),
    ("design paper-fig4 --eps -1", "eps = -1.0: expected a finite number > 0"),
    ("design paper-fig4 --synthesize c --c-max -1", "--c-max: '-1': expected a number > 0"),
    ("design paper-fig4 --synthesize k --k-max nan", "--k-max: 'nan': expected a finite"),
    ("design paper-fig4 --weights 0,0", "weights must be >= 0, not both 0"),
    ("design paper-fig4 --synthesize z", "invalid choice: 'z'"),
    ("exosystem --omega nan 'sin(t)'", "--omega: 'nan': expected a finite number"),
    ("exosystem --omega 0 'sin(t)'", "--omega: '0': expected a number > 0"),
    ("exosystem --omega 1 --t0 inf 'sin(t)'", "--t0: 'inf': expected a finite number"),
    ("exosystem --omega 1 'bogus(t)'", "'bogus' at column 1 is not allowed"),
    # --- plot, animate, report, init ----------------------------------------------------
    ("plot nonexistent", "'nonexistent' does not exist: expected a run folder"),
    ("plot notarun", "'notarun' is a folder without result.nc"),
    ("plot notarun --what bogus", "plot --what 'bogus': unknown figure(s) bogus; expected "
                                  "comma-separated names among errors"),
    ("plot notarun --what ,", "plot --what '': unknown figure(s) (none given)"),
    ("plot notarun --format gif", "--format: 'gif': expected some of png, pdf, svg"),
    ("plot notarun --bound -1", "--bound: '-1': expected a number > 0"),
    ("animate notarun --out arms.gif --fps -1", "--fps: '-1': expected an integer >= 1"),
    ("animate notarun --out arms.gif --fps 0", "--fps: '0': expected an integer >= 1"),
    ("animate notarun --out arms.gif --max-frames 1", "expected fps > 0 and at least 2"),
    ("animate notarun --out arms.txt", "out = 'arms.txt': expected a .gif or .mp4 file"),
    ("animate notarun --out arms.gif", "'notarun' is a folder without result.nc"),
    ("report notarun --out r.html", "source = 'notarun' is not an armsync output folder"),
    ("report nonexistent --out r.html", "source = 'nonexistent' does not exist"),
    ("init a/b", "init: name = 'a/b': expected a name, not a path"),
    ("init x --from nonexistent", "scenario 'nonexistent' is neither a file nor"),
    ("init x --out afile", "init: 'afile' exists; choose another --out or add --force"),
    # --- issue 30: folders armsync did not write are never replaced or mixed into --------
    ("run paper-fig4 --out thesis", "--out 'thesis' is not a run folder that armsync may "
                                    "replace (no manifest.json; metrics.json: not written by "
                                    "armsync; thesis.tex: not written by armsync)"),
    ("run paper-fig4 --out webapp", "(its manifest.json is not armsync's (no \"schema\": "
                                    "\"armsync/run-folder\"); index.html: not written"),
    ("batch paper-fig4 --vary control.k=1,2 --out arun",
     "--out 'arun' is not a sweep's folder (it is the folder of a run (`armsync run`), not "
     "of a sweep)"),
    ("batch paper-fig4 --vary control.k=1,2 --out notarun",
     "--out 'notarun' is not a sweep's folder (no sweep.json; it holds notes.txt)"),
    # --- issue 30: inputs that ran silently wrong ----------------------------------------
    ("show comment.toml", "desired.x[1]: '#' at column 16 is not allowed (a comment: the "
                          "text after it would be ignored)"),
    ("batch paper-fig4 --vary 'control.lambda=[1, 2' --out sweep",
     "--vary 'control.lambda=[1, 2': the brackets of '[1, 2' are unbalanced or nested"),
    ("run tiny-period.toml --out o", "control.leader.period = 1e-300 s: shorter than "
                                     "1.86e-09 s"),
    ("run many-sends.toml --out o", "control.leader.period = 1e-08 s: 1,000,000,000 sends on "
                                    "the horizon [0, 10] s; expected at most 10,000,000"),
    ("run tiny-sampling.toml --out o", "control.sampling.period = 1e-12 s: shorter than"),
    ("run many-samples.toml --out o", "control.sampling.period = 1e-08 s: 1,000,000,000 "
                                      "control samples"),
    ("run tiny-min-interval.toml --out o", "control.leader.min_interval = 1e-12 s: shorter "
                                           "than 1.86e-09 s"),
    ("run tiny-delay.toml --out o", "control.leader.delay = 1e-12 s: shorter than 1.86e-09 s"),
    ("exosystem --omega 1e6 'sin(t)' 'cos(t)'", "is not a sum of sinusoids at omegas = "
                                                "[1000000.0] rad/s: the best fit is off by 1."),
    ("exosystem --omega 1e300 'sin(t)' 'cos(t)'", "omega = 1e+300 rad/s: float64 times on the "
                                                  "fit window [0, 100] s resolve its phase "
                                                  "only to"),
    # --- issue 30: unclear errors ----------------------------------------------------------
    ("run big-mu.toml --out o", "control.observer.mu = 1e+308: the observer's fastest mode "
                                "has the time constant"),
    ("run delay-max-alone.toml --out o", "control.leader.delay_max = 0.02 s: longer than the "
                                         "least time between messages"),
    ("run neighbour-drop.toml --out o", "control.neighbours.drop[1] = [1, 2]: expected 3 "
                                        "integers [sender, receiver, message number]"),
    ("run leader-drop.toml --out o", "control.leader.drop[1] = [1, 2, 3]: expected 2 integers "
                                     "[agent, message number]"),
    ("show agents-table.toml", "agents is one table ([agents]); expected one [[agents]] "
                               "table per arm"),
    ("show model-lengths.toml", "robots.arm_a.link_masses has 2 entries; expected 3 (one "
                                "per link) (the controller's model: control.model.arm_a sets "
                                "link_lengths on top of robots.arm_a)"),
    ("show model-kind.toml", "control.model.arm_a.kind = 'urdf': the model is "
                             "robots.arm_a's table with changes on top; its kind ('planar')"),
    ("show huge-c.toml", "control.c = 1e+308: expected a number <= 1e+100"),
    ("design huge-arm.toml", "robots.arm_a: link_lengths, link_masses and inertias give a "
                             "reach of 1e+200 m; expected at most 1e+100 m"),
    ("design huge-mass.toml", "give a mass matrix of more than float64 holds kg m^2"),
    # --- issue 30: URDF files (tests/test_urdf_errors.py has the rest) --------------------
    ("show scenario-fifo.toml", "scenario file 'scenario-fifo.toml' is not a regular file: "
                                "expected a TOML file"),
    ("show urdf-fifo.toml", "urdf-fifo.urdf' is a FIFO (named pipe): expected a URDF file "
                            "(a regular file)"),
    ("run urdf-fifo.toml --out o", "urdf-fifo.urdf' is a FIFO (named pipe)"),
    ("show urdf-folder.toml", "folder' is a folder: expected a URDF file (a regular file)"),
    ("show urdf-device.toml", "robots.arm_a.path = '/dev/null' is a character device: "
                              "expected a URDF file (a regular file)"),
    ("show urdf-passwd.toml", "passwd.txt' is not well-formed XML (line 1, column 1: Start "
                              "tag expected, '<' not found): expected a URDF file"),
    ("show urdf-link.toml", "urdf-link.urdf' is not well-formed XML (line 1, column 1"),
    ("show urdf-f01.toml", "urdf-f01.urdf' is not well-formed XML (line 1, column 23: "
                           "Premature end of data in tag link line 1): expected a URDF file"),
    ("run urdf-f01.toml --out o", "urdf-f01.urdf' is not well-formed XML (line 1, column 23"),
    ("show urdf-nan.toml", "robots.arm_a (urdf-nan.urdf): joint 'joint2' <origin xyz>[1] = "
                           "nan: expected a finite number"),
    ("run urdf-nan.toml --out o", "joint 'joint2' <origin xyz>[1] = nan"),
    ("show urdf-inf-mass.toml", "robots.arm_a (urdf-inf-mass.urdf): link 'link2' "
                                "<inertial><mass value> = inf: expected a finite number"),
    # --- issue 27 item 11: robots ---------------------------------------------------------
    ("show planar-2000.toml", "robots.arm_a.link_lengths has 2000 entries: armsync models "
                              "arms of at most 100 links"),
    ("show urdf-10000.toml", "robots.arm_a (urdf-10000.urdf): the file has 10000 <joint> "
                             "elements; armsync reads URDF files of at most 1000 joints"),
    ("show urdf-joint-rpy.toml", "robots.arm_a (urdf-joint-rpy.urdf): joint 'joint2' "
                                 "<origin rpy>[1] = inf: expected a finite number"),
    ("show urdf-inertial-origin.toml", "robots.arm_a (urdf-inertial-origin.urdf): link "
                                       "'link2' <inertial><origin xyz>[2] = nan: expected a "
                                       "finite number"),
    ("run urdf-inertial-origin.toml --out o", "<inertial><origin xyz>[2] = nan"),
    ("show urdf-prismatic.toml", "robots.arm_a (urdf-prismatic.urdf): prismatic joint "
                                 "'joint2' has no <limit>; expected <limit lower=... "
                                 "upper=...> [m]"),
    ("show urdf-two-leaves.toml", "robots.arm_a.tip is not set and the links fixed to 'link2' "
                                  "(the last moving link) end in 2 leaves, so the tool link "
                                  "is ambiguous; set robots.arm_a.tip to one of 'link2', "
                                  "'camera', 'tool'"),
    ("show paper-fig4 --set agents[2].x0=[5,0]", "agents[2].x0 = [5.0, 0.0]: robots.arm_b "
                                                 "cannot reach it: it is 5 m from the base, "
                                                 "beyond the arm's reach (2.67 m)"),
    ("show paper-fig4 --set agents[2].x0=[0.01,0]", "agents[2].x0 = [0.01, 0.0]: "
                                                    "robots.arm_b's inverse kinematics did "
                                                    "not converge"),
    ("run paper-fig4 --out o --set agents[1].x0=[1,2,3]", "agents[1].x0 has 3 entries; "
                                                          "expected 2, one per coordinate"),
    ("show paper-fig4 --set agents[1].q0_guess=[0,1]", "agents[1].q0_guess: only with x0"),
    ("ik paper-fig4 9 9", "X = [9.0, 9.0]: robots.arm_a cannot reach it: it is 12.73 m from "
                          "the base, beyond the arm's reach (2.7 m)"),
    ("ik panda-fig4 0.1 0.2", "X has 2 entries; expected 3, one per coordinate of the task "
                              "'position'"),
    # --- issue 27 item 11: files, CLI, numbers ---
    ("init x --out /proc/x.toml", "init --out '/proc/x.toml': the folder '/proc' is not "
                                  "writable"),
    ("batch paper-fig4 --vary control.k=1,2 --scheduler 'not a url' --out sweep",
     "--scheduler 'not a url': missing port number in address 'not a url'; expected a "
     "scheduler address SCHEME://HOST:PORT"),
    ("batch paper-fig4 --vary control.k=1,2 --scheduler foo://h:1 --out sweep",
     "--scheduler 'foo://h:1': unknown scheme 'foo'"),
    ("report cut-sweep --out r.html", "'cut-sweep/runs.parquet' (1,000 bytes) is not a "
                                      "readable Parquet table (truncated or damaged"),
    ("show deep.toml", "deep.toml: tables and arrays nested more than 32 levels deep"),
    ("run deep.toml --out o", "deep.toml: tables and arrays nested more than 32 levels deep"),
    ("init y --from deep.toml", "deep.toml: tables and arrays nested more than 32 levels"),
    ("show deep-table.toml", "deep-table.toml: tables and arrays nested more than 32 levels"),
    ("show paper-fig4 --set control.c=" + "[" * 5000 + "]" * 5000,
     "--set control.c=...: the value's arrays or tables nest more than 32 levels deep"),
    (" ".join(["exosystem", *[f"--omega {1 + i / 100:g}" for i in range(1000)], "'sin(t)'"]),
     "--omega given: 1,000 frequencies; expected at most 50 (the exosystem has 2 states per "
     "frequency and one for the offsets: S would be 2,001 x 2,001)"),
    ("show big-quantum.toml", "control.neighbours.quantum = 1e+300: expected at most 1e+06"),
    ("show huge-q0.toml", "agents[1].q0[1] = 1e+308: expected |q0| <= 1e+06 (rad or m)"),
    ("show huge-t1.toml", "simulation.t1 = 1e+300 s: expected |t1| <= 1e+09 s"),
    ("run huge-t1.toml --out o", "simulation.t1 = 1e+300 s: expected |t1| <= 1e+09 s"),
    ("show jordan.toml", "desired.S has a repeated eigenvalue 0 on the imaginary axis "
                         "without a full set of eigenvectors (a Jordan block)"),
]

def can_create_in(folder: Path) -> bool:
    """Whether a folder can be made in ``folder`` (os.access says yes to root even where
    the file system refuses)."""
    try:
        os.rmdir(tempfile.mkdtemp(dir=folder))
    except OSError:
        return False
    return True


NOT_WRITABLE = pytest.param(
    f"run paper-fig4 --out {READ_ONLY / 'armsync-out'}",
    f"the folder '{READ_ONLY}' is not writable",
    marks=pytest.mark.skipif(not READ_ONLY.is_dir() or can_create_in(READ_ONLY),
                             reason="no read-only /sys here"),
    id="out-not-writable")


@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> Path:
    """A folder with the bad files the table names: latin1.toml (a Latin-1 byte), the
    max-steps files, tiny-save-dt.toml (paper-fig4 saved every 1e-7 s), not-toml.toml,
    afile (a plain file), folder (an empty folder) and notarun (a folder of notes)."""
    root = tmp_path_factory.mktemp("bad-input")
    fig4 = export_toml(load_scenario("paper-fig4"))
    (root / "latin1.toml").write_bytes(b'name = "caf\xe9"\ndescription = "\xff"\n')
    solver = "[solver]\nmax_steps = {}\n\n[simulation]"
    (root / "max-steps.toml").write_text(fig4.replace("[simulation]",
                                                      solver.format(10**30), 1))
    (root / "max-steps-float.toml").write_text(fig4.replace("[simulation]",
                                                            solver.format("1e30"), 1))
    tiny = re.sub(r"save_dt = [0-9.e-]+", "save_dt = 1e-7", fig4, count=1)
    assert tiny != fig4
    (root / "tiny-save-dt.toml").write_text(tiny)
    (root / "not-toml.toml").write_text("name = \n")
    (root / "afile").write_text("not a folder\n")
    (root / "folder").mkdir()
    (root / "notarun").mkdir()
    (root / "notarun" / "notes.txt").write_text("mine\n")
    # issue 30: someone else's folders, an armsync run folder, and bad scenario files
    (root / "thesis").mkdir()
    (root / "thesis" / "metrics.json").write_text('{"accuracy": 0.93}\n')
    (root / "thesis" / "thesis.tex").write_text("draft\n")
    (root / "webapp").mkdir()
    (root / "webapp" / "manifest.json").write_text('{"name": "app", "start_url": "/"}\n')
    (root / "webapp" / "index.html").write_text("<p>app</p>\n")
    with staged_folder(root / "arun") as staging:
        (staging / "result.nc").write_text("a run\n")
    (root / "comment.toml").write_text(edited(fig4, '"2*sin(3*t + 1)"',
                                              '"2*sin(3*t + 1) # comment"'))
    one_agent = '[agents]\nrobot = "arm_a"\nq0 = [-0.0905, 1.2416]\n\n[graph]'
    (root / "agents-table.toml").write_text(
        re.sub(r"\[\[agents\]\].*\[graph\]", lambda m: one_agent, fig4, flags=re.S))
    net = export_toml(load_scenario("net-event"))
    for name, table in (("model-lengths", "link_lengths = [1.5, 1.2, 1.0]"),
                        ("model-kind", 'kind = "urdf"')):
        (root / f"{name}.toml").write_text(
            edited(net, "[control.leader]", f"[control.model.arm_a]\n{table}\n\n"
                                            "[control.leader]"))
    (root / "huge-c.toml").write_text(edited(fig4, "\nc = 8\n", "\nc = 1e308\n"))
    (root / "huge-arm.toml").write_text(edited(fig4, "link_lengths = [1.5, 1.2]",
                                               "link_lengths = [1e200, 1.2]"))
    (root / "huge-mass.toml").write_text(edited(fig4, "link_masses = [2.2, 1.8]",
                                                "link_masses = [1e308, 1.8]"))
    periodic = export_toml(load_scenario("net-periodic"))
    lossy = export_toml(load_scenario("net-lossy"))
    for name, text, old, new in [
            ("tiny-period", periodic, "period = 0.02", "period = 1e-300"),
            ("many-sends", periodic, "period = 0.02", "period = 1e-8"),
            ("tiny-sampling", lossy, "period = 0.001", "period = 1e-12"),
            ("many-samples", lossy, "period = 0.001", "period = 1e-8"),
            ("tiny-min-interval", lossy, "min_interval = 0.01", "min_interval = 1e-12"),
            ("tiny-delay", lossy, "delay = 0.01", "delay = 1e-12"),
            ("delay-max-alone", lossy, "delay = 0.01", "delay_max = 0.02"),
            ("neighbour-drop", lossy, "seed = 2", "seed = 2\ndrop = [[1, 2]]"),
            ("leader-drop", lossy, "seed = 1", "seed = 1\ndrop = [[1, 2, 3]]"),
            ("big-mu", export_toml(load_scenario("obs-event")), "mu = 8.0", "mu = 1e308")]:
        (root / f"{name}.toml").write_text(edited(text, old, new, first=True))
    urdf_files(root, fig4)
    robot_files(root, fig4)
    issue27_files(root, fig4)
    return root


def edited(text: str, old: str, new: str, *, first: bool = False) -> str:
    """``text`` with its one ``old`` (or, ``first``, the first: the leader's table comes
    before the neighbours') replaced by ``new``; the test fails where ``old`` is not there
    (once): the file would not be the bad one it is meant to be."""
    assert text.count(old) == 1 or (first and old in text), old
    return text.replace(old, new, 1)


def urdf_scenario(fig4: str, urdf: str) -> str:
    """paper-fig4 with arm_a read from the 2-link URDF ``urdf`` (arm_b: paper-2link-b)."""
    tail = 'task = "planar"\ngravity = [0.0, -9.81, 0.0]\n'
    tables = {"arm_a": f'kind = "urdf"\npath = "{urdf}"\n{tail}',
              "arm_b": f'kind = "urdf"\nmodel = "paper-2link-b"\n{tail}'}
    text, count = re.subn(r"\[robots\.(arm_[ab])\]\n(?:[a-z_]+ = .*\n)+",
                          lambda m: f"[robots.{m.group(1)}]\n{tables[m.group(1)]}", fig4)
    assert count == 2
    return text


def urdf_files(root: Path, fig4: str):
    """URDF files that are not URDF (a FIFO, a folder, a device, a text file, a link to
    it), not well-formed XML, or with a NaN origin and an infinite mass; one scenario each."""
    paper = shipped_urdf("paper-2link").read_text()
    os.mkfifo(root / "urdf-fifo.urdf")
    os.mkfifo(root / "scenario-fifo.toml")
    (root / "passwd.txt").write_text("root:x:0:0:root:/root:/bin/bash\n")
    (root / "urdf-link.urdf").symlink_to("passwd.txt")
    (root / "urdf-f01.urdf").write_text("<robot><link name='a'>")
    (root / "urdf-nan.urdf").write_text(edited(paper, '<origin xyz="1.5 0 0"',
                                               '<origin xyz="nan 0 0"'))
    (root / "urdf-inf-mass.urdf").write_text(edited(paper, '<mass value="1.8"/>',
                                                    '<mass value="inf"/>'))
    for name, urdf in [("fifo", "urdf-fifo.urdf"), ("folder", "folder"),
                       ("device", "/dev/null"), ("passwd", "passwd.txt"),
                       ("link", "urdf-link.urdf"), ("f01", "urdf-f01.urdf"),
                       ("nan", "urdf-nan.urdf"), ("inf-mass", "urdf-inf-mass.urdf")]:
        (root / f"urdf-{name}.toml").write_text(urdf_scenario(fig4, urdf))


def robot_files(root: Path, fig4: str):
    """Issue 27 item 11: a 2,000-link planar arm, a URDF chain of 10,000 moving links, an
    infinite joint rpy, a NaN inertial origin, a prismatic joint without limits and a last
    moving link with two fixed leaves (no tip given); one scenario each."""
    many = ", ".join(["0.01"] * 2000)
    (root / "planar-2000.toml").write_text(edited(fig4, "link_lengths = [1.5, 1.2]",
                                                  f"link_lengths = [{many}]"))
    body = ('<inertial><mass value="0.1"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" '
            'ixz="0" iyz="0"/></inertial>')
    chain = "".join(f'<link name="l{k}">{body}</link><joint name="j{k}" type="continuous">'
                    f'<parent link="l{k - 1}"/><child link="l{k}"/><origin xyz="0.01 0 0"/>'
                    '<axis xyz="0 0 1"/></joint>' for k in range(1, 10_001))
    (root / "urdf-10000.urdf").write_text(f'<robot name="long"><link name="l0"/>{chain}</robot>')
    paper = shipped_urdf("paper-2link").read_text()
    joint2 = '<origin xyz="1.5 0 0" rpy="0 0 0"/>'
    files = {
        "joint-rpy": edited(paper, joint2, '<origin xyz="1.5 0 0" rpy="inf 0 0"/>'),
        "inertial-origin": edited(paper, '<origin xyz="0.5 0 0" rpy="0 0 0"/>',
                                  '<origin xyz="0.5 nan 0" rpy="0 0 0"/>'),
        "prismatic": edited(paper, '<joint name="joint2" type="continuous">',
                            '<joint name="joint2" type="prismatic">'),
        "two-leaves": edited(paper, "</robot>", '<link name="camera"/><joint name="cam" '
                             'type="fixed"><parent link="link2"/><child link="camera"/>'
                             '<origin xyz="0.5 0.04 0"/></joint></robot>')}
    for name, text in files.items():
        (root / f"urdf-{name}.urdf").write_text(text)
    for name in ("10000", *files):
        (root / f"urdf-{name}.toml").write_text(urdf_scenario(fig4, f"urdf-{name}.urdf"))


def run_cli(argv: list[str], capsys) -> tuple[int, str]:
    """``armsync.cli.main(argv)``'s exit code (argparse's SystemExit included) and
    stderr."""
    code, _, err = shared_run_cli(argv, capsys)
    return code, err


@pytest.mark.parametrize("command, expected", [*CATALOGUE, NOT_WRITABLE])
def test_bad_input_exits_2_with_a_message(command, expected, workspace, no_simulation,
                                          monkeypatch, capsys):
    monkeypatch.chdir(workspace)
    before = sorted(p.name for p in workspace.iterdir())
    code, err = run_cli(shlex.split(command), capsys)
    assert code == EXIT_BAD_INPUT, err
    assert expected in err
    assert "Traceback" not in err and "root:x:" not in err  # no file quoted
    # nothing was written, not even a folder
    assert sorted(p.name for p in workspace.iterdir()) == before


def test_the_catalogue_lists_each_command_once():
    commands = [command for command, _ in CATALOGUE]
    assert len(commands) == len(set(commands))


def test_a_closed_stdout_ends_quietly_with_141(tmp_path):
    """`armsync show paper-fig4 | head`: the reader is gone before anything is written
    (the read end is closed first, so the first write fails every time)."""
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        done = subprocess.run([sys.executable, "-m", "armsync.cli", "show", "paper-fig4"],
                              stdout=write_end, stderr=subprocess.PIPE, text=True,
                              timeout=120)
    finally:
        os.close(write_end)
    assert done.returncode == EXIT_BROKEN_PIPE == 141
    assert done.stderr == ""


# --- issue 27 item 11: files, CLI, numbers ----------------------------------------------
def issue27_files(root: Path, fig4: str):
    """A sweep folder whose runs.parquet is cut short, TOML files nested 5,000 levels deep
    (arrays, inline tables), and scenarios with a 1e300 quantum, q0 = [1e308, 1.6],
    t1 = 1e300 and an exosystem S with a Jordan block at 0."""
    import pandas as pd

    (root / "cut-sweep").mkdir()
    (root / "cut-sweep" / "sweep.json").write_text("{}\n")
    table = root / "cut-sweep" / "runs.parquet"
    pd.DataFrame({"run": range(500), "control.k": [1.0 + i for i in range(500)]}).to_parquet(
        table, index=False)
    assert table.stat().st_size > 1000
    with open(table, "r+b") as fh:
        fh.truncate(1000)
    deep = "[" * 5000 + "]" * 5000
    (root / "deep.toml").write_text(edited(fig4, "[simulation]\n",
                                           f"[simulation]\nnest = {deep}\n"))
    (root / "deep-table.toml").write_text(
        edited(fig4, "[simulation]\n", "[simulation]\nnest = " + "{a = " * 5000 + "1"
               + "}" * 5000 + "\n"))
    lossy = export_toml(load_scenario("net-lossy"))
    (root / "big-quantum.toml").write_text(edited(lossy, "seed = 2", "seed = 2\nquantum = 1e300"))
    (root / "huge-q0.toml").write_text(edited(fig4, "q0 = [-0.0905, 1.2416]", "q0 = [1e308, 1.6]"))
    (root / "huge-t1.toml").write_text(edited(fig4, "t1 = 10.0", "t1 = 1e300"))
    jordan = ('[desired]\nkind = "exosystem"\nS = [[0.0, 1.0], [0.0, 0.0]]\n'
              'C = [[1.0, 0.0], [0.0, 1.0]]\nw0 = [1.0, 1.0]\n')
    (root / "jordan.toml").write_text(
        re.sub(r"\[desired\]\nx = .*\n", lambda m: jordan, fig4, count=1))
    assert "Jordan" not in fig4 and "kind = \"exosystem\"" in (root / "jordan.toml").read_text()


@pytest.mark.skipif(not READ_ONLY.is_dir() or can_create_in(READ_ONLY),
                    reason="no read-only /sys here")
def test_init_into_a_read_only_folder_is_one_line(tmp_path, monkeypatch, capsys):
    """`armsync init x` in a read-only folder (and --out into one): exit 2 naming the
    folder; before, a traceback from tempfile."""
    monkeypatch.chdir(READ_ONLY)
    code, err = run_cli(["init", "x"], capsys)
    assert code == EXIT_BAD_INPUT
    assert err.strip() == ("armsync: error: init: the file 'x.toml': the folder '.' is not "
                           "writable (Operation not permitted); expected a place this user "
                           "may write to"), err
    code, err = run_cli(["init", "x", "--out", str(READ_ONLY / "sub" / "x.toml")], capsys)
    assert code == EXIT_BAD_INPUT and f"the folder '{READ_ONLY}' is not writable" in err


def test_design_names_its_folder_within_100_characters_of_a_300_character_name(
        tmp_path, monkeypatch, capsys):
    """The default --out of `armsync design` comes from the scenario's name: a 300-character
    name gives out/design-NAME with NAME cut to armsync.io.names.NAME_MAX (100) characters,
    not a file name past the system's 255 bytes."""
    import armsync.report.design_report
    import armsync.scenario.run
    from armsync.io.names import NAME_MAX

    # design_report binds run_scenario when first imported, which may have been under
    # another test's no_simulation: this test simulates
    monkeypatch.setattr(armsync.report.design_report, "run_scenario",
                        armsync.scenario.run.run_scenario)
    monkeypatch.chdir(tmp_path)
    raw = load_scenario("paper-fig4").raw
    (tmp_path / "long.toml").write_text(export_toml(load_scenario(
        {**raw, "name": "n" * 300, "simulation": {**raw["simulation"], "t1": 0.2},
         "output": {**raw["output"], "settle_time": 0.1}})))  # design runs it for delta
    code, err = run_cli(["design", "long.toml"], capsys)
    assert code == 0, err
    assert [p.name for p in (tmp_path / "out").iterdir()] == ["design-" + "n" * NAME_MAX]


def test_a_vary_list_of_100000_values_is_read_in_seconds():
    """`--vary control.k=1,2,...,100000` written out (from a script: a shell refuses one
    argument that long, E2BIG): read and planned in seconds, the runs as many as values."""
    import time

    from armsync.sweep import parse_vary
    from armsync.sweep.plan import plan_sweep

    text = "control.k=" + ",".join(str(1 + i) for i in range(100_000))
    start = time.perf_counter()
    plan = plan_sweep(load_scenario("paper-fig4"), [parse_vary(text)], runs=1, seed=0)
    assert time.perf_counter() - start < 20  # 0.8 s here
    assert plan.n_runs == 100_000


@pytest.mark.parametrize("full_at", ["result.nc", "result.csv", "result-wide.csv"])
def test_a_disk_that_fills_up_mid_write_leaves_the_old_run_whole(full_at, tmp_path,
                                                                   monkeypatch, capsys):
    """ENOSPC while result.nc or the CSV tables are written (simulated: the writer puts part
    of the file down, then raises OSError(ENOSPC)): exit 2 with "no space", the previous run folder
    byte for byte as it was, nothing left beside it (armsync.io.staged_folder)."""
    import errno

    import pandas as pd

    raw = load_scenario("paper-fig4").raw
    scenario = tmp_path / "short.toml"
    scenario.write_text(export_toml(load_scenario(
        {**raw, "simulation": {**raw["simulation"], "t1": 0.05},
         "output": {**raw["output"], "settle_time": 0.02}})))
    out = tmp_path / "runs" / "run"
    code, err = run_cli(["run", str(scenario), "--out", str(out), "--quiet"], capsys)
    assert code == 0, err
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    real_to_csv = pd.DataFrame.to_csv

    def filling(frame, path, *args, **kwargs):
        if not str(path).startswith(str(out.parent / f".{out.name}")) or \
                not Path(path).name.startswith(f".{full_at}."):
            return real_to_csv(frame, path, *args, **kwargs)
        Path(path).write_text("t [s],agent\n0.0,")  # part of the file, then the disk is full
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(pd.DataFrame, "to_csv", filling)
    import armsync.result
    from armsync.io import atomic_write

    real_netcdf = armsync.result.Result.save_netcdf

    def netcdf_filling(result, path):  # the bytes of result.nc meet a full disk
        if full_at != "result.nc":
            return real_netcdf(result, path)

        def write(tmp):
            Path(tmp).write_bytes(b"\x89HDF\r\n")
            raise OSError(errno.ENOSPC, "No space left on device", tmp)

        return atomic_write(path, write)

    monkeypatch.setattr(armsync.result.Result, "save_netcdf", netcdf_filling)
    code, err = run_cli(["run", str(scenario), "--out", str(out), "--quiet", "--csv",
                         "--wide-csv"], capsys)
    assert code == EXIT_BAD_INPUT, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert lines == [f"armsync: error: no space left on the device writing "
                     f"'{out / full_at}' (No space left on device); nothing half-written was "
                     "left and an earlier output there is unchanged; free some space or "
                     "choose another --out"], err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert [p.name for p in out.parent.iterdir()] == ["run"]
