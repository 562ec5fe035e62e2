"""The named scenarios, one module per family: every module of this package is imported
(and its scenarios registered) before the registry's first look-up
(`cvdrake.diagrams.scenario.registered`), so a new scenario is one new module here."""

from cvdrake.diagrams.config import unknown_name
from cvdrake.diagrams.scenario import Scenario, registered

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
