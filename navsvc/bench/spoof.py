"""``navsvc bench spoof``: GNSS attacks detected, refused and navigated through.

Each source (emitter scenarios, and the real shared datasets with the attacks put into their
fixes as ``navsvc replay --gps-spoof`` does) runs through :class:`navsvc.service.Pipeline`
with ``filter.spoof.enabled`` on: clean, once per attack of :data:`ATTACKS`, and once with a
plain outage of the same window. Per attack: whether and when it was detected (seconds after
its start), the horizontal error at detection and at the attack's end, and the outage's error
at the same end. Per clean run: the false alarms (detections with no attack).

Errors are against the source's reference: the emitter's truth; the SIM truth, RTK-fixed
epochs or comma's pose of the real datasets (as ``navsvc bench real``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..analysis.compare import Track, error_series, track_of
from ..config import format_override
from ..gnss_attacks import Attack, SIZE_UNIT
from ..types import GnssFix, ImuSample, TruthSample
from .table import print_table, write_json

# (kind, size): drags and steps at and above the targets, a slow ramp, time spoofing,
# a meacon, jamming (lost and degraded)
ATTACKS = [("drag", 0.5), ("drag", 2.0), ("drag-pos", 0.5), ("accel", 0.1), ("step", 2.0), ("step", 10.0),
           ("time", 0.1), ("time", 0.5), ("meacon", 2.0), ("jam", 0.0), ("jam", 20.0)]
QUICK_ATTACKS = [("drag", 0.5), ("step", 2.0), ("time", 0.1)]
EMITTER = [("survey", 240.0), ("drive", 240.0), ("multirotor", 240.0)]
REAL = ["ardupilot-00000001", "comma2k19", "rtklib-walk"]
# what runs clean only (false alarms): every shared dataset bench real knows, and more SITL logs
CLEAN_BINS = ["00000002", "00000003", "00000004", "00000005", "00000006", "00000009", "00000010", "00000018",
              "00000021", "00000052", "00000079", "00000094", "00000098", "00000113", "00000141", "00000153",
              "00000166", "00000169"]
ON = ["filter.spoof.enabled=true"]
_VEHICLE = {"copter": "multirotor", "car": "car", "pedestrian": "pedestrian"}  # filter.vehicle by Dataset.vehicle


@dataclass
class Source:
    """Samples in time order, the reference to score against, the settings a run takes."""

    name: str
    samples: list
    reference: Track
    settings: list[str]

    @property
    def start_us(self) -> int:
        return self.samples[0].time_us

    @property
    def duration_s(self) -> float:
        return (self.samples[-1].time_us - self.start_us) * 1e-6

    def window(self) -> tuple[float, float]:
        """The attack window: from 40 % of the run (half of one under 150 s, which the innovation
        tests' arming after alignment would take too much of), 30 s or a quarter of it."""
        d = self.duration_s
        a = (0.5 if d < 150.0 else 0.4) * d
        return a, a + min(30.0, 0.25 * d)


@dataclass
class Flown:
    track: Track
    detections: list[tuple[float, str]]  # (s from the start, STATUSTEXT) of each suspicion
    jams: list[float]
    wall_s: float


def emitter_source(name: str, duration_s: float, seed: int = 1, overrides: dict | None = None) -> Source:
    """The emitter's scenario ``name`` (with ``overrides``, as ``load_scenario`` takes them) for
    ``duration_s``: its samples, its truth, the settings its operator would give."""
    from sitl.emitter import Emitter
    from sitl.scenario import load_scenario

    from .scenarios import operator_config
    sc = load_scenario(name, {"trajectory.duration_s": duration_s, **(overrides or {})})
    samples = list(Emitter(sc, seed=seed).samples())
    truth = [s for s in samples if isinstance(s, TruthSample)]
    cfg = operator_config(sc)
    settings = [format_override(f"filter.{k}", v) for k, v in _flat(
        {"vehicle": cfg.vehicle, "gps": {"lever_arm_b": list(cfg.gps.lever_arm_b), "latency_s": cfg.gps.latency_s},
         "align": {"mag_declination_rad": cfg.align.mag_declination_rad}}).items()]
    return Source(f"emitter-{name}", [s for s in samples if not isinstance(s, TruthSample)], track_of(truth),
                  settings)


def _flat(d: dict, pre: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{pre}{k}."))
        else:
            out[f"{pre}{k}"] = v
    return out


# the shared ArduPilot logs bench real does not run, by name: their path in the data folder
# (px4-sitl/sample_log_small.ulg is not among them: its import fails on an empty EKF2 topic)
EXTRA_LOGS = {f"ardupilot-{n}": f"ardupilot-sitl/{n}.BIN" for n in CLEAN_BINS}


def real_source(name: str, folder) -> Source | None:
    """A shared dataset by its bench real name (or one of EXTRA_LOGS); None where it is missing."""
    from . import real
    entry = next((e for e in real.registry() if e.name == name), None)
    if entry is not None:
        load, path = entry.load, entry.path
    else:
        path = EXTRA_LOGS[name]
        load = real._autopilot_log(name, real._open_dataflash, ("XKF1",), "")
    p = folder / path
    if load is None or not p.exists():
        return None
    ds = load(p)
    samples = sorted([*ds.imu, *ds.gnss, *ds.speed], key=lambda s: (s.time_us, not isinstance(s, ImuSample)))
    # the kind of vehicle, which bench real's HEARTBEAT tells (the car's constraints, a walker's gait)
    settings = {"filter.vehicle": _VEHICLE.get(ds.vehicle, "auto"), **ds.settings}
    return Source(name, samples, ds.reference, [format_override(k, v) for k, v in settings.items()])


def fly(src: Source, attacks=(), outages=(), extra=(), send=None) -> Flown:
    """The source through a Pipeline with ``attacks`` (or ``outages``) in its fixes; ``send``
    takes each MAVLink frame the service sends the vehicle."""
    from ..service import Pipeline, load_config

    cfg = load_config(None, [*src.settings, *ON, *extra])
    pipe = Pipeline(cfg, send=send, gps_outages_s=outages, gps_attacks=attacks)
    pipe.track = []
    detections, jams = [], []
    count, jam = 0, False
    t0 = time.perf_counter()
    for s in src.samples:
        pipe.on_sample(s)
        if isinstance(s, GnssFix):
            det = pipe.nav.gnss.spoof
            t = (s.time_us - src.start_us) * 1e-6
            if det.detections > count:
                detections.append((t, det.why))
            if det.jamming and not jam:
                jams.append(t)
            count, jam = det.detections, det.jamming
    return Flown(track_of(pipe.track), detections, jams, time.perf_counter() - t0)


def horizontal_error(fl: Flown, ref: Track, start_us: int) -> tuple[np.ndarray, np.ndarray]:
    """(seconds from the start, horizontal error m) at the reference's epochs."""
    t, e = error_series(ref, fl.track)
    return (np.asarray(t) - start_us) * 1e-6, np.hypot(e[:, 0], e[:, 1])


def _at(t: np.ndarray, h: np.ndarray, when: float) -> float:
    """The error at the last reference epoch not after ``when``."""
    k = int(np.searchsorted(t, when, side="right")) - 1
    return float(h[k]) if 0 <= k < len(h) else float("nan")


def attack_row(src: Source, kind: str, size: float, outage_end: float, extra=()) -> dict:
    a, b = src.window()
    att = Attack(kind, a, b, size)
    fl = fly(src, attacks=[att], extra=extra)
    t, h = horizontal_error(fl, src.reference, src.start_us)
    inside = [d for d in fl.detections if a <= d[0] < b + 5.0]
    if kind == "jam" and size > 0:
        inside = [(j, "jamming") for j in fl.jams if a <= j < b] or inside
    before = [d for d in fl.detections if d[0] < a]
    det = inside[0] if inside else None
    return {"source": src.name, "attack": kind, "size": size, "unit": SIZE_UNIT[kind], "start_s": a, "end_s": b,
            "detected": det is not None, "detect_s": det[0] - a if det else None,
            "why": det[1] if det else "", "err_at_detect_m": _at(t, h, det[0]) if det else None,
            "err_at_end_m": _at(t, h, b), "max_err_m": float(h[(t >= a) & (t <= b)].max()) if len(h) else None,
            "outage_end_m": outage_end, "alarms_before": len(before), "wall_s": fl.wall_s}


def outage_end(src: Source) -> float:
    a, b = src.window()
    fl = fly(src, outages=[(a, b)])
    t, h = horizontal_error(fl, src.reference, src.start_us)
    return _at(t, h, b)


def clean_row(src: Source) -> dict:
    fl = fly(src)
    t, h = horizontal_error(fl, src.reference, src.start_us)
    return {"source": src.name, "duration_s": src.duration_s, "false_alarms": len(fl.detections),
            "alarms": [d[1] for d in fl.detections], "jam_alarms": len(fl.jams),
            "h_rms_m": float(np.sqrt(np.mean(h * h))) if len(h) else None}


def run(args) -> int:
    from .real import data_folder

    quick = bool(args.quick)
    attacks = QUICK_ATTACKS if quick else ATTACKS
    folder = data_folder()
    sources = [emitter_source(n, 120.0 if quick else d) for n, d in (EMITTER[:1] if quick else EMITTER)]
    for name in (REAL[1:2] if quick else REAL):
        s = real_source(name, folder)
        if s is not None:
            sources.append(s)
    rows, clean = [], []
    for src in sources:
        clean.append(clean_row(src))
        end = outage_end(src)
        rows += [attack_row(src, k, s, end) for k, s in attacks]
    if not quick:
        for name in ["rtklib-walk", "px4-sitl", *(f"ardupilot-{n}" for n in CLEAN_BINS)]:
            if any(c["source"] == name for c in clean):
                continue
            s = real_source(name, folder)
            if s is not None:
                clean.append(clean_row(s))
        for seed in (2, 3):
            for n, d in EMITTER:
                clean.append(clean_row(emitter_source(n, d, seed)) | {"source": f"emitter-{n}-seed{seed}"})
    print("navsvc bench spoof: attacks detected (filter.spoof.enabled=true)")
    print_table(["source", "attack", "size", "detected", "detect s", "err@det m", "err@end m", "outage end m",
                 "max m", "why"],
                [[r["source"], r["attack"], f"{r['size']:g} {r['unit']}", r["detected"], _na(r["detect_s"]),
                  _na(r["err_at_detect_m"]), _na(r["err_at_end_m"]), _na(r["outage_end_m"]), _na(r["max_err_m"]),
                  r["why"]] for r in rows])
    print()
    print_table(["clean source", "duration s", "false alarms", "jamming said", "h RMS m"],
                [[c["source"], c["duration_s"], c["false_alarms"], c["jam_alarms"], _na(c["h_rms_m"])] for c in clean])
    write_json(args.json, {"benchmark": "spoof", "quick": quick, "rows": rows, "false_alarms": clean})
    return 0


def _na(v):
    return "n/a" if v is None or isinstance(v, float) and math.isnan(v) else v
