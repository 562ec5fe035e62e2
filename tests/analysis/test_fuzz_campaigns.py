"""A seeded fuzz of campaign specs: random grids and distributions (of every kind, with
supports inside and outside the keys' ranges) over the numbers of a few scenarios. 200
specs are generated deterministically; 40 of them are checked and, where the checks pass,
their first two runs run under a short duration. A spec is refused before any run with one
line, or every run ends ok, unsettled, diverged or stopped: never refused mid-campaign,
never an error row."""

import random

import pytest

from cvdrake.analysis.campaign import _run_batch, campaign_from_table, check_values
from cvdrake.diagrams.config import ConfigError, flatten
from cvdrake.diagrams.runner import resolved_config
from cvdrake.diagrams.scenarios import get_scenario

CASES = 200
RUN = 40
SEED = 31_337
SCENARIOS = ("attitude-stabilization", "rigid-body-tumble", "car-circle",
             "cascade-tracking-circle")
DURATION = 0.3


def _spec(rng, default):
    """A random distribution table for a key whose default is `default`."""
    base = default if isinstance(default, float) else (default[0] if default else 1.0)
    span = abs(base) or 1.0
    kind = rng.choice(["uniform", "normal", "log-uniform", "choice", "scale-uniform",
                       "scale-normal", "direction", "ball", "rotation"])
    if kind == "uniform":
        lo = base - rng.choice([0.1, 1.0, 10.0, 1e4]) * span
        return {"distribution": "uniform", "low": lo, "high": lo + rng.choice([0.0, 1.0, 1e3]) * span}
    if kind == "normal":
        return {"distribution": "normal", "mean": base, "std": rng.choice([0.0, 0.01, 1.0]) * span}
    if kind == "log-uniform":
        return {"distribution": "log-uniform", "low": rng.choice([1e-3, 0.5, 1.0]) * span,
                "high": rng.choice([1.0, 2.0, 1e4]) * span}
    if kind == "choice":
        return {"distribution": "choice", "values": [default, rng.choice([0.0, -1.0, 1e9])
                                                     * (default if isinstance(default, float)
                                                        else 1.0)]}
    if kind.startswith("scale"):
        if kind == "scale-uniform":
            return {"scale": "uniform", "low": rng.choice([-1.0, 0.5, 0.9]),
                    "high": rng.choice([1.1, 2.0, 100.0])}
        return {"scale": "normal", "mean": 1.0, "std": rng.choice([0.01, 0.1, 0.5])}
    if kind == "direction":
        return {"distribution": "direction", "length": rng.choice([0.1, 1.0, 1e4])}
    if kind == "ball":
        return {"distribution": "ball", "radius": rng.choice([0.0, 0.1, 1e4])}
    return {"distribution": "rotation", "max_angle": rng.choice([0.1, 1.0, 3.14])}


def fuzz_specs(n=CASES, seed=SEED):
    """n deterministic campaign tables, round-robin over SCENARIOS."""
    rng = random.Random(seed)
    specs = []
    for i in range(n):
        name = SCENARIOS[i % len(SCENARIOS)]
        flat = flatten(get_scenario(name).defaults)
        keys = sorted(k for k, v in flat.items() if not k.startswith("integrator.")
                      and k not in ("duration", "log_period", "settle_time")
                      and (isinstance(v, float) or (isinstance(v, list) and v and all(
                          isinstance(e, float) for e in v))))
        table = {"name": f"fuzz{i}", "scenario": name, "runs": 2, "seed": i,
                 "duration": DURATION, "vary": {}, "grid": {}}
        if "settle_time" in flat:
            table["base"] = {"settle_time": 0.0}
        for key in rng.sample(keys, k=min(2, len(keys))):
            if rng.random() < 0.3:
                value = flat[key]
                table["grid"][key] = [value, [e * 2.0 for e in value] if isinstance(value, list)
                                      else rng.choice([-1.0, 2.0, 1e9]) * value]
            else:
                table["vary"][key] = _spec(rng, flat[key])
        specs.append(table)
    return specs


def test_the_spec_fuzz_is_deterministic():
    assert fuzz_specs() == fuzz_specs() and len(fuzz_specs()) == CASES


@pytest.mark.parametrize("index", range(0, RUN))
def test_a_fuzzed_campaign_is_refused_before_its_runs_or_runs_cleanly(index):
    table = fuzz_specs()[index]
    try:
        campaign = campaign_from_table(table)
        check_values(campaign, resolved_config(campaign.scenario, campaign.base,
                                               campaign.duration))
    except ConfigError as err:
        assert "\n" not in str(err) and str(err).startswith(("campaign", "config key")), err
        return
    rows = _run_batch(campaign.as_table(), [0, 1])
    for row in rows:
        assert row["status"] in ("ok", "unsettled", "diverged", "stopped"), (table, row)
