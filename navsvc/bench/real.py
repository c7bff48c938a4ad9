"""``navsvc bench real``: every real dataset in ``../shared/data`` through the live path.

The data folder is ``$NAVSVC_DATA``, else ``../shared/data`` beside the repository; a
missing folder or dataset is said, not an error.

Each dataset's samples are encoded as the MAVLink a vehicle would send
(HIGHRES_IMU, GPS_RAW_INT with h_acc/v_acc/vel_acc and the fix type, a
HEARTBEAT a second) by pymavlink's MAVLink 2 encoder, not navsvc's, so a codec
bug cannot cancel itself; the frames go one at a time into
:meth:`navsvc.service.Pipeline.feed` (what a live run does with each datagram),
in time order. The settings are :class:`~navsvc.service.ServiceConfig`'s
defaults, plus, for ArduPilot logs, what a live run reads from the vehicle's
parameters (:meth:`~navsvc.io.dataflash.DataflashLog.filter_settings`).

Every dataset is played twice over: told, with the settings its log's parameters give (what a
live run reads from a vehicle that answers them), and blind (``"blind": true`` rows), as a live
vehicle that tells nothing: the frames go through the
:class:`~navsvc.io.vehicle.VehicleClient` a live run has (on the data's own clock), which asks
for parameters that are never answered, so the filter is built with the defaults, the
vehicle's kind from its HEARTBEAT and what the client measures itself (the IMU rate).

Each dataset is in a family (ArduPilot, PX4, real) and a split: settings and models are chosen
on the ``development`` half of each family; the ``validation`` half is reported beside it, to
show what a change does on data nothing was chosen on.

Each of those runs twice: with all its GPS, and with GPS outages withheld (the
fixes inside the windows are never sent): 20 s every 60 s from the first minute
while 10 s of GPS remain after the window, or, for a dataset too short for
that, one window of min(20 s, a third of its length) centred in it.

Scores are against the dataset's reference (SIM truth, the RTK-fixed epochs,
comma's pose), at the reference's epochs with the solution interpolated to
them (:func:`navsvc.analysis.compare.error_series`); the log's own autopilot estimate,
where there is one, is scored on the same epochs.
"""

from __future__ import annotations

import importlib.util
import math
import os
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..analysis.compare import Track, error_series, track_of
from ..config import format_override
from ..errors import InputError, NavsvcError
from ..geomag import decimal_year
from ..io.codec import MAV_TYPE_OF_VEHICLE
from ..types import FixOutcome, FixReport, GnssFix, ImuSample, NavMode
from .table import print_table, write_json


