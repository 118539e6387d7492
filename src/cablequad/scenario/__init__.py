"""Scenario files: one TOML file describes a whole run: the model, the initial state, the controller, the
simulation (and, for ``cablequad montecarlo``, the distributions).

- :mod:`.tables`: the ``[vehicle]``, ``[cable]``, ``[environment]``, ``[initial]`` and ``[simulation]`` tables
  (the ``[controller]`` kinds are :data:`cablequad.control.CONTROLLER_CONFIGS`);
- :mod:`.model`: the whole file with its checks across tables, and the validated :class:`Scenario`;
- :mod:`.load`: reading files, TOML text and mappings.

``docs/scenario-keys.md`` lists every table and key with its type, default, unit, bounds and meaning (generated
from the models). Every number must be finite (TOML's ``nan`` and ``inf`` are refused); TOML integers are
accepted where floats are expected; booleans must be TOML booleans.
"""

from .load import load_scenario, scenario_from_dict, scenario_from_toml_text
from .model import Scenario, SimulationConfig

__all__ = ["Scenario", "SimulationConfig", "load_scenario", "scenario_from_dict", "scenario_from_toml_text"]
