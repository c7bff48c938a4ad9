"""The service's configuration: its sections, loading, the checks across fields, and the one a
log recorded.

One TOML file with the sections of :class:`ServiceConfig`; ``--set`` overrides on top;
:func:`load_config` is what every command (run, replay, config) and the vehicle client load
it through, so the checks across fields (:func:`check_config`) hold wherever a configuration
is made. It sits below the service and the replay, which both use it, and above the
estimator's and the I/O's own sections, which it composes.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from .config import apply_overrides, build, from_flat, load_toml, param, section, to_dict
from .errors import ConfigError
from .filter import FilterConfig
from .io.codec import CodecConfig
from .io.mcaplog import LogConfig
from .io.mcapread import LogReader


@dataclass(frozen=True, slots=True)
class OutputConfig:
    """What goes into the log besides the raw frames (section ``output``)."""

    solution_log_hz: float = param(50.0, unit="Hz", lo=0.0, hi=10000.0,
                                   doc="rate of /navsvc/solution in the log; 0 = every IMU sample")
    filter_log_hz: float = param(10.0, unit="Hz", lo=0.0, hi=1000.0,
                                 doc="rate of /navsvc/filter (state, covariance, innovations); 0 = off")
    status_log_hz: float = param(5.0, unit="Hz", lo=0.1, hi=1000.0, doc="rate of /navsvc/status")
    log_decoded: bool = param(True, doc="log every received and sent message decoded on /mavlink/<dir>/<TYPE>")
    log_raw: bool = param(True, doc="log every received frame raw on /mavlink/raw/<link> (needed to replay)")


@dataclass(frozen=True, slots=True)
class ServiceConfig:
    """The whole configuration: one TOML file with these sections."""

    filter: FilterConfig = section(FilterConfig)
    codec: CodecConfig = section(CodecConfig)
    log: LogConfig = section(LogConfig)
    output: OutputConfig = section(OutputConfig)


def load_config(path: str | None = None, overrides: Iterable[str] = (), base: dict | None = None) -> ServiceConfig:
    """The configuration from defaults, an optional TOML file and ``--set`` overrides.

    ``base`` (a configuration recorded in a log) is applied first, then the file, then the overrides.
    """
    mapping = dict(base or {})
    source = "config"
    if path:
        mapping = _merge(mapping, load_toml(path))
        source = str(path)
    overrides = list(overrides)
    if overrides:
        mapping = apply_overrides(mapping, overrides)
        source = f"{source} + --set" if path else "--set"
    cfg = build(ServiceConfig, mapping, source=source)
    check_config(cfg, mapping, source)
    return cfg


def check_config(cfg: ServiceConfig, mapping: dict, source: str) -> None:
    """The checks across fields, wherever a configuration is loaded (run, replay, config)."""
    # the filter's own (FilterConfig.from_mapping holds them)
    FilterConfig.from_mapping(mapping.get("filter"), source=f"{source} [filter]")
    cfg.codec.key_bytes()  # raises on a key that is not 64 hex digits
    if cfg.codec.min_alt_m >= cfg.codec.max_alt_m:
        raise ConfigError(f"{source}: codec.min_alt_m = {cfg.codec.min_alt_m}: must be below "
                          f"codec.max_alt_m = {cfg.codec.max_alt_m}")


def _merge(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def explicit_keys(path: str | None, overrides: Iterable[str]) -> set[str]:
    """The dotted configuration keys a file and ``--set`` overrides give (``filter.gps.latency_s``)."""
    keys = {o.partition("=")[0].strip() for o in overrides}

    def walk(prefix: str, m: dict) -> None:
        for k, v in m.items():
            if isinstance(v, dict):
                walk(f"{prefix}{k}.", v)
            else:
                keys.add(prefix + k)
    if path:
        walk("", load_toml(path))
    return keys


def recorded_config(path: Path) -> dict | None:
    """The configuration an MCAP log was recorded with, as a nested mapping (None if absent)."""
    meta = LogReader(path).metadata.get("config")
    if not meta:
        return None
    return to_dict(from_flat(ServiceConfig, meta))
