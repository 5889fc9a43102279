"""Scenario files (TOML): schema, validation with field paths, built-in scenarios, runner."""

from armsync.scenario.run import run_scenario
from armsync.scenario.schema import (Scenario, build_control, build_network, builtin_names,
                                     load_scenario, scenario_from_dict)

__all__ = [
    "Scenario",
    "build_control",
    "build_network",
    "builtin_names",
    "load_scenario",
    "run_scenario",
    "scenario_from_dict",
]
