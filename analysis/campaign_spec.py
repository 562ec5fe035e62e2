"""Campaign specs and their sampling: what a campaign runs (`cvdrake.analysis.campaign` runs
it).

A `Campaign` is a scenario, fixed config overrides (`base`), what varies and how many runs:

* `vary`: dotted config key -> a distribution table,
  `{distribution = "uniform", low, high}`, `"normal"` (`mean`, `std`), `"log-uniform"`
  (`low`, `high` > 0), `"choice"` (`values`), `"rotation"` (a Haar-uniform rotation as a
  rotation vector [rad]; `max_angle` keeps those within that angle), `"direction"` (a
  uniform unit vector; `length` [default 1]), `"ball"` (uniform in the 3-ball of
  `radius`); or `{scale = "uniform" | "normal" | "log-uniform", ...}`: the key's default
  (number or list) times a factor drawn per entry (e.g. an inertia's diagonal per axis);
* `grid`: dotted key -> list of values, swept as a Cartesian product (first key slowest);
  with a grid, run k is grid point k mod G, and `runs` defaults to G;
* `runs`, `seed` (the campaign's), `duration` [s] (default the scenario's).

Run k's noise seed and sample are a pure function of (campaign seed, k) (NumPy's
SeedSequence, `sample_run`), so a campaign gives the same table whatever the number of
workers, their order, or how often it was resumed. `check_values` checks a campaign's
values against the scenario before any run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from cvdrake.diagrams.config import ConfigError

__all__ = ["Campaign", "campaign_from_table", "sample_run", "check_values",
           "varied_columns", "DISTRIBUTIONS", "SCALES"]


DISTRIBUTIONS = ("uniform", "normal", "log-uniform", "choice", "rotation", "direction",
                 "ball")
SCALES = ("uniform", "normal", "log-uniform")


@dataclass(frozen=True)
class Campaign:
    """What a campaign runs (module doc). `base`, `vary`, `grid` use dotted config keys."""

    name: str
    scenario: str
    runs: int | None = None
    seed: int = 0
    duration: float | None = None
    base: dict = field(default_factory=dict)
    vary: dict = field(default_factory=dict)
    grid: dict = field(default_factory=dict)
    summary: str = ""

    @property
    def grid_size(self) -> int:
        """The number of points of the grid (the product of each key's count; 1 without a
        grid)."""
        return int(np.prod([len(v) for v in self.grid.values()])) if self.grid else 1

    @property
    def size(self) -> int:
        """The number of runs."""
        return int(self.runs) if self.runs is not None else self.grid_size

    def as_table(self) -> dict:
        """The campaign as a plain table (TOML/JSON), `campaign_from_table`'s inverse."""
        table = {"name": self.name, "scenario": self.scenario, "runs": self.size,
                 "seed": self.seed, "base": dict(self.base), "vary": dict(self.vary),
                 "grid": dict(self.grid), "summary": self.summary}
        if self.duration is not None:
            table["duration"] = self.duration
        return table


