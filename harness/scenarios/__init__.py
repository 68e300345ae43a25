"""Named, declarative scenario configs: the seed's figures and what a user derives from them.

A scenario is a frozen value; `--set KEY=VALUE` and `with_overrides` make a new one with
dataclasses.replace, so configs pickle, compare and print, and nothing is global.

  configs    the sections (SimConfig, WindConfig, TimingConfig, SensorConfig) and Scenario
  named      the registry of named scenarios: names(), get()
  overrides  with_overrides, settable_keys, with_requirements, config_hash
  configurations  Configuration (a resolved, hashed, named scenario), configurations (the
             sweep grid), resolve (as `run` resolves its arguments), replay_words
"""

from harness.scenarios.configs import (
    AIR_DENSITY,
    AIR_VISCOSITY,
    BUILTIN_CONTROLLERS,
    GUSTS,
    INTEGRATORS,
    LATENCIES,
    MAX_CPU_FACTOR,
    MODELS_DIR,
    PLANTS,
    Scenario,
    SensorConfig,
    SimConfig,
    TimingConfig,
    WindConfig,
)
from harness.scenarios.configurations import (
    Configuration,
    Sweep,
    configurations,
    parse_sweep,
    replay_words,
    resolve,
)
from harness.scenarios.named import builtin_names, get, names
from harness.scenarios.overrides import (
    POINT_MASS_ONLY,
    config_hash,
    settable_keys,
    with_overrides,
    with_requirements,
)

__all__ = ["AIR_DENSITY", "AIR_VISCOSITY", "BUILTIN_CONTROLLERS", "GUSTS", "INTEGRATORS",
           "LATENCIES", "MAX_CPU_FACTOR", "MODELS_DIR", "PLANTS", "POINT_MASS_ONLY",
           "Configuration", "Scenario",
           "SensorConfig", "SimConfig", "Sweep", "TimingConfig", "WindConfig", "builtin_names",
           "config_hash",
           "configurations", "get", "names", "parse_sweep", "replay_words", "resolve",
           "settable_keys", "with_overrides", "with_requirements"]
