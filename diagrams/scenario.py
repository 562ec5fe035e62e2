"""The scenario registry: named, configurable experiments.

A scenario is a name, a one-line summary, a default config (nested dict; every scenario has
`duration` [s] and an `integrator` table) and a function `simulate(config, seed, progress)`
that builds its Diagram, runs it and returns a `ScenarioOutput`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from diagrams.config import ConfigError

__all__ = ["Scenario", "ScenarioOutput", "register", "get_scenario", "scenario_names"]


@dataclass
class ScenarioOutput:
    """What a scenario's run gives back: the Diagram it ran, the logged series, its metrics
    (name -> float), the simulated time (s) and its figures (file stem -> function of the
    series returning a matplotlib Figure)."""

    diagram: object
    series: dict
    metrics: dict
    sim_time_s: float
    figures: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Scenario:
    name: str
    summary: str
    defaults: dict
    simulate: Callable[..., ScenarioOutput]
    choices: dict = field(default_factory=dict)


_REGISTRY: dict[str, Scenario] = {}


def register(scenario: Scenario) -> Scenario:
    """Add a scenario to the registry (names are unique)."""
    if scenario.name in _REGISTRY:
        raise ValueError(f"scenario {scenario.name!r} registered twice")
    for key in ("duration", "integrator"):
        if key not in scenario.defaults:
            raise ValueError(f"scenario {scenario.name!r}: defaults lack '{key}'")
    _REGISTRY[scenario.name] = scenario
    return scenario


def _load():
    import diagrams.scenarios  # noqa: F401  (registers the scenarios)


def scenario_names() -> list[str]:
    """Names of all registered scenarios, sorted."""
    _load()
    return sorted(_REGISTRY)


def get_scenario(name: str) -> Scenario:
    """The scenario called `name`; ConfigError listing the available ones otherwise."""
    _load()
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ConfigError(
            f"unknown scenario '{name}'; available: {', '.join(sorted(_REGISTRY))}"
        ) from None