def campaign_from_table(table: dict, *, name: str | None = None) -> Campaign:
    """A Campaign from a table (a TOML file's content); ConfigError (one line) for an
    unknown field, a bad distribution, a bad count or seed."""
    known = {"name", "scenario", "runs", "seed", "duration", "base", "vary", "grid",
             "summary"}
    extra = sorted(set(table) - known)
    if extra:
        raise ConfigError(f"campaign: unknown field {', '.join(extra)} (fields: "
                          f"{', '.join(sorted(known))})")
    if "scenario" not in table:
        raise ConfigError("campaign: needs a 'scenario'")
    for field_name in ("base", "vary", "grid"):
        if not isinstance(table.get(field_name, {}), dict):
            raise ConfigError(f"campaign: '{field_name}' must be a table (key = value), got "
                              f"{type(table[field_name]).__name__}")
    for field_name in ("name", "scenario", "summary"):
        if field_name in table and not isinstance(table[field_name], str):
            raise ConfigError(f"campaign: '{field_name}' must be a string, got "
                              f"{table[field_name]!r}")
    from cvdrake.diagrams.runner import check_run_seed
    from cvdrake.diagrams.scenarios import get_scenario

    get_scenario(table["scenario"])
    seed = check_run_seed(table.get("seed", 0))
    runs = table.get("runs")
    if runs is not None and (isinstance(runs, bool) or not isinstance(runs, int)
                             or not 1 <= runs <= 10**7):
        raise ConfigError(f"campaign: runs must be a whole number in [1, 1e7], got {runs!r}")
    duration = table.get("duration")
    if duration is not None and (isinstance(duration, bool) or
                                 not isinstance(duration, (int, float))):
        raise ConfigError(f"campaign: duration must be a number of seconds, got {duration!r}")
    grid = {}
    for key, values in dict(table.get("grid", {})).items():
        if not isinstance(values, list) or not values:
            raise ConfigError(f"campaign: grid '{key}' must be a non-empty list of values")
        grid[key] = list(values)
    vary = {}
    for key, spec in dict(table.get("vary", {})).items():
        _check_distribution(key, spec)
        vary[key] = dict(spec)
    overlap = sorted(set(grid) & set(vary) | set(grid) & set(table.get("base", {}))
                     | set(vary) & set(table.get("base", {})))
    if overlap:
        raise ConfigError(f"campaign: key {', '.join(overlap)} is given twice (base, vary, grid)")
    return Campaign(name=name or table.get("name", "campaign"), scenario=table["scenario"],
                    runs=runs, seed=seed, duration=None if duration is None else
                    float(duration), base=dict(table.get("base", {})), vary=vary, grid=grid,
                    summary=str(table.get("summary", "")))


def _check_distribution(key, spec):
    if not isinstance(spec, dict):
        raise ConfigError(f"campaign: vary '{key}' must be a table with 'distribution' or "
                          "'scale'")
    kind = spec.get("distribution", spec.get("scale"))
    if ("distribution" in spec) == ("scale" in spec):
        raise ConfigError(f"campaign: vary '{key}' needs one of 'distribution' or 'scale'")
    allowed = DISTRIBUTIONS if "distribution" in spec else SCALES
    if kind not in allowed:
        field = "distribution" if "distribution" in spec else "scale"
        raise ConfigError(f"campaign: vary '{key}': unknown {field} {kind!r}; known: "
                          f"{', '.join(allowed)}")
    need = {"uniform": ("low", "high"), "log-uniform": ("low", "high"),
            "normal": ("mean", "std"), "choice": ("values",), "rotation": (),
            "direction": (), "ball": ("radius",)}[kind]
    optional = {"rotation": ("max_angle",), "direction": ("length",)}.get(kind, ())
    missing = [n for n in need if n not in spec]
    if missing:
        raise ConfigError(f"campaign: vary '{key}' ({kind}) needs {', '.join(missing)}")
    unknown = sorted(set(spec) - set(need) - set(optional) - {"distribution", "scale"})
    if unknown:
        raise ConfigError(f"campaign: vary '{key}' ({kind}): unknown field {', '.join(unknown)} "
                          f"(fields: {', '.join(need + optional)})")
    numbers = [n for n in ("low", "high", "mean", "std", "radius", "max_angle", "length")
               if n in spec]
    for n in numbers:
        value = spec[n]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                not math.isfinite(value):
            raise ConfigError(f"campaign: vary '{key}': {n} must be a finite number, got "
                              f"{value!r}")
    if kind in ("uniform", "log-uniform") and not spec["low"] <= spec["high"]:
        raise ConfigError(f"campaign: vary '{key}': need low <= high")
    if kind == "log-uniform" and not spec["low"] > 0:
        raise ConfigError(f"campaign: vary '{key}': log-uniform needs low > 0")
    if kind == "choice" and (not isinstance(spec["values"], list) or not spec["values"]):
        raise ConfigError(f"campaign: vary '{key}': values must be a non-empty list")
    if spec.get("std", 0.0) < 0 or spec.get("radius", 0.0) < 0:
        raise ConfigError(f"campaign: vary '{key}': std and radius must be >= 0")
    if "max_angle" in spec and not 0.0 < spec["max_angle"] <= math.pi:
        raise ConfigError(f"campaign: vary '{key}': max_angle must lie in (0, pi] rad, got "
                          f"{spec['max_angle']!r}")


_NORMAL_REACH = 6.0  # a normal's support, checked as mean +- 6 std (2e-9 of its mass beyond)


