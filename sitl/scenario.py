"""Scenarios: a trajectory, an IMU, a GNSS receiver, as TOML.

A scenario file has the top-level keys ``name``, ``description``,
``extends`` (a built-in name or a file this one starts from) and
``duration_s`` (short for ``trajectory.duration_s``), and the tables
``[trajectory]``, ``[imu]``, ``[gnss]``, ``[truth]``; lists of windows go in
``[[gnss.outages]]``, ``[[gnss.glitches]]``, ``[[gnss.fix_drops]]``,
``[[gnss.degradations]]`` and ``[[gnss.attacks]]`` (jamming and spoofing,
:mod:`navsvc.gnss_attacks`). ``trajectory.kind``, ``imu.profile`` and
``gnss.profile`` choose presets that the other fields of the table override.
Every field is checked (name, type, limits); a bad one raises
:class:`navsvc.errors.ConfigError` naming the file, the field and the range.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from navsvc.config import build, load_toml, param, section
from navsvc.errors import ConfigError
from navsvc.io.codec import MAV_TYPE_OF_VEHICLE

from . import gnss as gnss_model
from . import imu as imu_model
from .trajectory import KIND_DEFAULTS, TrajectoryConfig


@dataclass(frozen=True, slots=True)
class TruthConfig:
    rate_hz: float = param(0.0, unit="Hz", lo=0.0, hi=2000.0,
                           doc="truth message rate (0: the IMU rate); must divide the IMU rate")
    message: str = param("sim_state", choices=("sim_state", "hil_state_quaternion"),
                         doc="SIM_STATE (float velocity, no timestamp) or HIL_STATE_QUATERNION (cm/s, timestamped)")


_VEHICLE_OF_KIND = {"paper": "plane", "survey": "plane", "multirotor": "multirotor", "drive": "car"}


@dataclass(frozen=True, slots=True)
class Scenario:
    """One checked scenario. ``source`` is where it was loaded from."""

    name: str = param("custom")
    description: str = param("")
    trajectory: TrajectoryConfig = section(TrajectoryConfig)
    imu: imu_model.ImuConfig = section(imu_model.ImuConfig)
    gnss: gnss_model.GnssConfig = section(gnss_model.GnssConfig)
    truth: TruthConfig = section(TruthConfig)
    vehicle: str = param("auto", choices=("auto", *MAV_TYPE_OF_VEHICLE),
                         doc="what the vehicle is (its HEARTBEAT's type, and what its operator tells the filter); "
                             "auto: by the trajectory's kind")
    source: str = param("", doc="set by the loader")

    @property
    def duration_s(self) -> float:
        return self.trajectory.duration_s

    @property
    def vehicle_kind(self) -> str:
        """The kind of vehicle (``filter.vehicle``): as set, else the trajectory's kind's."""
        return _VEHICLE_OF_KIND[self.trajectory.kind] if self.vehicle == "auto" else self.vehicle

    @property
    def mav_type(self) -> int:
        """The HEARTBEAT ``type`` the emitter sends."""
        return MAV_TYPE_OF_VEHICLE[self.vehicle_kind]


def _scenario_dir():
    return resources.files("sitl") / "scenarios"


def list_scenarios() -> list[tuple[str, str]]:
    """Built-in scenarios as (name, one-line description), sorted by name."""
    out = []
    for f in sorted(_scenario_dir().iterdir(), key=lambda p: p.name.removesuffix(".toml")):
        if f.name.endswith(".toml"):
            with f.open("rb") as fh:
                desc = str(tomllib.load(fh).get("description", "")).strip()
            out.append((f.name[:-5], desc.splitlines()[0] if desc else ""))
    return out


def _merge(base: dict, top: dict) -> dict:
    out = dict(base)
    for k, v in top.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _nest(overrides: dict) -> dict:
    """``{"a.b": 1}`` and ``{"a": {"b": 1}}`` are the same override."""
    out: dict = {}
    for k, v in overrides.items():
        *parents, last = k.split(".")
        node: dict = {}
        node[last] = _nest(v) if isinstance(v, dict) else v
        for key in reversed(parents):
            node = {key: node}
        out = _merge(out, node)
    return out


def _raw(name_or_path: str, seen: tuple = ()) -> tuple[dict, str]:
    """The mapping of a scenario with its ``extends`` chain merged in, and its source name."""
    is_file = name_or_path.endswith(".toml") or "/" in name_or_path
    if is_file:
        source = str(name_or_path)
        mapping = load_toml(name_or_path)
    else:
        f = _scenario_dir() / f"{name_or_path}.toml"
        if not f.is_file():
            names = ", ".join(n for n, _ in list_scenarios())
            raise ConfigError(f"unknown scenario {name_or_path!r} (built-in: {names}; or give a FILE.toml)")
        source = f"{name_or_path}.toml (built-in)"
        with f.open("rb") as fh:
            mapping = tomllib.load(fh)
    if source in seen:
        raise ConfigError(f"{source}: extends itself (through {' -> '.join(seen)})")
    base = mapping.pop("extends", None)
    if base is not None:
        if not isinstance(base, str):
            raise ConfigError(f"{source}: extends = {base!r}: must be a scenario name or file")
        if "/" not in base and base.endswith(".toml") and is_file:
            base = str(Path(name_or_path).parent / base)
        parent, _ = _raw(base, seen + (source,))
        mapping = _merge(parent, mapping)
    return mapping, source


def _with_presets(mapping: dict) -> dict:
    m = dict(mapping)
    for key, presets, choose, default in (
            ("trajectory", KIND_DEFAULTS, "kind", "survey"),
            ("imu", imu_model.PROFILE_VALUES, "profile", "consumer-model-matched"),
            ("gnss", gnss_model.PROFILE_VALUES, "profile", "standard")):
        sec = m.get(key, {})
        if isinstance(sec, dict):
            m[key] = {**presets.get(sec.get(choose, default), {}), **sec}
    return m


UNIX_EPOCH_AT_BOOT_US = 1_767_225_600_000_000  # 2026-01-01T00:00:00Z: SYSTEM_TIME's wall clock at boot
EMITTER_DATE = "2026-01-01"  # the day the emitter's SYSTEM_TIME says: its magnetic field's date


def model_field_n(tr: TrajectoryConfig) -> tuple[float, float, float]:
    """The WMM's field (NED, gauss) at the trajectory's origin on the emitter's date: what a
    scenario's magnetometer measures unless it gives ``imu.mag_field_n_gauss``, so that navsvc,
    told the date as on a live link, applies the declination the data have."""
    import math

    from navsvc import geomag
    return geomag.field_ned(math.radians(tr.origin_lat_deg), math.radians(tr.origin_lon_deg), tr.origin_alt_m,
                            geomag.decimal_year(EMITTER_DATE))


def from_mapping(mapping: dict, source: str = "scenario") -> Scenario:
    """Check and build a scenario from a TOML-like mapping (``extends`` already resolved)."""
    m = dict(mapping)
    if "duration_s" in m:  # a top-level duration is the trajectory's (what --duration sets)
        m["trajectory"] = {**(m.get("trajectory") or {}), "duration_s": m.pop("duration_s")}
    m = _with_presets(m)
    field_given = "mag_field_n_gauss" in m.get("imu", {})
    lists = {}
    g = m.get("gnss")
    if isinstance(g, dict):
        g = dict(g)
        for key in gnss_model.LIST_ITEMS:
            if key in g:
                lists[key] = g.pop(key)
        m["gnss"] = g
    sc = build(Scenario, m, source=source)
    items = {}
    for key, cls in gnss_model.LIST_ITEMS.items():
        raw = lists.get(key, [])
        if not isinstance(raw, list):
            raise ConfigError(f"{source}: gnss.{key} must be a list of tables ([[gnss.{key}]])")
        built = []
        for i, entry in enumerate(raw):
            prefix = f"gnss.{key}[{i}]."
            item = build(cls, entry, source=source, prefix=prefix)
            end = getattr(item, "end_s", None)
            if end is not None and end <= item.start_s:
                raise ConfigError(f"{source}: {prefix}end_s = {end!r}: must be after start_s = {item.start_s!r}")
            built.append(item)
        items[key] = tuple(built)
    sc = dataclasses.replace(sc, gnss=dataclasses.replace(sc.gnss, **items), source=source)
    if not field_given:
        sc = dataclasses.replace(sc, imu=dataclasses.replace(sc.imu, mag_field_n_gauss=model_field_n(sc.trajectory)))
    _check_rates(sc, source)
    return sc


def _check_rates(sc: Scenario, source: str) -> None:
    tr = sc.trajectory
    if tr.kind == "recorded":
        from .recorded import span_s
        if not tr.file:
            raise ConfigError(f"{source}: trajectory.file: kind 'recorded' needs the reference file to fly")
        if sc.vehicle == "auto":
            raise ConfigError(f"{source}: vehicle = 'auto': a recorded trajectory must say what the vehicle is "
                              f"({', '.join(MAV_TYPE_OF_VEHICLE)})")
        span = span_s(tr.file)
        if tr.duration_s > span + 1e-6:
            raise ConfigError(f"{source}: trajectory.duration_s = {tr.duration_s!r}: the recorded trajectory "
                              f"lasts {span:.3f} s")
    if tr.kind in ("survey", "multirotor") and tr.smooth_s <= 0:
        # bank and tilt follow the commands: a step would be an instantaneous rotation
        raise ConfigError(f"{source}: trajectory.smooth_s = {tr.smooth_s!r}: must be > 0 for kind {tr.kind!r}"
                          f" (range (0, 30] s)")
    if tr.kind == "paper" and tr.speed_m_s + tr.accel_m_s2 * tr.duration_s < 0:
        raise ConfigError(f"{source}: trajectory.duration_s = {tr.duration_s!r}: the paper's constant "
                          f"acceleration would reverse the speed after {-tr.speed_m_s / tr.accel_m_s2:.1f} s")
    dt_us = round(1e6 / sc.imu.rate_hz)
    if sc.truth.rate_hz > 0:
        step = round(1e6 / sc.truth.rate_hz)
        if step % dt_us or step < dt_us:
            raise ConfigError(f"{source}: truth.rate_hz = {sc.truth.rate_hz!r}: must divide "
                              f"imu.rate_hz = {sc.imu.rate_hz!r} (0: the IMU rate)")
    if 1e6 / dt_us != sc.imu.rate_hz:
        raise ConfigError(f"{source}: imu.rate_hz = {sc.imu.rate_hz!r}: the period must be a whole "
                          f"number of microseconds")


def load_scenario(name_or_path: str, overrides: dict | None = None) -> Scenario:
    """A built-in scenario by name, or a scenario file, with ``overrides`` applied.

    ``overrides`` is a mapping like the file's, nested or with dotted keys
    (``{"gnss.rate_hz": 1, "trajectory": {"duration_s": 60}}``).
    """
    mapping, source = _raw(str(name_or_path))
    if overrides:
        mapping = _merge(mapping, _nest(overrides))
    return from_mapping(mapping, source)
