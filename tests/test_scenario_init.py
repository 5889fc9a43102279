"""`init_scenario`: a new user's starting file, from the template or from a scenario
(issue 16: `armsync init NAME [--from SOURCE]`)."""

from __future__ import annotations

import copy
import shutil
import tomllib

import pytest

from armsync.errors import ScenarioError
from armsync.scenario import load_scenario, run_scenario
from armsync.scenario.edit import table_toml
from armsync.scenario.init import init_scenario

SHORT_T1 = 0.3  # s: enough to compile and step through the start of each law


def short_run(path):
    """Load the file, cut its horizon to SHORT_T1 through the raw table, run it."""
    raw = copy.deepcopy(load_scenario(path).raw)
    raw["simulation"]["t1"] = SHORT_T1
    raw.setdefault("output", {})["settle_time"] = 0.0
    return run_scenario(load_scenario(raw))


def test_the_template_loads_and_runs(tmp_path):
    text = init_scenario("mine")
    assert text.count("\n#") > 20  # it explains itself
    path = tmp_path / "mine.toml"
    path.write_text(text)
    scenario = load_scenario(path)
    assert scenario.name == "mine"
    assert scenario.control.pinned.tolist() == [True, False, False, False]
    assert 1 <= scenario.t_span[1] <= 10  # a horizon of a few seconds
    result = short_run(path)
    assert result.status.code == "ok"
    assert result.t[-1] == pytest.approx(SHORT_T1)


def test_from_a_builtin_keeps_its_comments_and_runs(tmp_path):
    text = init_scenario("mine", source="paper-fig4")
    assert text.startswith("# Made by `armsync init mine` from the built-in scenario "
                           "paper-fig4.")
    assert "The paper gives no initial conditions" in text  # paper-fig4's own comment
    path = tmp_path / "mine.toml"
    path.write_text(text)
    scenario, builtin = load_scenario(path), load_scenario("paper-fig4")
    assert scenario.name == "mine"
    assert {**scenario.raw, "name": "paper-fig4"} == builtin.raw
    assert short_run(path).status.code == "ok"


def test_from_a_file_and_a_file_without_a_name(tmp_path):
    raw = dict(load_scenario("paper-fig5").raw)
    del raw["name"]
    source = tmp_path / "nameless.toml"
    source.write_text("# my own notes\n" + table_toml(raw))
    text = init_scenario("copy", source=source)
    assert f"from the file {source}" in text and "# my own notes" in text
    data = tomllib.loads(text)
    assert data == {**raw, "name": "copy"}


def test_a_relative_urdf_path_is_made_absolute(tmp_path):
    from armsync.robots.urdf import shipped_urdf

    raw = copy.deepcopy(load_scenario("panda-fig4").raw)
    for table in raw["robots"].values():
        del table["model"]
        table["path"] = "arm.urdf"
    shutil.copy(shipped_urdf("panda"), tmp_path / "arm.urdf")
    (tmp_path / "s.toml").write_text(table_toml(raw))
    data = tomllib.loads(init_scenario("moved", source=tmp_path / "s.toml"))
    assert data["name"] == "moved"
    for table in data["robots"].values():
        assert table["path"] == str(tmp_path.resolve() / "arm.urdf")


@pytest.mark.parametrize("name, says", [
    ("", "non-empty"), ("   ", "non-empty"), ("a/b", "not a path"), ("..\\x", "not a path"),
    ("..", "not a path"), ("tab\there", "control"), ("mine.toml", "without '.toml'"),
    (3, "non-empty"),
])
def test_a_bad_name_is_refused(name, says):
    with pytest.raises(ScenarioError, match=r"^init: name = ") as info:
        init_scenario(name)
    assert says in str(info.value)


def test_a_name_that_needs_quoting_is_written_as_toml():
    text = init_scenario('my "quoted" run')
    assert tomllib.loads(text)["name"] == 'my "quoted" run'


def test_an_unknown_source_is_refused():
    with pytest.raises(ScenarioError, match="neither a file nor a built-in"):
        init_scenario("mine", source="no-such-scenario")