def _extremes(spec, default):
    """(value, where) pairs at the edges of the support of the distribution table `spec`
    (`default`: the key's base value, for a scale): what `check_values` sends through the
    scenario's checks. A normal reaches mean +- 6 std; a vector or matrix scale every
    combination of its per-axis extremes."""
    import itertools

    def edges(s):
        if "low" in s:
            return [(s["low"], "low"), (s["high"], "high")]
        reach = _NORMAL_REACH * s["std"]
        return [(s["mean"] - reach, "mean - 6 std"), (s["mean"] + reach, "mean + 6 std")]

    if "scale" in spec:
        value = np.asarray(default, float)
        matrix = value.shape == (3, 3)
        out = []
        axes = 3 if matrix or value.shape == (3,) else 1
        for combo in itertools.product(edges(spec), repeat=axes):
            factor = np.array([f for f, _ in combo])
            where = "factor " + ", ".join(w for _, w in combo)
            if matrix and np.any(factor <= 0):
                out.append((factor.tolist(), where + " (a matrix needs factors > 0)"))
                continue
            if matrix:
                S = np.diag(np.sqrt(factor))
                out.append(((S @ value @ S).tolist(), where))
            else:
                out.append(((value * (factor if axes == 3 else factor[0])).tolist(), where))
        return out
    kind = spec["distribution"]
    if kind in ("uniform", "log-uniform", "normal"):
        return [(float(v), w) for v, w in edges(spec)]
    if kind == "choice":
        return [(v, f"values[{i}]") for i, v in enumerate(spec["values"])]
    reach = {"direction": float(spec.get("length", 1.0)), "ball": float(spec.get("radius", 0)),
             "rotation": float(spec.get("max_angle", math.pi))}[kind]
    return [((sign * reach * np.eye(3)[i]).tolist(), f"{'+-'[sign < 0]}{reach:g} along axis "
             f"{i}") for i in range(3) for sign in (1.0, -1.0)]


def check_values(campaign: Campaign, defaults: dict):
    """Before any run: every grid value and the edges of every distribution's support
    (`_extremes`) pass the scenario's own checks of range, type and shape, each with the
    other keys at their base values; ConfigError (one line) naming the key, the value and
    where it comes from otherwise. `defaults`: the resolved base config."""
    from cvdrake.diagrams.config import ConfigError, brief, first_line
    from cvdrake.diagrams.runner import resolved_config

    def check(key, value, what):
        try:
            resolved_config(campaign.scenario, {**campaign.base, key: value},
                            campaign.duration)
        except ConfigError as err:
            raise ConfigError(f"campaign: {what} gives {key} = {brief(value, 40)}, which the "
                              f"scenario refuses: {first_line(err, 160)}") from None

    for key, values in campaign.grid.items():
        for i, value in enumerate(values):
            check(key, value, f"grid '{key}' value {i}")
    for key in sorted(campaign.vary):
        spec = campaign.vary[key]
        default = _scaled_default(campaign, key, defaults)
        kind = spec.get("distribution", spec.get("scale"))
        for value, where in _extremes(spec, default):
            check(key, value, f"vary '{key}' ({kind}) at its {where}")


def _scaled_default(campaign: Campaign, key: str, defaults: dict):
    """The base value a `scale` on `key` multiplies (None for a distribution), from the
    resolved base config `defaults`; ConfigError if the scenario has no such value or it is
    not a number (or list of numbers)."""
    if "scale" not in campaign.vary[key]:
        return None
    from cvdrake.diagrams.config import brief

    try:
        default = _get(defaults, key)
    except (KeyError, TypeError):
        raise ConfigError(f"campaign: vary '{key}': scenario {campaign.scenario} has no "
                          f"config value '{key}' to scale") from None
    try:
        numbers = np.asarray(default, float)
    except (TypeError, ValueError):
        numbers = None
    if numbers is None or isinstance(default, bool):
        raise ConfigError(f"campaign: vary '{key}' (scale): its value {brief(default, 40)} "
                          "is not a number (or list of numbers) to scale")
    return default


def _get(config: dict, key: str):
    value = config
    for part in key.split("."):
        value = value[part]
    return value