def data_folder() -> Path:
    """``$NAVSVC_DATA`` if set, else ``../shared/data`` beside the repository (as the tests look for it)."""
    env = os.environ.get("NAVSVC_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[2].parent / "shared" / "data"


KEYS = ("dataset", "blind", "split", "family", "vehicle", "outage_s", "h_rms_aided_m", "peer_h_rms_aided_m", "outage_end_median_m",
        "outage_end_max_m", "end_inside_3sigma_frac", "reacquire_max_s", "resets", "good_fixes_rejected_frac",
        "nis_mean_per_dof", "peer_nis_mean_per_dof")
SETTLE_S = 10.0  # after alignment, not scored
OUTAGE_S, OUTAGE_EVERY_S, OUTAGE_FIRST_S, OUTAGE_AFTER_S = 20.0, 60.0, 60.0, 10.0
_MAV_TYPE = {"copter": MAV_TYPE_OF_VEHICLE["multirotor"], "car": MAV_TYPE_OF_VEHICLE["car"],
             "pedestrian": MAV_TYPE_OF_VEHICLE["pedestrian"]}  # by the dataset's vehicle
_MAV_AUTOPILOT = {"ardupilot": 3, "px4": 12, "generic": 0}  # MAV_AUTOPILOT_ARDUPILOTMEGA, _PX4, _GENERIC
_FUSED = (FixOutcome.ACCEPTED, FixOutcome.DOWNWEIGHTED)
_INNOVATED = (FixOutcome.ACCEPTED, FixOutcome.DOWNWEIGHTED, FixOutcome.REJECTED)


@dataclass
class Dataset:
    """A recording ready to stream: samples, the reference, the peer, the settings."""

    name: str
    vehicle: str
    imu: list[ImuSample]
    gnss: list[GnssFix]
    reference: Track
    reference_name: str
    peer: Track | None = None
    peer_name: str | None = None
    settings: dict = field(default_factory=dict)  # filter.* overrides a live run would get from the vehicle
    notes: list[str] = field(default_factory=list)
    counts: dict = field(default_factory=dict)  # bad rows of the reader, by reason
    speed: list = field(default_factory=list)  # wheel speeds (SpeedSample), sent as WHEEL_DISTANCE
    peer_nis: dict | None = None  # the peer's own GPS NIS per dof, by what it tests and "all", as it flew
    autopilot: str = "generic"  # what its HEARTBEAT says: "ardupilot", "px4", "generic"
    family: str = "real"  # its registry entry's
    split: str = "development"
    date: str | None = None  # YYYY-MM-DD it was recorded on, where the log tells (its GPS time)

    @property
    def start_us(self) -> int:
        return min(self.imu[0].time_us, self.gnss[0].time_us)

    @property
    def duration_s(self) -> float:
        return (max(self.imu[-1].time_us, self.gnss[-1].time_us) - self.start_us) * 1e-6


@dataclass(frozen=True)
class Entry:
    """One dataset of the registry: where it is and how to read it."""

    name: str
    path: str  # relative to the data folder
    load: Callable[[Path], Dataset] | None  # None: no reader yet
    why_not: str = ""
    family: str = "real"  # "ardupilot", "px4", "real": what the summary lines group by
    split: str = "development"  # or "validation": no setting or model is chosen on it


# -- readers into Datasets ------------------------------------------------------------------

def _autopilot_log(name: str, open_log, peers: tuple[str, ...], note: str, autopilot: str):
    """An autopilot's log (DataFlash, ULog): its samples, its simulator's truth as the reference
    (else its own estimate, which then is no peer), its EKF as the peer, and the filter settings
    its parameters tell (what a live run reads from the vehicle)."""
    def load(path: Path) -> Dataset:
        log = open_log(path)
        imu, gnss, truth = [], [], []
        for s in log.samples(lanes=True):
            (imu if isinstance(s, ImuSample) else gnss if isinstance(s, GnssFix) else truth).append(s)
        peer = next((r for r in (log.references(p) for p in peers) if r), [])
        settings = {f"filter.{k}": v for k, v in log.filter_settings().items()}
        counts = dict(getattr(log.report, "dropped", {}) or {})
        date = getattr(log.report, "start_date", None)
        if not truth and not peer:
            # the importer's own word on why there is no estimate (EKF2 never fused GPS...)
            why = "; ".join(n for n in getattr(log.report, "notes", ()) if "compare with" in n)
            raise InputError(f"{path}: neither truth nor the autopilot's estimate to score against"
                             + (f" ({why})" if why else ""))
        if truth:
            # the ULog reader reads no EKF2 test ratios (this log's are too few and partly unfilled)
            return Dataset(name, "copter", imu, gnss, track_of(truth), "SIM truth",
                           track_of(peer) if peer else None, peer[0].source if peer else None,
                           settings, [note], counts, peer_nis=getattr(log, "ekf_nis", None) if peer else None,
                           autopilot=autopilot, date=date)
        return Dataset(name, "copter", imu, gnss, track_of(peer), f"{peer[0].source} (no truth in the log)",
                       None, None, settings, [note], counts, autopilot=autopilot, date=date)
    return load


def _open_dataflash(path: Path):
    from ..io.dataflash import open_dataflash
    return open_dataflash(path)


def _open_ulog(path: Path):
    from ..io.ulog import open_ulog  # another helper's reader: the entry is enabled only where it exists
    return open_ulog(path)


def _walk(path: Path) -> Dataset:
    from ..io.rtklib import read_imu_csv, read_pos
    pos = read_pos(path / "gnss_1730_sf.pos")
    imu = read_imu_csv(path / "imu_1730.csv", pos.week_start_s)
    fixed = [f for f, q in zip(pos.fixes, pos.quality) if q == 1]
    counts = {**{f"pos: {k}": v for k, v in pos.rejected.items()}, **{f"imu: {k}": v for k, v in imu.rejected.items()}}
    return Dataset("rtklib-walk", "pedestrian", imu.samples, pos.fixes, track_of(fixed), "RTK-fixed epochs",
                   notes=[f"IMU on GPS time by the {imu.clock}; RTK float epochs sent, scored only on fixed ones"],
                   counts=counts)


def _car(path: Path) -> Dataset:
    from ..io.comma import open_segment
    seg = open_segment(path)
    return Dataset("comma2k19", "car", seg.imu, seg.gnss, track_of(seg.reference), "global_pose",
                   notes=["u-blox fixes without accuracy (sent as unknown); the pose is the camera's (lever arm "
                          "ignored); CAN speed sent as WHEEL_DISTANCE"],
                   counts=dict(seg.rejected), speed=seg.speed)


# The split, made once (2026-12-25) and kept: half of each family is validation. The ArduPilot
# logs every earlier setting was chosen on (01, 02, 03, 04, 21) are development, with one of each
# kind the corpus added (turbulent wind, a gyro attack, two GPS-attack flights, a short one); the
# rest are validation. The walk and the car were both used for choosing settings before the split
# existed, so the car's "validation" is not clean: it is marked so for the discipline from now on.
ARDUPILOT_DEVELOPMENT = ("00000001", "00000002", "00000003", "00000004", "00000021", "00000169", "00000009",
                         "00000052", "00000079", "00000018")
ARDUPILOT_VALIDATION = ("00000166", "00000005", "00000006", "00000010", "00000098", "00000113", "00000094",
                        "00000141", "00000153")
PX4_LOGS = (("px4-sitl", "sample_px4_events.ulg", "development"),
            ("px4-cube-orange", "sample_log_small.ulg", "validation"),
            ("px4-fmu-v4pro", "sample_appended_multiple.ulg", "development"))


def registry() -> list[Entry]:
    """Every dataset the bench knows, in the order it runs them; one more log is one more entry."""
    sitl_note = "IMU 0 at 25 Hz; the log's GPS, lagging SIM by one 5 Hz sample"
    entries = [Entry(f"ardupilot-{n}", f"ardupilot-sitl/{n}.BIN",
                     _autopilot_log(f"ardupilot-{n}", _open_dataflash, ("XKF1", "NKF1"), sitl_note, "ardupilot"),
                     family="ardupilot", split=split)
               for split, names in (("development", ARDUPILOT_DEVELOPMENT), ("validation", ARDUPILOT_VALIDATION))
               for n in names]
    entries.append(Entry("rtklib-walk", "rtklib-walk", _walk, family="real", split="development"))
    entries.append(Entry("comma2k19", "comma2k19/segment", _car, family="real", split="validation"))
    have_ulog = importlib.util.find_spec("navsvc.io.ulog") is not None
    for name, file, split in PX4_LOGS:
        entries.append(Entry(name, f"px4-sitl/{file}",
                             _autopilot_log(name, _open_ulog, ("EKF2",), "sensor_combined; EKF2 beside", "px4")
                             if have_ulog else None, "" if have_ulog else "no ULog reader yet",
                             family="px4", split=split))
    return entries


QUICK = "comma2k19"


# -- the stream ----------------------------------------------------------------------------

def outage_windows(duration_s: float) -> list[tuple[float, float]]:
    """GPS outage windows, seconds from the dataset's start (see the module docstring)."""
    out = []
    a = OUTAGE_FIRST_S
    while a + OUTAGE_S + OUTAGE_AFTER_S <= duration_s:
        out.append((a, a + OUTAGE_S))
        a += OUTAGE_EVERY_S
    if not out:
        length = min(OUTAGE_S, duration_s / 3.0)
        out.append((duration_s / 2.0 - length / 2.0, duration_s / 2.0 + length / 2.0))
    return out


def frames(ds: Dataset, withheld_us: list[tuple[int, int]]):
    """(kind, time_us, frame) of the dataset as a vehicle would send them, in time order."""
    from pymavlink.dialects.v20 import common as mav2

    mav = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    mav_type = _MAV_TYPE.get(ds.vehicle, 0)
    autopilot = _MAV_AUTOPILOT[ds.autopilot]
    events = [(s.time_us, 0, s) for s in ds.imu] + [(f.time_us, 1, f) for f in ds.gnss
                                                      if not any(a <= f.time_us < b for a, b in withheld_us)]
    events += [(s.time_us, 2, s) for s in ds.speed]
    events.sort(key=lambda e: (e[0], e[1]))
    next_hb = events[0][0]
    distance, last_speed_us = 0.0, None
    for t, kind, s in events:
        if t >= next_hb:
            msg = mav2.MAVLink_heartbeat_message(mav_type, autopilot, 0, 0, mav2.MAV_STATE_ACTIVE, 3)
            yield "hb", t, _pack(msg, mav)
            next_hb = t + 1_000_000
        if kind == 0:
            g, a, m = s.gyro_b, s.accel_b, s.mag_b
            flags = 0x3F if m is None else 0x1FF
            m = m or (0.0, 0.0, 0.0)
            msg = mav2.MAVLink_highres_imu_message(t, *a, *g, *m, 0.0, 0.0, 0.0, 0.0, flags, s.sensor_id)
            yield "imu", t, _pack(msg, mav)
        elif kind == 1:
            yield "gps", t, _pack(_gps_raw_int(mav2, s), mav)
        else:  # the wheels' distance so far, as a rover's autopilot reports it
            distance += s.speed_m_s * (t - last_speed_us) * 1e-6 if last_speed_us is not None else 0.0
            last_speed_us = t
            msg = mav2.MAVLink_wheel_distance_message(t, 1, [distance] + [0.0] * 15)
            yield "speed", t, _pack(msg, mav)


def _pack(msg, mav) -> bytes:
    frame = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return frame


def _gps_raw_int(mav2, f: GnssFix):
    unknown16 = 65535
    if f.vel_ne is not None:
        speed = math.hypot(*f.vel_ne)
        vel = min(int(round(speed * 100)), unknown16 - 1)
        cog = int(round(math.degrees(math.atan2(f.vel_ne[1], f.vel_ne[0])) * 100)) % 36000 if speed > 0 else unknown16
    else:
        vel = cog = unknown16

    def mm(x):
        return int(round(x * 1000)) if x is not None and x > 0 else 0

    return mav2.MAVLink_gps_raw_int_message(
        f.time_us, f.fix_type, int(round(math.degrees(f.lat_rad) * 1e7)), int(round(math.degrees(f.lon_rad) * 1e7)),
        int(round(f.alt_m * 1000)), unknown16, unknown16, vel, cog, 255 if f.satellites is None else f.satellites,
        0, mm(f.h_acc_m), mm(f.v_acc_m), mm(f.vel_acc_m_s), 0, 0)


@dataclass
class Run:
    """What one pass of a dataset through the pipeline gave."""

    time_us: np.ndarray
    lla: np.ndarray  # (n, 3)
    sigma_ne: np.ndarray  # (n, 2)
    aided: np.ndarray  # (n,) bool: the solution was in aided mode (else prediction)
    reports: list[FixReport]
    resets: int
    aligned_us: int | None
    rejections: dict
    wall_s: float
    blind: bool = False
    learnt: dict = field(default_factory=dict)  # blind: what the live client set from what it measured
    lag_used_s: float | None = None  # the GPS latency the filter ended with
    lag_estimate_s: float | None = None  # its own estimate of it, where it learnt one
    inside: dict = field(default_factory=dict)  # the filter's own figures at the end (Navigator.inside)
    smoothed: object = None  # with --smooth: the lead lane's run smoothed (navsvc.smoother.SmoothedRun)
    smooth_wall_s: float | None = None  # ... and the backward pass's time


def _overrides(ds: Dataset, extra: list[str]) -> list[str]:
    return [format_override(k, v) for k, v in ds.settings.items()] + list(extra)


def _play(ds: Dataset, withheld_us: list[tuple[int, int]], pipe, client, now: list) -> tuple:
    """The dataset's frames into ``pipe`` (and the live ``client``'s poll on the data's clock,
    ``now``); the solutions as they came out: times, positions, sigmas, aided or not, and the
    first one's time."""
    from ..io.vehicle import POLL_S

    t_out, lla, sig, mode = [], [], [], []
    aligned = last = next_poll = None
    for kind, t, frame in frames(ds, withheld_us):
        if client is not None:
            now[0] = t * 1e-6
            if next_poll is None or t >= next_poll:
                client.poll()
                next_poll = t + int(POLL_S * 1e6)
        pipe.feed(frame)
        sol = pipe.solution
        if kind == "imu" and sol is not None and sol is not last and sol.mode in (NavMode.AIDED, NavMode.PREDICTION):
            last = sol
            if not t_out or sol.time_us > t_out[-1]:
                if aligned is None:
                    aligned = sol.time_us
                t_out.append(sol.time_us)
                lla.append((sol.lat_rad, sol.lon_rad, sol.alt_m))
                sig.append(sol.pos_sigma_m[:2])
                mode.append(sol.mode == NavMode.AIDED)
    if client is not None:
        client.finish()
    return t_out, lla, sig, mode, aligned


def stream(ds: Dataset, withheld_us: list[tuple[int, int]], extra: list[str] = (), blind: bool = False,
           smooth: bool = False) -> Run:
    """Feed the dataset frame by frame to a Pipeline with the default settings, plus
    ``ds.settings`` (the vehicle's) unless ``blind``, plus ``extra`` (``--set`` overrides, last).
    ``smooth``: the pipeline's navigators recorded as ``replay --smooth`` records them, and the
    run smoothed after it (:class:`navsvc.smoothing.Smoothing`).

    Blind, the frames also go to a live run's :class:`~navsvc.io.vehicle.VehicleClient` on the
    data's clock (polled every 20 ms of it), whose requests go nowhere: the vehicle that answers
    no parameter of the issue's streamed runs."""
    from ..io.vehicle import VehicleClient
    from ..service import Pipeline, load_config

    cfg = load_config(None, list(extra) if blind else _overrides(ds, extra))
    pipe = Pipeline(cfg)
    if ds.date:  # a live run has its clock: the day it flew is the magnetic model's date
        pipe.set_date(decimal_year(ds.date))
    smoothing = None
    if smooth:
        from ..smoothing import Smoothing
        smoothing = Smoothing(pipe)
    client = None
    now = [0.0]
    if blind:
        client = VehicleClient(pipe, lambda frame: None, clock=lambda: now[0])
        pipe.listener, pipe.hold = client.on_decoded, client.hold
    reports: list[FixReport] = []
    pipe.fix_reports = reports  # every fix that reaches the filter, with the leading navigator's report
    t0 = time.perf_counter()
    t_out, lla, sig, mode, aligned = _play(ds, withheld_us, pipe, client, now)
    wall = time.perf_counter() - t0
    smoothed = smooth_wall = None
    if smoothing is not None:
        smoothed = smoothing.run()
        smooth_wall = time.perf_counter() - t0 - wall
    inside = pipe.inside()
    lag_used = inside.get("gps_latency_used_s", cfg.filter.gps.latency_s)
    return Run(np.array(t_out, np.int64), np.array(lla).reshape(-1, 3), np.array(sig).reshape(-1, 2),
               np.array(mode, bool), reports,
               pipe.nav.status().resets, aligned, pipe.rejections(), wall, blind,
               dict(client.applied or {}) if client is not None else {}, lag_used,
               inside.get("gps_latency_estimate_s"), inside, smoothed, smooth_wall)


# -- scores --------------------------------------------------------------------------------

def _errors_at_reference(track: Track, reference: Track) -> tuple[np.ndarray, np.ndarray]:
    """(t, err NED) of ``track`` minus the reference, at the reference's epochs inside the track."""
    # the one pairing with the roles swapped: a reference is scored only where it was measured
    # (the RTK-fixed epochs), so the denser track is interpolated to it, never the other way
    t, e = error_series(reference, track)
    return t, -e


TIME_FIT_US = 100_000  # the time shifts tried (both ways) by time_fit, in steps of
TIME_FIT_STEP_US = 5_000


def time_fit(track: Track, reference: Track, epochs_us: np.ndarray) -> tuple[float, float] | None:
    """(shift ms, horizontal RMS m) of ``track`` moved in time by the shift (within 100 ms) that
    fits the reference best at ``epochs_us``: how much of an error is timing (a track that shows
    where the vehicle was, late, fits at a negative shift; one ahead, at a positive), and what is
    left of it once that is taken out. None where the best is at either end (no minimum within)."""
    best = None
    for shift in range(-TIME_FIT_US, TIME_FIT_US + 1, TIME_FIT_STEP_US):
        t, e = _errors_at_reference(Track(track.time_us + shift, track.pos, track.frame), reference)
        m = np.isin(t, epochs_us)
        if m.sum() < 0.9 * len(epochs_us):  # a shift that loses epochs at the ends is not compared
            continue
        rms = float(np.sqrt(np.mean(e[m, 0] ** 2 + e[m, 1] ** 2)))
        if best is None or rms < best[1]:
            best = (shift * 1e-3, rms)
    return None if best is None or abs(best[0]) * 1e3 >= TIME_FIT_US else best


_NIS_ROWS = ("pos_n", "pos_e", "pos_d", "vel_n", "vel_e")  # the innovations GPS_RAW_INT can give


def score(ds: Dataset, run: Run, windows_us: list[tuple[int, int]], extra: list[str] = ()) -> dict:
    """One row of the table: ``run`` of ``ds`` with GPS out in ``windows_us`` against its
    reference (and beside the autopilot's own estimate, ``ds.peer``, on the same epochs)."""
    from .smoothed import scores as smoothed_scores
    nan = None
    row = {"dataset": ds.name, "blind": run.blind, "split": ds.split, "family": ds.family, "vehicle": ds.vehicle,
           "outage_s": round(sum(b - a for a, b in windows_us) * 1e-6, 1) if windows_us else 0.0}
    sol = Track(run.time_us, run.lla) if len(run.time_us) else None
    h_rms = peer_rms = None
    n_ref = 0
    ends, inside, detail = [], [], []
    if sol is not None and run.aligned_us is not None:
        t, e, h, aided = _aided_errors(ds, run, sol, windows_us)
        h_rms, peer_rms, n_ref, common = _rms_aided(ds, t, h, aided)
        if not windows_us and n_ref:
            row.update(_time_fits(ds, sol, t[aided] if ds.peer is None else common))
        ends, inside, detail = _outage_ends(ds, run, windows_us, t, e, h)
    row.update({
        "h_rms_aided_m": h_rms,
        "peer_h_rms_aided_m": peer_rms,
        "outage_end_median_m": float(np.median(ends)) if ends else nan,
        "outage_end_max_m": float(np.max(ends)) if ends else nan,
        "end_inside_3sigma_frac": float(np.mean(inside)) if inside else nan,
    })
    row.update(_fix_figures(ds, run, windows_us))
    row["n_ref"] = n_ref
    row.update(_run_facts(ds, run, windows_us, extra))
    row["outage_ends"] = detail
    row["fix_outcomes"] = dict(Counter(r.outcome.name.lower() for r in run.reports))
    row["inputs_dropped"] = run.rejections  # by the codec and the filter, by reason
    row["wall_s"] = round(run.wall_s, 2)
    # with --smooth: the backward pass's time (the forward pass recording is in wall_s)
    row["smooth_wall_s"] = None if run.smooth_wall_s is None else round(run.smooth_wall_s, 2)
    row.update(smoothed_scores(ds, run, windows_us, run.smoothed, SETTLE_S))
    if math.isinf(row["reacquire_max_s"] or 0.0):
        row["reacquire_max_s"] = None
        row["never_reacquired"] = True
    return row


def _aided_errors(ds: Dataset, run: Run, sol: Track, windows_us) -> tuple:
    """The solution's error at each reference epoch (t, NED error, horizontal error) and which
    epochs are scored: aided, settled after the alignment, outside the outages."""
    t, e = _errors_at_reference(sol, ds.reference)
    aided = (t >= run.aligned_us + int(SETTLE_S * 1e6))
    for a, b in windows_us:
        aided &= ~((t >= a) & (t < b))
    # a reference epoch is aided where the solution then (the last output at or before it)
    # had GPS: the output at the first fix after an outage is made before that fix is fused
    last = np.clip(np.searchsorted(run.time_us, t, side="right") - 1, 0, len(run.time_us) - 1)
    aided &= run.aided[last]
    return t, e, np.hypot(e[:, 0], e[:, 1]), aided


def _rms_aided(ds: Dataset, t, h, aided) -> tuple:
    """Horizontal RMS over the aided epochs, and the autopilot's beside it on the epochs both have
    (then navsvc's on those too): (RMS, the peer's RMS or None, epochs, the common epochs)."""
    h_rms = peer_rms = common = None
    n_ref = int(aided.sum())
    if n_ref:
        h_rms = float(np.sqrt(np.mean(h[aided] ** 2)))
    if ds.peer is not None and n_ref:
        tp, ep = _errors_at_reference(ds.peer, ds.reference)
        common = np.intersect1d(t[aided], tp)
        if len(common):
            hp = np.hypot(ep[:, 0], ep[:, 1])[np.isin(tp, common)]
            hn = h[aided][np.isin(t[aided], common)]
            peer_rms = float(np.sqrt(np.mean(hp ** 2)))
            h_rms = float(np.sqrt(np.mean(hn ** 2)))  # on the same epochs as the peer
            n_ref = len(common)
    return h_rms, peer_rms, n_ref, common


def _time_fits(ds: Dataset, sol: Track, scored) -> dict:
    """The time shift that fits the solution (and the peer) best to the reference on ``scored``."""
    fit = time_fit(sol, ds.reference, scored)
    out = {"time_fit": None if fit is None else {"shift_ms": fit[0], "h_rms_m": fit[1]}}
    if ds.peer is not None:
        fit = time_fit(ds.peer, ds.reference, scored)
        out["peer_time_fit"] = None if fit is None else {"shift_ms": fit[0], "h_rms_m": fit[1]}
    return out


def _outage_ends(ds: Dataset, run: Run, windows_us, t, e, h) -> tuple[list, list, list]:
    """At each outage's last reference epoch: the horizontal error, whether it is inside 3 sigma,
    and the detail row."""
    ends, inside, detail = [], [], []
    for a, b in windows_us:
        m = (t >= a) & (t < b)
        if not m.any():
            continue
        k = np.nonzero(m)[0][-1]
        ends.append(float(h[k]))
        j = int(np.clip(np.searchsorted(run.time_us, t[k]), 0, len(run.time_us) - 1))
        sn, se = run.sigma_ne[j]
        inside.append(bool(abs(e[k, 0]) <= 3 * sn and abs(e[k, 1]) <= 3 * se))
        detail.append({"t_s": round((t[k] - ds.start_us) * 1e-6, 2), "err_n_m": round(float(e[k, 0]), 3),
                       "err_e_m": round(float(e[k, 1]), 3), "sigma_n_m": round(float(sn), 3),
                       "sigma_e_m": round(float(se), 3), "inside_3sigma": inside[-1]})
    return ends, inside, detail


def _fix_figures(ds: Dataset, run: Run, windows_us) -> dict:
    """What became of the fixes: reacquisition after each outage, resets, rejections, the NIS."""
    nan = None
    reacq = []
    for _a, b in (windows_us if run.aligned_us is not None else []):
        after = [r.time_us for r in run.reports if r.time_us >= b and r.outcome in _FUSED]
        reacq.append((after[0] - b) * 1e-6 if after else math.inf)
    offered = len(run.reports)
    rejected = sum(r.outcome == FixOutcome.REJECTED for r in run.reports)
    # nu^2 / S per innovation row (a mean over all of them alone hides which sits off 1); GPS_RAW_INT
    # has no vertical velocity: a report's sixth innovation (INS vel D minus 0) was neither tested
    # nor fused, so it is left out
    by_row = {name: [r.innovation[i] ** 2 / r.innovation_var[i] for r in run.reports
                     if r.outcome in _INNOVATED and len(r.innovation) > i and r.innovation_var[i] > 0]
              for i, name in enumerate(_NIS_ROWS)}
    nis = [v for values in by_row.values() for v in values]
    return {
        "reacquire_max_s": float(max(reacq)) if reacq else nan,
        "resets": run.resets,
        # a gap in the data longer than the INS may coast resets it to the next fix: not forced by fixes
        "resets_after_time_jump": sum(r.outcome == FixOutcome.RESET and "time jump" in r.reason for r in run.reports),
        "good_fixes_rejected_frac": rejected / offered if offered else nan,
        "nis_mean_per_dof": float(np.mean(nis)) if nis else nan,
        "nis_mean_by_row": {k: float(np.mean(v)) if v else nan for k, v in by_row.items()},
        # the autopilot had every fix: its consistency is beside the all-GPS row only
        "peer_nis_mean_per_dof": ds.peer_nis["all"] if ds.peer_nis and not windows_us else nan,
        "peer_nis_by_group": ({k: v for k, v in ds.peer_nis.items() if k != "all"}
                              if ds.peer_nis and not windows_us else nan),
    }


def _run_facts(ds: Dataset, run: Run, windows_us, extra) -> dict:
    """What the run used and learnt: the lag, the GNSS model, the settings, when it aligned."""
    return {
        "lag_used_ms": None if run.lag_used_s is None else round(run.lag_used_s * 1e3, 1),
        "lag_estimate_ms": None if run.lag_estimate_s is None else round(run.lag_estimate_s * 1e3, 1),
        # the lag the log's parameters give (a simulator's: its truth), for the blind row to be judged by
        "lag_told_ms": (round(ds.settings["filter.gps.latency_s"] * 1e3, 1)
                        if "filter.gps.latency_s" in ds.settings else None),
        "gps_scatter": run.inside.get("gps_scatter"),
        "gps_lever_arm_b": run.inside.get("gps_lever_arm_b"),  # learnt (navsvc.lever_arm), None: the one in use kept
        "gnss_model": run.inside.get("gnss_model"),
        "gnss_model_trial": run.inside.get("gnss_model_trial"),
        "reference": ds.reference_name,
        "peer": ds.peer_name,
        "settings": _said(run.learnt if run.blind else ds.settings, extra, run.blind),
        "aligned_s": None if run.aligned_us is None else round((run.aligned_us - ds.start_us) * 1e-6, 2),
        "windows_s": [[round((a - ds.start_us) * 1e-6, 1), round((b - ds.start_us) * 1e-6, 1)] for a, b in windows_us],
    }


def _said(settings: dict, extra, blind: bool) -> str:
    """The settings a row ran with, as the table's settings line gives them."""
    said = [f"{k.removeprefix('filter.')}={v:g}" if isinstance(v, float) else f"{k.removeprefix('filter.')}={v}"
            for k, v in settings.items()] + [f"--set {x}" for x in extra]
    if blind:
        return "blind: " + (", ".join(said) if said else "defaults")
    return ", ".join(said) or "defaults"


def run_dataset(ds: Dataset, extra: list[str] = (), blind: tuple[bool, ...] = (False,), smooth: bool = False) -> list[dict]:
    """The dataset with all its GPS, then with the outages withheld: one row each, told, then
    blind, as ``blind`` lists them; ``smooth``: each pass smoothed too (the smoothed columns)."""
    rows = []
    for b in blind:
        for windows_s in ([], outage_windows(ds.duration_s)):
            w_us = [(ds.start_us + int(a * 1e6), ds.start_us + int(b_ * 1e6)) for a, b_ in windows_s]
            rows.append(score(ds, stream(ds, w_us, extra, blind=b, smooth=smooth), w_us, extra))
    return rows


# -- targets -------------------------------------------------------------------------------

def _checker(out: list):
    """``check(name, [(row, value)...], ok)``: appends (target, met, detail) to ``out``, the
    detail naming the rows that miss (a blind row as such); rows without a value are not judged."""
    def check(name, vals, ok):
        vals = [(r, v) for r, v in vals if v is not None]
        if not vals:
            out.append((name, None, "nothing measured"))
            return
        bad = [f"{r['dataset']}/{r['outage_s']:g}s{'/blind' if r.get('blind') else ''} {v:.3g}" for r, v in vals
               if not ok(v)]
        out.append((name, not bad, "all rows" if not bad else "; ".join(bad)))
    return check


def targets(rows: list[dict]) -> list[tuple[str, bool | None, str]]:
    """(target, met, detail) for each of issue 12's targets that this bench measures."""
    out = []
    check = _checker(out)

    check(">= 90 % of outage ends inside 3 sigma", [(r, r["end_inside_3sigma_frac"]) for r in rows],
          lambda v: v >= 0.9)
    never = [r for r in rows if r.get("never_reacquired")]
    check("reacquire <= 1 s after every outage", [(r, r["reacquire_max_s"]) for r in rows], lambda v: v <= 1.0)
    if never:
        out[-1] = (out[-1][0], False, ("" if out[-1][1] else out[-1][2] + "; ") + "never: "
                   + ", ".join(f"{r['dataset']}/{r['outage_s']:g}s" for r in never))
    unaligned = sorted({r["dataset"] for r in rows if r["aligned_s"] is None})
    out.append(("aligned on every dataset (else nothing is scored)", not unaligned,
                "all" if not unaligned else "never aligned: " + ", ".join(unaligned)))
    check("no reset forced by good fixes", [(r, r["resets"] - r.get("resets_after_time_jump", 0)) for r in rows],
          lambda v: v == 0)
    check("NIS per dof in [0.5, 2]", [(r, r["nis_mean_per_dof"]) for r in rows], lambda v: 0.5 <= v <= 2.0)
    check("aided RMS <= the autopilot's own", [(r, None if r["peer_h_rms_aided_m"] is None or r["h_rms_aided_m"] is None
                                                 else r["h_rms_aided_m"] - r["peer_h_rms_aided_m"]) for r in rows],
          lambda v: v <= 0.0)
    check("RTK walk aided RMS <= 0.10 m", [(r, r["h_rms_aided_m"]) for r in rows if r["dataset"] == "rtklib-walk"],
          lambda v: v <= 0.10)
    return out


# -- the command ---------------------------------------------------------------------------

HEADERS = ["dataset", "split", "told", "outage s", "aided RMS m", "peer m", "x peer", "x told", "end med m",
           "end max m", "in 3sig", "reacq s", "resets", "rej frac", "NIS/dof", "peer NIS", "lag ms", "n ref",
           "aligned s", "wall s"]
RATIO_KEYS = ("h_rms_aided_m", "outage_end_median_m")  # what a blind row is held to its told row by


def _ratio(a, b):
    return None if a is None or b is None or b <= 0 else a / b


def add_ratios(rows: list[dict]) -> None:
    """Each row's aided RMS over its peer's (``x_peer``) and, for a blind row, its figures over the
    told row's of the same dataset and outage setting (``x_told``: the aided RMS; ``x_told_end``:
    the outage-end median)."""
    told = {(r["dataset"], r["outage_s"]): r for r in rows if not r["blind"]}
    for r in rows:
        r["x_peer"] = _ratio(r["h_rms_aided_m"], r["peer_h_rms_aided_m"])
        t = told.get((r["dataset"], r["outage_s"])) if r["blind"] else None
        r["x_told"] = _ratio(r["h_rms_aided_m"], t["h_rms_aided_m"]) if t else None
        r["x_told_end"] = _ratio(r["outage_end_median_m"], t["outage_end_median_m"]) if t else None


def family_summary(rows: list[dict]) -> list[dict]:
    """Per family, split and told/blind: the median and worst ratio to the autopilot's estimate
    and (blind) to the told row."""
    out = []
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["family"], r["split"], r["blind"]), []).append(r)
    for (family, split, blind), rs in sorted(groups.items()):
        item = {"family": family, "split": split, "blind": blind, "rows": len(rs)}
        for key in ("x_peer", "x_told", "x_told_end"):
            vals = [r[key] for r in rs if r.get(key) is not None]
            item[f"{key}_median"] = float(np.median(vals)) if vals else None
            item[f"{key}_worst"] = max(vals) if vals else None
            item[f"{key}_worst_row"] = (max((r for r in rs if r.get(key) is not None), key=lambda r: r[key])["dataset"]
                                        if vals else None)
        out.append(item)
    return out


