"""The named scenarios: importing this package registers them all."""

from cvdrake.diagrams.config import unknown_name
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
    """The scenario called `name`; ConfigError naming the closest ones otherwise."""
    scenarios = registered()
    try:
        return scenarios[name]
    except KeyError:
        raise unknown_name("scenario", name, scenarios, "cvdrake list") from None
