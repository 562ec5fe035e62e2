"""Property tests of the config parser: any override, valid or not, gives a config or a
ConfigError (nothing else); valid overrides are applied exactly; the TOML text of a config
reads back to the same config; messages stay one short printable line."""

import math
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cvdrake.diagrams.config import (
    MAX_NUMBER,
    ConfigError,
    as_matrix,
    brief,
    flatten,
    parse_assignment,
    resolve_config,
    to_toml,
)

if sys.version_info >= (3, 11):
    import tomllib
else:
    import tomli as tomllib

SETTINGS = settings(max_examples=300, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])

names = st.from_regex(r"[a-z][a-z0-9_]{0,6}", fullmatch=True)
finite = st.floats(min_value=-MAX_NUMBER, max_value=MAX_NUMBER, allow_nan=False,
                   allow_infinity=False)
ints = st.integers(min_value=-10**9, max_value=10**9)
texts = st.text(st.characters(min_codepoint=32, max_codepoint=0x2FFF, blacklist_categories=(
    "Cs", "Cc", "Cf", "Zl", "Zp", "Zs", "Co", "Cn")), max_size=20)
leaves = st.one_of(finite, ints, st.booleans(), texts,
                   st.lists(finite, min_size=0, max_size=4),
                   st.lists(st.lists(finite, min_size=2, max_size=2), min_size=2, max_size=2))
configs = st.recursive(st.dictionaries(names, leaves, min_size=1, max_size=5),
                       lambda inner: st.dictionaries(names, st.one_of(leaves, inner),
                                                     min_size=1, max_size=4),
                       max_leaves=12)
# anything a TOML file, a --set or a Python caller could hand over
wild = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=30),
              st.binary(max_size=5), st.just(10**400), st.just(float("nan"))),
    lambda inner: st.one_of(st.lists(inner, max_size=4),
                            st.dictionaries(st.text(max_size=8), inner, max_size=3)),
    max_leaves=8)


def _like(rng_value, default):
    """A value of the same type and shape as `default` (drawn from `rng_value`)."""
    if isinstance(default, bool):
        return not default
    if isinstance(default, int):
        return default + 1
    if isinstance(default, float):
        return rng_value
    if isinstance(default, str):
        return default + "x"
    if isinstance(default, list):
        return [_like(rng_value, d) for d in default]
    raise AssertionError(default)


@SETTINGS
@given(configs, st.dictionaries(st.text(max_size=12), wild, max_size=4))
@pytest.mark.slow
def test_any_override_gives_a_config_or_a_config_error(defaults, overrides):
    try:
        config = resolve_config(defaults, overrides)
    except ConfigError as err:
        message = str(err)
        assert "\n" not in message and "\x1b" not in message
        return
    assert set(flatten(config)) == set(flatten(defaults))


@SETTINGS
@given(configs, st.data())
@pytest.mark.slow
def test_overrides_of_the_same_type_and_shape_are_applied_exactly(defaults, data):
    flat = flatten(defaults)
    keys = data.draw(st.lists(st.sampled_from(sorted(flat)), unique=True, min_size=1))
    value = data.draw(finite)
    overrides = {k: _like(value, flat[k]) for k in keys}
    config = flatten(resolve_config(defaults, overrides))
    for k in flat:
        assert config[k] == overrides.get(k, flat[k])
        assert type(config[k]) is type(flat[k])


@SETTINGS
@given(configs)
def test_the_toml_text_of_a_config_reads_back_to_it(config):
    text = to_toml(config)
    assert tomllib.loads(text) == config
    assert resolve_config(config, tomllib.loads(text)) == config


@SETTINGS
@given(st.one_of(st.text(), wild), st.integers(min_value=8, max_value=200))
def test_brief_gives_one_short_printable_line(value, limit):
    text = brief(value, limit)
    assert len(text) <= limit and text.isprintable()


@SETTINGS
@given(st.text(max_size=200))
def test_any_set_text_parses_or_gives_a_config_error(text):
    try:
        key, _ = parse_assignment(text)
    except ConfigError as err:
        assert "\n" not in str(err) and len(str(err)) < 300
        return
    assert key and "=" in text


@SETTINGS
@given(names, st.one_of(finite, ints), st.floats(min_value=-1e6, max_value=1e6,
                                                 allow_nan=False))
def test_ranges_accept_inside_and_refuse_outside(key, default, value):
    low, high = -10.0, 10.0
    defaults = {key: float(np.clip(default, low, high)), "duration": 1.0}
    ranges = {key: (low, high)}
    try:
        config = resolve_config(defaults, {key: value}, ranges=ranges)
    except ConfigError as err:
        assert not (low <= value <= high) and f"'{key}'" in str(err)
    else:
        assert low <= value <= high and config[key] == value


@SETTINGS
@given(st.integers(min_value=1, max_value=4), st.one_of(finite, st.lists(finite, max_size=5),
                                                        st.lists(st.lists(finite, max_size=5),
                                                                 max_size=5)))
def test_matrix_keys_take_a_number_a_diagonal_or_a_full_matrix(n, value):
    try:
        matrix = as_matrix(value, n, "K")
    except ConfigError as err:
        assert "config key 'K'" in str(err)
        shapes_ok = (isinstance(value, list) and len(value) == n and
                     (all(isinstance(v, float) for v in value) or
                      all(isinstance(r, list) and len(r) == n for r in value)))
        assert not shapes_ok
        return
    assert matrix.shape == (n, n) and np.all(np.isfinite(matrix))
    if isinstance(value, float):
        assert np.array_equal(matrix, value * np.eye(n))
    elif all(isinstance(v, float) for v in value):
        assert np.array_equal(matrix, np.diag(value))
    else:
        assert np.array_equal(matrix, np.array(value))


@SETTINGS
@given(st.integers(), st.floats())
def test_numbers_beyond_the_bound_or_not_finite_are_refused(big, x):
    defaults = {"m": 1.0, "n": 2}
    for key, value in (("m", big), ("n", big), ("m", x)):
        ok = (math.isfinite(value) and abs(value) <= MAX_NUMBER and
              (key == "m" or float(value).is_integer()))
        try:
            resolve_config(defaults, {key: value})
        except ConfigError:
            assert not ok
        else:
            assert ok
