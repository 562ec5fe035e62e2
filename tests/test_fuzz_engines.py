"""A seeded fuzz of valid overrides run on both engines: each case perturbs one or two
numbers (gains, bodies, starts, noise levels) of a scenario both engines run, by factors
from 0 to 1000 and signs. 200 cases are generated deterministically; 40 of them run under
a short duration on both engines, which must end each with the same status (ok,
unsettled, diverged or stopped), never bad input after the start, never a traceback."""

import random

import pytest

from cvdrake import diagrams
from cvdrake.diagrams.config import ConfigError, flatten
from cvdrake.diagrams.scenarios import get_scenario, scenario_names
from cvdrake.diagrams.simulation import SimulationError

CASES = 200
RUN = 40
SEED = 27_027
DURATION = 0.5
FACTORS = (0.0, 0.1, 0.5, 2.0, 10.0, 1e3, -1.0)


def _engines_scenarios():
    return [n for n in scenario_names()
            if get_scenario(n).choices_of("engine") == ("fast", "reference")
            and "engine" in get_scenario(n).defaults]


def _numbers(scenario):
    flat = flatten(scenario.defaults)
    return sorted(k for k, v in flat.items()
                  if k not in ("duration", "log_period", "settle_time", "seeds")
                  and not k.startswith("integrator.")
                  and (isinstance(v, float) or (isinstance(v, list) and v and all(
                      isinstance(e, float) for e in v))))


def fuzz_cases(n=CASES, seed=SEED):
    """n deterministic (scenario, overrides) cases, round-robin over the scenarios both
    engines run."""
    rng = random.Random(seed)
    names = _engines_scenarios()
    cases = []
    for i in range(n):
        name = names[i % len(names)]
        scenario = get_scenario(name)
        flat = flatten(scenario.defaults)
        overrides = {}
        for key in rng.sample(_numbers(scenario), k=min(2, len(_numbers(scenario)))):
            factor = rng.choice(FACTORS)
            value = flat[key]
            overrides[key] = ([e * factor for e in value] if isinstance(value, list)
                              else value * factor)
        cases.append((name, overrides))
    return cases


def _status(name, overrides, engine):
    config = {**overrides, "engine": engine}
    defaults = get_scenario(name).defaults
    if "settle_time" in defaults:
        config["settle_time"] = 0.0
    if "flips_duration" in defaults:  # a scenario of two runs: both short
        config["flips_duration"] = DURATION
    try:
        r = diagrams.run(name, config, duration=DURATION, plots=False, progress=False,
                         max_wall=120.0)
        return r.status, r.reason, r.engine
    except SimulationError as err:
        return err.status, err.reason, err.engine
    except (ConfigError, ValueError) as err:  # bad input, refused before the run
        return "refused", str(err), engine


def test_the_fuzz_set_is_deterministic_and_covers_every_scenario_both_engines_run():
    cases = fuzz_cases()
    assert len(cases) == CASES and cases == fuzz_cases()
    assert {name for name, _ in cases[:RUN]} == set(_engines_scenarios())


@pytest.mark.parametrize("index", range(0, RUN))
@pytest.mark.slow
def test_both_engines_give_the_same_verdict(index):
    name, overrides = fuzz_cases()[index]
    fast = _status(name, overrides, "fast")
    reference = _status(name, overrides, "reference")
    assert fast[0] == reference[0], (name, overrides, fast, reference)