def targets_24(rows: list[dict]) -> list[tuple[str, bool | None, str]]:
    """(target, met, detail) for issue 24's targets that this bench measures."""
    out = []
    check = _checker(out)

    blind = [r for r in rows if r["blind"]]
    check("blind within 1.25x of told (aided RMS)", [(r, r["x_told"]) for r in blind], lambda v: v <= 1.25)
    check("blind within 1.25x of told (outage-end median)", [(r, r["x_told_end"]) for r in blind],
          lambda v: v <= 1.25)
    check("blind ArduPilot SITL rows <= 0.5x EKF3", [(r, r["x_peer"]) for r in blind if r["family"] == "ardupilot"],
          lambda v: v <= 0.5)
    check("no worse than EKF3 on any SITL log, told and blind",
          [(r, r["x_peer"]) for r in rows if r["family"] == "ardupilot"], lambda v: v <= 1.0)
    check("lag learnt within 20 ms of the simulator's (blind)",
          [(r, None if r["lag_told_ms"] is None or r["lag_used_ms"] is None else abs(r["lag_used_ms"] - r["lag_told_ms"]))
           for r in blind if r["family"] == "ardupilot" and r["outage_s"] == 0], lambda v: v <= 20.0)
    check("NIS per dof <= 2 (never over-confident)", [(r, r["nis_mean_per_dof"]) for r in rows], lambda v: v <= 2.0)
    check(">= 90 % of outage ends inside 3 sigma", [(r, r["end_inside_3sigma_frac"]) for r in rows],
          lambda v: v >= 0.9)
    check("no forced reset", [(r, r["resets"] - r.get("resets_after_time_jump", 0)) for r in rows], lambda v: v == 0)
    check("re-acquisition within 1 s", [(r, r["reacquire_max_s"]) for r in rows], lambda v: v <= 1.0)
    return out


