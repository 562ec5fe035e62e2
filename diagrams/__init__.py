"""Wiring and running: closed loops, the named scenarios, logging, plotting, results.

`diagrams.run(name, overrides)` runs a scenario and returns a `RunResult`;
`diagrams.scenario_names()` lists them.
"""

from diagrams.runner import RunResult, run
from diagrams.scenarios import get_scenario, scenario_names

__all__ = ["run", "RunResult", "scenario_names", "get_scenario"]
