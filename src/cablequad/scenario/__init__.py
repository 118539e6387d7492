"""Scenario files: the schema of a whole run and its loaders."""

from .schema import Scenario, SimulationConfig, load_scenario, scenario_from_dict, scenario_from_toml_text

__all__ = ["Scenario", "SimulationConfig", "load_scenario", "scenario_from_dict", "scenario_from_toml_text"]
