"""The built-in campaigns behind `cvdrake campaign NAME` (`cvdrake.analysis.campaign`), and
campaigns from TOML files.

| name | what it runs |
|---|---|
| `robustness-model-error` | the 3.3 m/s cascade circle, J scaled by U(0.9, 1.1) per axis and m by U(0.99, 1.01) in the plant (the controllers keep the nominal body), Table 4.1 noise, 200 runs (fast engine: the body is data of its one compiled kernel) |
| `cascade-region-of-attraction` | the hover cascade from Haar-random attitudes and body rates in a 3 rad/s ball, with and without the Omega_d terms, 500 runs each: recovered or not, altitude loss, recovery time |
| `demo-seeds` | the demo over 100 noise seeds |
| `attitude-gain-sweep` | (6.19) from 179 deg on a K1 x K2 grid: settling time and peak torque |
| `rotor-failure-seeds` | `rotor-failure-in-flight` over 10 noise seeds |
"""

from __future__ import annotations

import os

from cvdrake.analysis.campaign import Campaign, campaign_from_table

__all__ = ["campaign_names", "get_campaign", "load_campaign"]

_BUILT_IN = {
    "robustness-model-error": {
        "scenario": "cascade-tracking-circle", "runs": 200, "duration": 10.0,
        "summary": "the 3.3 m/s circle with 10 % inertia and 1 % mass error in the plant "
                   "(§4.5's), Table 4.1 noise",
        "base": {"settle_time": 5.0, "trajectory.speed": 3.3},
        "vary": {"model_error.inertia_scale": {"scale": "uniform", "low": 0.9, "high": 1.1},
                 "model_error.mass_scale": {"scale": "uniform", "low": 0.99, "high": 1.01}}},
    "cascade-region-of-attraction": {
        "scenario": "cascade-upside-down", "runs": 1000, "duration": 10.0,
        "summary": "the hover cascade from Haar-random attitudes and body rates up to 3 rad/s, "
                   "with and without the Omega_d terms (§8.2.2, numerically)",
        "base": {"settle_time": 8.0},
        "grid": {"position.omega_terms": [True, False]},
        "vary": {"initial.rotvec": {"distribution": "rotation"},
                 "initial.omega": {"distribution": "ball", "radius": 3.0}}},
    "demo-seeds": {
        "scenario": "demo", "runs": 100,
        "summary": "the headline demo over 100 noise seeds"},
    "attitude-gain-sweep": {
        "scenario": "attitude-stabilization",
        "summary": "(6.19) from 179.94 deg: K1 x K2 grid",
        "grid": {"attitude.K1": [25.0, 50.0, 100.0, 200.0, 400.0],
                 "attitude.K2": [5.0, 10.0, 20.0, 40.0]}},
    "rotor-failure-seeds": {
        "scenario": "rotor-failure-in-flight", "runs": 10,
        "summary": "rotor 2 failing at 5 s while the cascade flies, over 10 noise seeds"},
}


def campaign_names() -> list:
    return sorted(_BUILT_IN)


def get_campaign(name: str) -> Campaign:
    """The built-in campaign `name`; ConfigError naming the closest ones otherwise."""
    if name not in _BUILT_IN:
        from cvdrake.diagrams.config import unknown_name

        raise unknown_name("campaign", name, campaign_names(),
                           "cvdrake campaign --list; or a FILE.toml")
    return campaign_from_table({"name": name, **_BUILT_IN[name]})


def load_campaign(name_or_path: str) -> Campaign:
    """A built-in campaign by name, or a campaign TOML file (`name` defaults to its stem)."""
    if name_or_path.endswith(".toml") or os.path.sep in name_or_path:
        from cvdrake.diagrams.config import load_toml

        table = load_toml(name_or_path)
        stem = os.path.splitext(os.path.basename(name_or_path))[0]
        return campaign_from_table(table, name=table.get("name", stem))
    return get_campaign(name_or_path)
