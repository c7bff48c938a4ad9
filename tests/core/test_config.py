"""Configuration: defaults, units, limits, unknown fields, overrides."""

from dataclasses import dataclass

import pytest

from navsvc.config import apply_overrides, build, format_override, param, parse_override, section, to_dict
from navsvc.errors import ConfigError


@dataclass(frozen=True, slots=True)
class Inner:
    noise_m: float = param(0.5, unit="m", lo=0.0, hi=100.0)
    rate_hz: int = param(5, unit="Hz", lo=1, hi=100)
    model: str = param("full", choices=("full", "paper"))


@dataclass(frozen=True, slots=True)
class Outer:
    enabled: bool = param(True)
    inner: Inner = section(Inner)


def test_defaults():
    c = build(Outer, {})
    assert c.inner.noise_m == 0.5 and c.enabled is True


def test_override_is_checked_like_the_file():
    c = build(Outer, apply_overrides({}, ["inner.noise_m=2", "inner.model=paper"]))
    assert c.inner.noise_m == 2.0 and isinstance(c.inner.noise_m, float) and c.inner.model == "paper"
    with pytest.raises(ConfigError, match=r"inner\.noise_m = -1.*out of range \[0.0, 100.0\] m"):
        build(Outer, apply_overrides({}, ["inner.noise_m=-1"]), source="x.toml")


@pytest.mark.parametrize("value", [False, True, 0.05, -3, "paper", "a \"quoted\" name", (0.5, 0.0, -0.2), [1, 2]])
def test_a_formatted_override_reads_back_as_its_value(value):
    # (Python's repr wrote False, which TOML reads as no boolean: a setting off could not be passed on)
    keys, got = parse_override(format_override("filter.gps.x", value))
    assert keys == ["filter", "gps", "x"]
    assert got == (list(value) if isinstance(value, tuple) else value) and type(got) is (
        list if isinstance(value, tuple) else type(value))


@pytest.mark.parametrize("mapping,match", [
    ({"inner": {"nois_m": 1}}, "unknown field 'inner.nois_m'"),
    ({"inner": {"rate_hz": 2.5}}, "whole number"),
    ({"inner": {"model": "kf"}}, "one of full, paper"),
    ({"enabled": "yes"}, "true or false"),
    ({"inner": 3}, "must be a table"),
])
def test_bad_configuration_names_the_field(mapping, match):
    with pytest.raises(ConfigError, match=match):
        build(Outer, mapping, source="cfg.toml")


def test_round_trip_through_dict():
    c = build(Outer, {"inner": {"rate_hz": 7}})
    assert build(Outer, to_dict(c)) == c


def test_configuration_recorded_flat_rebuilds_exactly():
    from navsvc.config import from_flat
    c = build(Outer, {"enabled": False, "inner": {"noise_m": 1e-5, "model": "paper"}})
    flat = {"enabled": "false", "inner.noise_m": "1e-05", "inner.rate_hz": "5", "inner.model": "paper",
            "gone.field": "3"}
    assert from_flat(Outer, flat) == c


def test_defaults_as_toml_load_back_to_the_defaults():
    import tomllib
    from navsvc.config import to_toml
    text = to_toml(Outer)
    assert "[inner]" in text and "noise_m = 0.5  # m [0.0, 100.0]" in text
    assert build(Outer, tomllib.loads(text)) == build(Outer, {})


def test_toml_of_values_in_force():
    import tomllib
    from navsvc.config import to_toml
    c = build(Outer, {"inner": {"rate_hz": 9}})
    assert build(Outer, tomllib.loads(to_toml(Outer, c))) == c


def test_an_earth_radius_that_is_no_earth_is_refused():
    from navsvc.filter import FilterConfig
    assert FilterConfig.from_mapping({"earth_radius_m": 6378100.0}).earth_radius_m == 6378100.0
    with pytest.raises(ConfigError, match=r"earth_radius_m = 6378\.1: not an Earth"):
        FilterConfig.from_mapping({"earth_radius_m": 6378.1})
