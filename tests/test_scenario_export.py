"""`export_toml`: every built-in, exported and loaded back from the file, is the same
scenario (issue 16: `armsync show SCENARIO --toml`)."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from armsync.scenario import builtin_names, load_scenario
from armsync.scenario.edit import compact_toml, export_toml, table_toml


@pytest.fixture(scope="module")
def builtins():
    return {name: load_scenario(name) for name in builtin_names()}


def test_there_are_builtins_to_export(builtins):
    assert {"paper-fig4", "net-event", "panda-fig4"} <= set(builtins)


@pytest.mark.parametrize("name", builtin_names())
def test_export_loads_back_to_the_same_scenario(builtins, name, tmp_path):
    scenario = builtins[name]
    text = export_toml(scenario)
    assert text.startswith("# ") and name in text.splitlines()[0]  # the header names it
    path = tmp_path / "exported.toml"  # another file name: the name must come from the text
    path.write_text(text)
    again = load_scenario(path)
    assert again.raw == scenario.raw
    assert again.name == scenario.name
    np.testing.assert_array_equal(again.q0, scenario.q0)
    np.testing.assert_array_equal(again.dq0, scenario.dq0)
    assert again.graph.edges() == scenario.graph.edges()
    np.testing.assert_array_equal(again.control.k, scenario.control.k)
    np.testing.assert_array_equal(again.control.pinned, scenario.control.pinned)
    assert (again.control.law, again.control.lam, again.control.c) == \
        (scenario.control.law, scenario.control.lam, scenario.control.c)
    assert again.solver == scenario.solver
    assert again.t_span == scenario.t_span
    assert (again.save_dt, again.settle_time) == (scenario.save_dt, scenario.settle_time)
    assert getattr(again.desired, "expressions", None) == \
        getattr(scenario.desired, "expressions", None)


def test_export_keeps_a_name_taken_from_the_file_name(tmp_path):
    raw = dict(load_scenario("paper-fig5").raw)
    del raw["name"]
    source = tmp_path / "from-file-name.toml"
    source.write_text(table_toml(raw))
    first = load_scenario(source)
    assert first.name == "from-file-name"
    moved = tmp_path / "other.toml"
    moved.write_text(export_toml(first))
    assert load_scenario(moved).name == "from-file-name"


def test_compact_toml_puts_short_arrays_on_one_line_and_keeps_long_ones():
    text = 'a = [\n    1.5,\n    2,\n]\nb = [\n    [\n        0.0,\n        0.6,\n    ],\n]\n'
    long = "c = [\n" + "".join(f"    {i}.123456789,\n" for i in range(20)) + "]\n"
    out = compact_toml(text + long)
    assert "a = [1.5, 2]" in out and "b = [[0.0, 0.6]]" in out
    assert "c = [\n" in out  # 20 long numbers do not fit on a line
    assert tomllib.loads(out) == tomllib.loads(text + long)
