"""The named scenarios: importing this package registers them all."""

from cvdrake.diagrams.config import ConfigError
from cvdrake.diagrams.scenario import Scenario, registered
from cvdrake.diagrams.scenarios import (  # noqa: F401
    attitude,
    car,
    cascade,
    cv,
    fault_tolerant,
    filters,
    fro,
    rigid_body,
    rotor_failure,
    vehicles,
)

__all__ = ["get_scenario", "scenario_names"]


def scenario_names() -> list[str]:
    """Names of all scenarios, sorted."""
    return sorted(registered())


def get_scenario(name: str) -> Scenario:
    """The scenario called `name`; ConfigError listing the available ones otherwise."""
    scenarios = registered()
    try:
        return scenarios[name]
    except KeyError:
        raise ConfigError(
            f"unknown scenario '{name}'; available: {', '.join(sorted(scenarios))}"
        ) from None
