"""The old import path of the scenario loaders, kept until its importers (cli, studies.paper,
studies.campaigns.worker, the package root, benchmarks) import from :mod:`cablequad.scenario`."""

from . import Scenario, SimulationConfig, load_scenario, scenario_from_dict, scenario_from_toml_text

__all__ = ["Scenario", "SimulationConfig", "load_scenario", "scenario_from_dict", "scenario_from_toml_text"]