def targets_29(rows: list[dict]) -> list[tuple[str, bool | None, str]]:
    """(target, met, detail) for issue 29's targets (the smoother's, on the rows with outages;
    nothing measured without ``--smooth``)."""
    out = []
    check = _checker(out)

    outages = [r for r in rows if r["outage_s"] > 0]
    check("smoothed outage RMS <= 1/4 of real time's",
          [(r, _ratio(r["smoothed_outage_rms_m"], r["outage_rms_m"])) for r in outages], lambda v: v <= 0.25)
    check(">= 90 % of smoothed epochs inside their 3 sigma", [(r, r["smoothed_in_3sigma_frac"]) for r in outages],
          lambda v: v >= 0.9)
    check("smoothed aided RMS <= real time's (m over)",
          [(r, None if r["smoothed_h_rms_aided_m"] is None or r["h_rms_aided_m"] is None
            else r["smoothed_h_rms_aided_m"] - r["h_rms_aided_m"]) for r in outages], lambda v: v <= 0.0)
    return out


SMOOTH_HEADERS = ["dataset", "told", "outage s", "aided RMS m", "smoothed m", "outage RMS m", "smoothed m",
                  "x real time", "sm in 3sig", "lag fit ms", "wall s", "smooth s"]


def select(entries: list[Entry], args) -> list[Entry]:
    """The entries ``--quick``, ``--only`` and ``--split`` leave."""
    if getattr(args, "quick", False):
        entries = [e for e in entries if e.name == QUICK]
    only = getattr(args, "only", None)
    if only:
        entries = [e for e in entries if any(o in e.name for o in only)]
    split = getattr(args, "split", None)
    if split:
        entries = [e for e in entries if e.split == split]
    return entries


