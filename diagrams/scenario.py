"""The scenario registry: named, configurable experiments (the catalogue of the project's
scenarios is `cvdrake.diagrams.scenarios`).

A scenario is a name, a one-line summary, a default config (nested dict; every scenario has
`duration` [s] and an `integrator` table) and a function `simulate(config, seed, progress)`
that builds its Diagram, runs it and returns a `ScenarioOutput`. Its declarations tell the
config parser and the runner what a valid config and a successful run are:

- every key of the defaults is declared (unit, meaning, range, choices, matrix size): in
  `cvdrake.diagrams.glossary` for the shared ones, in the scenario's own `keys` (dotted
  key -> `cvdrake.declarations.Key`) for a key only it has; `register` refuses a key
  without a declaration and takes each key's range, choices and matrix size from it
  unless the scenario narrows them:
- `choices`: dotted key -> allowed strings (or a function returning them);
- `ranges`: dotted key -> inclusive (low, high) for a number or every entry of a list
  (`float("inf")` for an open end; for a matrix key, bounds on its eigenvalues);
- `matrix_keys`: dotted key -> n, for gains and inertias given as a number, a diagonal or a
  full n x n matrix (read with `cvdrake.diagrams.config.as_matrix`);
- `metric_limits`: metric name -> largest value of a run that converged; a finished run
  beyond it has status "diverged", or "unsettled" if it was shorter than the scenario's
  `settling_horizon`;
- `settling_horizon`: the shortest run [s] whose end-of-run metrics the limits judge: a
  number or a function of the config; if not declared, the `settle_time` where the
  scenario has one (its metrics are taken after it: the larger of the config's and the
  default), else the default duration. A run shorter than it that misses a limit has not
  had the time to settle;
- `check(config)`: the checks of a resolved config that need more than a key's own
  declaration and no built loop (a key the chosen kind does not read, a path the car cannot
  turn): ConfigError, so that a campaign can check its values before any run;
- `dependent_defaults(defaults, config) -> defaults` (or a tuple of such rules, applied in
  order): defaults that follow a choice the user made (the body of the chosen vehicle, the
  parameters of the chosen law); the overrides are applied to what they return;
- `scene(config, series) -> Scene | None`: the run in space (`cvdrake.diagrams.scene`),
  for its 3-D replay and its `path3d.png` (None when the series hold no body: a run that
  stopped before logging one); a scenario with one takes the config key `replay` (default
  true: write `replay.html`);
- `thesis`: what it reproduces (sections, figures, tables), or that it goes beyond;
- `batched(config) -> BatchPlan`, `batch_keys`: its runs of one config but the dotted
  `batch_keys` (their start) as a batch (`cvdrake.diagrams.batch`), for campaigns;
  BatchUnavailable where that config cannot run so. The plan's `measure` raises a
  verdict (SimulationError) as `simulate` does where a finished run is not a success.

`register` refuses declarations that name no config value or that the defaults break.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable

from cvdrake.diagrams.config import (
    ConfigError,
    brief,
    check_declarations,
    choice_values,
    flatten,
    plain_copy,
    resolve_config,
)
from cvdrake.declarations import Key
from cvdrake.registry import Registry
from cvdrake.diagrams.glossary import LAW_TABLES, RENAMED_KEYS, declaration, laws_taking

__all__ = ["Scenario", "ScenarioOutput", "register", "unregister", "registered",
           "engine_of_runs"]


@dataclass
class ScenarioOutput:
    """What a scenario's run gives back: the Diagram it ran, the logged series, its metrics
    (name -> float), the simulated time (s), its figures (file stem -> function of the
    series returning a matplotlib Figure), its tables (file stem -> plain text), the
    engine that ran ("fast" or "reference") and, when that is not the engine asked for,
    the one-line reason (a scenario of several runs: `engine_of_runs`), and whether its
    actuators can do what the law asked (`cvdrake.diagrams.metrics.Feasibility`; None
    where it has no actuator limits), and `notes` (metric -> a few words on what its
    value means in this run, e.g. "never left the 0.05 m tube" for a recovery time 0)."""

    diagram: object
    series: dict
    metrics: dict
    sim_time_s: float
    figures: dict = field(default_factory=dict)
    tables: dict = field(default_factory=dict)
    engine: str = "reference"
    engine_note: str | None = None
    feasibility: object = None
    notes: dict = field(default_factory=dict)


def engine_of_runs(runs) -> dict:
    """`ScenarioOutput`'s `engine` and `engine_note` for a scenario made of several runs,
    `runs` (label, engine, note) triples: the engine they all ran on ("mixed" where they
    differ) and each distinct note after the labels of the runs it is of, joined."""
    engines, labels = set(), {}
    for label, engine, note in runs:
        engines.add(engine)
        if note:
            labels.setdefault(note, []).append(label)
    return {"engine": engines.pop() if len(engines) == 1 else "mixed",
            "engine_note": "; ".join(f"{', '.join(who)}: {note}"
                                     for note, who in labels.items()) or None}


@dataclass(frozen=True)
class Scenario:
    """A named experiment and its declarations (see the module doc)."""

    name: str
    summary: str
    defaults: dict
    simulate: Callable[..., ScenarioOutput]
    choices: dict = field(default_factory=dict)
    ranges: dict = field(default_factory=dict)
    matrix_keys: dict = field(default_factory=dict)
    metric_limits: dict = field(default_factory=dict)
    settling_horizon: float | Callable[[dict], float] | None = None
    check: Callable[[dict], object] | None = None
    dependent_defaults: Callable[[dict, dict], dict] | tuple | None = None
    scene: Callable[[dict, dict], object] | None = None
    thesis: str = ""
    batched: Callable[[dict], object] | None = None
    batch_keys: tuple = ()
    keys: dict = field(default_factory=dict)

    def declaration(self, key: str):
        """The `Key` of a dotted config key: the scenario's own, else the glossary's
        (`cvdrake.diagrams.glossary.declaration`); KeyError if it has none."""
        return self.keys[key] if key in self.keys else declaration(key)

    def choices_of(self, key: str) -> tuple | None:
        """The allowed strings of the dotted `key` now (None where it has no choices)."""
        return choice_values(self.choices.get(key))

    def horizon(self, config: dict) -> float:
        """The settling horizon [s] of a run with the resolved `config` (module doc)."""
        if callable(self.settling_horizon):
            return float(self.settling_horizon(config))
        if self.settling_horizon is not None:
            return float(self.settling_horizon)
        if "settle_time" in self.defaults:
            return max(float(config.get("settle_time", 0.0)),
                       float(self.defaults["settle_time"]))
        return float(self.defaults["duration"])

    def resolve(self, overrides: dict) -> dict:
        """The defaults with `overrides` (nested or dotted keys), validated against the
        declarations (ConfigError); the defaults that follow a choice are applied first
        (the keys they bring, e.g. a law's parameters, checked against their
        declarations)."""
        if self.dependent_defaults is None:
            config = resolve_config(self.defaults, overrides, self.choices, ranges=self.ranges,
                                    matrix_keys=self.matrix_keys, renamed=RENAMED_KEYS)
        else:  # the choices first, then every override on the defaults that follow them
            if not isinstance(overrides or {}, dict):
                raise ConfigError(f"config overrides must be a table, got {brief(overrides)}")
            valid = flatten(self.defaults)
            known = {k: v for k, v in flatten(overrides or {}).items() if k in valid}
            first = resolve_config(self.defaults, known, self.choices, ranges=self.ranges,
                                   matrix_keys=self.matrix_keys, renamed=RENAMED_KEYS)
            defaults = plain_copy(self.defaults)
            follow = self.dependent_defaults
            for rule in follow if isinstance(follow, tuple) else (follow,):
                defaults = rule(defaults, first)
            _check_law_parameters(overrides or {}, defaults)
            choices, ranges, matrix_keys = _declarations(self, defaults, known=valid)
            config = resolve_config(defaults, overrides, choices, ranges=ranges,
                                    matrix_keys=matrix_keys, renamed=RENAMED_KEYS)
        if self.check is not None:
            self.check(config)
        return config


_SCENARIOS = Registry("scenario", Scenario, "cvdrake.diagrams.scenarios")


def _check_law_parameters(overrides: dict, defaults: dict):
    """ConfigError for an override of a law table's parameter that the chosen law does not
    take but another registered law does (`--set attitude.K=3` with (6.19) chosen)."""
    valid = flatten(defaults)
    for key in flatten(overrides):
        table, _, name = key.partition(".")
        if table in LAW_TABLES and key not in valid and isinstance(defaults.get(table), dict):
            laws = laws_taking(name)
            if laws:
                raise ConfigError(f"config key '{key}' is a parameter of the law "
                                  f"{' or '.join(map(repr, laws))}, not of "
                                  f"{defaults[table].get('law')!r} (set {table}.law)")


def _declarations(scenario: Scenario, defaults: dict, known=()) -> tuple:
    """(choices, ranges, matrix_keys) of `scenario` with the config `defaults`: its own,
    and the declared range, choices and matrix size (`Scenario.declaration`) of every key
    it does not narrow, but the `known` ones (those its declarations already hold: the
    registered defaults' keys); ValueError naming a key without a declaration."""
    choices, ranges, matrix_keys = (dict(scenario.choices), dict(scenario.ranges),
                                    dict(scenario.matrix_keys))
    for key in flatten(defaults):
        if key in known:
            continue
        try:
            entry = scenario.declaration(key)
        except KeyError:
            raise ValueError(f"scenario {scenario.name!r}: config key '{key}' has no "
                             f"declaration (cvdrake.diagrams.glossary, or the scenario's "
                             f"keys)") from None
        if entry.range is not None:
            ranges.setdefault(key, entry.range)
        if entry.choices is not None:
            choices.setdefault(key, entry.choices)
        if entry.matrix is not None:
            matrix_keys.setdefault(key, entry.matrix)
    return choices, ranges, matrix_keys


def register(scenario: Scenario) -> Scenario:
    """Add a scenario to the registry (names are unique) and return it as registered (its
    declarations completed from the glossary)."""
    for key in ("duration", "integrator"):
        if key not in scenario.defaults:
            raise ValueError(f"scenario {scenario.name!r}: defaults lack '{key}'")
    if scenario.scene is not None:
        if "replay" in scenario.defaults:
            raise ValueError(f"scenario {scenario.name!r}: 'replay' is the runner's key")
        scenario = replace(scenario, defaults={**scenario.defaults, "replay": True})
    for key, entry in scenario.keys.items():
        if not isinstance(entry, Key):
            raise ValueError(f"scenario {scenario.name!r}: keys['{key}'] must be a "
                             f"cvdrake.declarations.Key")
    choices, ranges, matrix_keys = _declarations(scenario, scenario.defaults)
    scenario = replace(scenario, choices=choices, ranges=ranges, matrix_keys=matrix_keys)
    check_declarations(scenario.name, scenario.defaults, scenario.choices, scenario.ranges,
                       scenario.matrix_keys)
    horizon = scenario.settling_horizon
    if horizon is not None and not callable(horizon) and not (
            isinstance(horizon, (int, float)) and horizon > 0):
        raise ValueError(f"scenario {scenario.name!r}: settling_horizon must be a positive "
                         f"number of seconds, got {horizon!r}")
    for metric, limit in scenario.metric_limits.items():
        if not (isinstance(limit, (int, float)) and limit == limit):
            raise ValueError(f"scenario {scenario.name!r}: metric_limits['{metric}'] must be "
                             f"a number, got {limit!r}")
    return _SCENARIOS.register(scenario)


def unregister(name: str) -> None:
    """Remove the scenario `name`; ValueError if it is not registered."""
    _SCENARIOS.unregister(name)


def registered() -> dict:
    """The registered scenarios by name, in registration order: every module of the package
    `cvdrake.diagrams.scenarios` is imported before the first look-up, so a scenario
    defined and registered in a new module there needs no other edit."""
    return {name: _SCENARIOS.get(name) for name in _SCENARIOS.names()}