def _draw(rng, spec, default):
    """One value of the distribution table `spec` (`default`: the key's base value)."""
    if "scale" in spec:
        value = np.asarray(default, float)
        matrix = value.shape == (3, 3)  # an inertia or a gain matrix: S M S per axis
        shape = (3,) if matrix else value.shape
        kind = spec["scale"]
        if kind == "uniform":
            factor = rng.uniform(spec["low"], spec["high"], size=shape)
        elif kind == "normal":
            factor = rng.normal(spec["mean"], spec["std"], size=shape)
        else:
            factor = np.exp(rng.uniform(math.log(spec["low"]), math.log(spec["high"]),
                                        size=shape))
        if matrix:
            S = np.diag(np.sqrt(factor))
            return (S @ value @ S).tolist()
        return (value * factor).tolist()
    kind = spec["distribution"]
    if kind == "uniform":
        return float(rng.uniform(spec["low"], spec["high"]))
    if kind == "normal":
        return float(rng.normal(spec["mean"], spec["std"]))
    if kind == "log-uniform":
        return float(math.exp(rng.uniform(math.log(spec["low"]), math.log(spec["high"]))))
    if kind == "choice":
        return spec["values"][int(rng.integers(len(spec["values"])))]
    if kind == "direction":
        v = rng.normal(size=3)
        return (float(spec.get("length", 1.0)) * v / np.linalg.norm(v)).tolist()
    if kind == "ball":
        v = rng.normal(size=3)
        r = spec["radius"] * rng.uniform() ** (1.0 / 3.0)
        return (r * v / np.linalg.norm(v)).tolist()
    # rotation: Haar-uniform, i.e. a uniform axis and an angle of density (1 - cos a) / pi
    # on [0, pi] (CDF (a - sin a) / pi), drawn by inverting the CDF up to max_angle
    limit = float(spec.get("max_angle", math.pi))
    target = rng.uniform(0.0, limit - math.sin(limit))
    angle = min(limit, (6.0 * target) ** (1.0 / 3.0))  # a - sin a ~ a^3 / 6 near 0
    for _ in range(60):  # Newton on a - sin a = target, monotone on [0, pi]
        slope = 1.0 - math.cos(angle)
        if slope < 1e-300:
            break
        step = (angle - math.sin(angle) - target) / slope
        angle = min(limit, max(0.0, angle - step))
        if abs(step) < 1e-15:
            break
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return (angle * axis).tolist()


def _generator(campaign_seed: int, k: int, stream: int):
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([campaign_seed, k,
                                                                       stream])))


def sample_run(campaign: Campaign, k: int, defaults: dict | None = None):
    """(noise seed, overrides) of run `k`: a pure function of (campaign.seed, k). The
    overrides are `base`, the grid point and the drawn values (dotted keys); `defaults`:
    the resolved base config (for `scale` draws; resolved here when omitted)."""
    from cvdrake.diagrams.runner import RUN_SEED_MAX, resolved_config

    if not 0 <= k < campaign.size:
        raise ConfigError(f"campaign {campaign.name}: run {k} outside 0..{campaign.size - 1}")
    if defaults is None:
        defaults = resolved_config(campaign.scenario, campaign.base, campaign.duration)
    overrides = dict(campaign.base)
    if campaign.grid:
        point = k % campaign.grid_size
        sizes = [len(v) for v in campaign.grid.values()]
        for key, i in zip(campaign.grid, np.unravel_index(point, sizes)):
            overrides[key] = campaign.grid[key][int(i)]
    rng = _generator(campaign.seed, k, 1)
    for key in sorted(campaign.vary):
        overrides[key] = _draw(rng, campaign.vary[key],
                               _scaled_default(campaign, key, defaults))
    seed = int(_generator(campaign.seed, k, 0).integers(0, RUN_SEED_MAX + 1))
    return seed, overrides


def varied_columns(campaign, overrides) -> dict:
    """The varied values of a run as flat columns (a list as key[i])."""
    row = {}
    for key in list(campaign.grid) + sorted(campaign.vary):
        value = overrides[key]
        if isinstance(value, list):
            for i, v in enumerate(np.ravel(np.asarray(value, dtype=object))):
                row[f"{key}[{i}]"] = v
        else:
            row[key] = value
    return row