def modes(args) -> tuple[bool, ...]:
    """Told and blind (the default), or one of them (``--told``, ``--blind``)."""
    if getattr(args, "blind", False) and not getattr(args, "told", False):
        return (True,)
    if getattr(args, "told", False) and not getattr(args, "blind", False):
        return (False,)
    return (False, True)


def run(args) -> int:
    data = data_folder()
    if not data.is_dir():
        print(f"bench real: no data folder at {data}: nothing to run")
        write_json(getattr(args, "json", None), {"data": str(data), "rows": [], "not_run": ["all: no data folder"]})
        return 0
    extra = list(getattr(args, "set", None) or [])
    if extra:  # a bad override is a usage error before minutes of running
        from ..service import load_config
        load_config(None, extra)
    entries = select(registry(), args)
    # a blind row is judged against its told row: with --blind alone the told rows run too, unprinted
    wanted = modes(args)
    runs = (False, True) if True in wanted else wanted
    smooth = bool(getattr(args, "smooth", False))
    rows, not_run, info = [], [], {}
    t0 = time.perf_counter()
    for e in entries:
        p = data / e.path
        if e.load is None or not p.exists():
            not_run.append(f"{e.name}: {e.why_not or 'not in ' + str(data)}")
            continue
        try:
            ds = e.load(p)
        except NavsvcError as exc:  # a damaged or unexpected file is a row not run, not the end of the bench
            not_run.append(f"{e.name}: {exc}")
            continue
        ds.family, ds.split = e.family, e.split
        info[ds.name] = {"reference": ds.reference_name, "peer": ds.peer_name, "notes": ds.notes,
                         "reader_counts": ds.counts, "imu": len(ds.imu), "gnss": len(ds.gnss),
                         "duration_s": round(ds.duration_s, 1), "family": e.family, "split": e.split}
        rows.extend(run_dataset(ds, extra, runs, smooth))
    total = time.perf_counter() - t0
    add_ratios(rows)
    rows = [r for r in rows if r["blind"] in wanted]
    families = family_summary(rows)
    tg, tg24, tg29 = targets(rows), targets_24(rows), targets_29(rows)
    _print_results(rows, not_run, families, (("targets (issue 12):", tg), ("targets (issue 24):", tg24),
                                             ("targets (issue 29, --smooth):", tg29 if smooth else [])), smooth)
    print(f"{total:.1f} s")
    write_json(getattr(args, "json", None), {
        "data": str(data), "rows": rows, "not_run": not_run, "datasets": info, "families": families,
        "targets": [{"target": n, "met": m, "detail": d} for n, m, d in tg],
        "targets_24": [{"target": n, "met": m, "detail": d} for n, m, d in tg24],
        "targets_29": [{"target": n, "met": m, "detail": d} for n, m, d in tg29], "wall_s": round(total, 1)})
    return 0


