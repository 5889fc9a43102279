"""examples/: every scenario loads, says what it shows and how to run it, is listed in
examples/README.md, and the planar ones run a cut-short horizon to the end (issue 16).
The full runs and their numbers are in examples/README.md."""

from __future__ import annotations

import copy
import re
from pathlib import Path

import pytest

from armsync.scenario import load_scenario, run_scenario

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
FILES = sorted(EXAMPLES.glob("*.toml"))
SHORT_T1 = 0.3  # s


def test_there_are_examples():
    assert len(FILES) >= 5


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_an_example_loads_and_explains_itself(path):
    text = path.read_text()
    assert text.startswith("# What it shows:"), path.name
    assert f"armsync run examples/{path.name} --out" in text
    scenario = load_scenario(path)
    assert scenario.name == path.stem
    assert f"`{path.name}`" in (EXAMPLES / "README.md").read_text()


def is_networked(path: Path) -> bool:
    return 'law = "networked"' in path.read_text()


# The networked law's compile costs 20-30 s on 2 shared cores: those runs are opt-in.
PLANAR = [pytest.param(p, id=p.stem, marks=[pytest.mark.slow] if is_networked(p) else [])
          for p in FILES if 'kind = "urdf"' not in p.read_text()]


def test_my_network_is_what_init_writes():
    from armsync.scenario.init import init_scenario

    text = (EXAMPLES / "my-network.toml").read_text()
    assert text.endswith(init_scenario("my-network"))


@pytest.mark.parametrize("path", PLANAR)
def test_a_planar_example_runs_a_short_horizon(path):
    raw = copy.deepcopy(load_scenario(path).raw)
    raw["simulation"]["t1"] = SHORT_T1
    raw["output"]["settle_time"] = 0.0
    result = run_scenario(load_scenario(raw))
    assert result.status.code == "ok", result.status
    assert result.t[-1] == pytest.approx(SHORT_T1)


def test_every_example_file_the_docs_name_exists():
    """Every ``examples/X.toml`` the docs name, and every bare ``X.toml`` a command line of
    the docs runs (``armsync batch my-networked.toml``), is in examples/; not those a page
    defines itself (a ```toml block's ``name``) or stands for any file (my-scenario)."""
    docs = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    texts = [doc.read_text() for doc in docs]
    defined = {"my-scenario.toml"} | {
        f"{name}.toml" for text in texts
        for block in re.findall(r"```toml\n(.*?)```", text, re.S)
        for name in re.findall(r'^name = "([\w-]+)"', block, re.M)}
    named = set()
    for text in texts:
        named |= set(re.findall(r"examples/([\w.-]+\.toml)", text))
        named |= set(re.findall(r"armsync \w+ ([\w-]+\.toml)", text)) - defined
    missing = sorted(n for n in named if not (EXAMPLES / n).is_file())
    assert not missing, f"the docs name examples that do not exist: {missing}"


def test_the_docs_minimal_scenario_runs_a_short_horizon(tmp_path):
    text = (ROOT / "docs" / "scenarios.md").read_text()
    block = re.findall(r"```toml\n(.*?)```", text, re.S)[0]
    path = tmp_path / "two-arms.toml"
    path.write_text(block)
    raw = copy.deepcopy(load_scenario(path).raw)
    raw["simulation"]["t1"] = SHORT_T1
    result = run_scenario(load_scenario(raw))
    assert result.status.code == "ok", result.status
    assert result.t[-1] == pytest.approx(SHORT_T1)
