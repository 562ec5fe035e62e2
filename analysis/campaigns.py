"""The built-in campaigns behind `cvdrake campaign NAME` (`cvdrake.analysis.campaign`): the
TOML files of `CAMPAIGN_DIR`, read like a user's campaign file.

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

__all__ = ["CAMPAIGN_DIR", "campaign_names", "get_campaign", "load_campaign"]

CAMPAIGN_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "campaigns")
"""The built-in campaigns: one TOML file each, `NAME.toml` (a new file there is a new
built-in campaign; `tests/analysis/test_campaign.py` checks each one)."""


def campaign_names(directory: str = CAMPAIGN_DIR) -> list:
    """The names of the campaign files in `directory` (the built-in ones by default)."""
    return sorted(f[:-len(".toml")] for f in os.listdir(directory) if f.endswith(".toml"))


def get_campaign(name: str, directory: str = CAMPAIGN_DIR) -> Campaign:
    """The campaign `name` of `directory` (built in by default); ConfigError naming the
    closest ones otherwise."""
    if name not in campaign_names(directory):
        from cvdrake.diagrams.config import unknown_name

        raise unknown_name("campaign", name, campaign_names(directory),
                           "cvdrake campaign --list; or a FILE.toml")
    return load_campaign(os.path.join(directory, name + ".toml"))


def load_campaign(name_or_path: str) -> Campaign:
    """A built-in campaign by name, or a campaign TOML file (`name` defaults to its stem)."""
    if name_or_path.endswith(".toml") or os.path.sep in name_or_path:
        from cvdrake.diagrams.config import load_toml

        table = load_toml(name_or_path)
        stem = os.path.splitext(os.path.basename(name_or_path))[0]
        return campaign_from_table(table, name=table.get("name", stem))
    return get_campaign(name_or_path)