def _print_results(rows: list[dict], not_run: list[str], families: list[dict], target_lists, smooth: bool) -> None:
    """bench real's tables: the rows, the smoothed ones (``smooth``), what was not run, the
    settings, the families' summaries and the targets (title, [(name, met, detail)])."""
    table = [[r["dataset"], r["split"][:3], "blind" if r["blind"] else "told", r["outage_s"],
              *(_na(r[k]) for k in ("h_rms_aided_m", "peer_h_rms_aided_m", "x_peer", "x_told", "outage_end_median_m",
                                    "outage_end_max_m", "end_inside_3sigma_frac", "reacquire_max_s", "resets",
                                    "good_fixes_rejected_frac", "nis_mean_per_dof", "peer_nis_mean_per_dof",
                                    "lag_used_ms", "n_ref", "aligned_s")), r["wall_s"]] for r in rows]
    print_table(HEADERS, table)
    if smooth:
        print("smoothed (RTS after each pass):")
        print_table(SMOOTH_HEADERS, [[r["dataset"], "blind" if r["blind"] else "told", r["outage_s"],
                                      *(_na(r[k]) for k in ("h_rms_aided_m", "smoothed_h_rms_aided_m", "outage_rms_m",
                                                            "smoothed_outage_rms_m")),
                                      _na(_ratio(r["smoothed_outage_rms_m"], r["outage_rms_m"])),
                                      _na(r["smoothed_in_3sigma_frac"]), _na(r["smoothed_lag_ms"]), r["wall_s"],
                                      _na(r["smooth_wall_s"])]
                                     for r in rows])
    for n in not_run:
        print(f"not run: {n}")
    print("settings: " + "; ".join(f"{r['dataset']}: {r['settings']}" for r in rows if r["outage_s"] == 0))
    print("by family (ratios: median / worst, worst row):")
    for f in families:
        parts = [f"{f['family']} {f['split']} {'blind' if f['blind'] else 'told'} ({f['rows']} rows)"]
        for key, label in (("x_peer", "x autopilot"), ("x_told", "x told"), ("x_told_end", "end x told")):
            if f[f"{key}_median"] is not None:
                parts.append(f"{label} {f[key + '_median']:.3g} / {f[key + '_worst']:.3g} {f[key + '_worst_row']}")
        print("  " + "; ".join(parts))
    for title, items in target_lists:
        print(title)
        for name, met, detail in items:
            print(f"  {'MET    ' if met else 'NOT MET' if met is False else 'n/a    '} {name}: {detail}")


def _na(v):
    return "-" if v is None else v
