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

Every dataset runs twice: with all its GPS, and with GPS outages withheld (the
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
from ..io.codec import MAV_TYPE_OF_VEHICLE
from ..types import FixOutcome, FixReport, GnssFix, ImuSample, NavMode
from . import print_table, write_json


def data_folder() -> Path:
    """``$NAVSVC_DATA`` if set, else ``../shared/data`` beside the repository (as the tests look for it)."""
    env = os.environ.get("NAVSVC_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[2].parent / "shared" / "data"


KEYS = ("dataset", "vehicle", "outage_s", "h_rms_aided_m", "peer_h_rms_aided_m", "outage_end_median_m",
        "outage_end_max_m", "end_inside_3sigma_frac", "reacquire_max_s", "resets", "good_fixes_rejected_frac",
        "nis_mean_per_dof", "peer_nis_mean_per_dof")
SETTLE_S = 10.0  # after alignment, not scored
OUTAGE_S, OUTAGE_EVERY_S, OUTAGE_FIRST_S, OUTAGE_AFTER_S = 20.0, 60.0, 60.0, 10.0
_MAV_TYPE = {"copter": MAV_TYPE_OF_VEHICLE["multirotor"], "car": MAV_TYPE_OF_VEHICLE["car"],
             "pedestrian": MAV_TYPE_OF_VEHICLE["pedestrian"]}  # by the dataset's vehicle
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


# -- readers into Datasets ------------------------------------------------------------------

def _autopilot_log(name: str, open_log, peers: tuple[str, ...], note: str):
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
        if not truth and not peer:
            raise InputError(f"{path}: neither truth nor the autopilot's estimate to score against")
        if truth:
            # the ULog reader reads no EKF2 test ratios (this log's are too few and partly unfilled)
            return Dataset(name, "copter", imu, gnss, track_of(truth), "SIM truth",
                           track_of(peer) if peer else None, peer[0].source if peer else None,
                           settings, [note], counts, peer_nis=getattr(log, "ekf_nis", None) if peer else None)
        return Dataset(name, "copter", imu, gnss, track_of(peer), f"{peer[0].source} (no truth in the log)",
                       None, None, settings, [note], counts)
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


def registry() -> list[Entry]:
    """Every dataset the bench knows, in the order it runs them; one more log is one more entry."""
    sitl_note = "IMU 0 at 25 Hz; the log's GPS, lagging SIM by one 5 Hz sample"
    entries = [Entry(f"ardupilot-{n}", f"ardupilot-sitl/{n}.BIN",
                     _autopilot_log(f"ardupilot-{n}", _open_dataflash, ("XKF1", "NKF1"), sitl_note))
               for n in ("00000001", "00000002", "00000004", "00000021", "00000003")]
    entries.append(Entry("rtklib-walk", "rtklib-walk", _walk))
    entries.append(Entry("comma2k19", "comma2k19/segment", _car))
    have_ulog = importlib.util.find_spec("navsvc.io.ulog") is not None
    entries.append(Entry("px4-sitl", "px4-sitl/sample_px4_events.ulg",
                         _autopilot_log("px4-sitl", _open_ulog, ("EKF2",), "sensor_combined; EKF2 beside")
                         if have_ulog else None, "" if have_ulog else "no ULog reader yet"))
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
    events = [(s.time_us, 0, s) for s in ds.imu] + [(f.time_us, 1, f) for f in ds.gnss
                                                      if not any(a <= f.time_us < b for a, b in withheld_us)]
    events += [(s.time_us, 2, s) for s in ds.speed]
    events.sort(key=lambda e: (e[0], e[1]))
    next_hb = events[0][0]
    distance, last_speed_us = 0.0, None
    for t, kind, s in events:
        if t >= next_hb:
            msg = mav2.MAVLink_heartbeat_message(mav_type, mav2.MAV_AUTOPILOT_GENERIC, 0, 0, mav2.MAV_STATE_ACTIVE, 3)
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


def _overrides(ds: Dataset, extra: list[str]) -> list[str]:
    return [format_override(k, v) for k, v in ds.settings.items()] + list(extra)


def stream(ds: Dataset, withheld_us: list[tuple[int, int]], extra: list[str] = ()) -> Run:
    """Feed the dataset frame by frame to a Pipeline with the default settings, plus
    ``ds.settings`` (the vehicle's), plus ``extra`` (``--set`` overrides, last)."""
    from ..service import Pipeline, load_config

    cfg = load_config(None, _overrides(ds, extra))
    pipe = Pipeline(cfg)
    reports: list[FixReport] = []
    add_gnss = pipe.nav.add_gnss

    def recorded(f):  # every fix that reaches the filter, with its report
        rep = add_gnss(f)
        reports.append(rep)
        return rep

    pipe.nav.add_gnss = recorded
    t_out, lla, sig, mode = [], [], [], []
    aligned = None
    last = None
    t0 = time.perf_counter()
    for kind, _t, frame in frames(ds, withheld_us):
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
    wall = time.perf_counter() - t0
    return Run(np.array(t_out, np.int64), np.array(lla).reshape(-1, 3), np.array(sig).reshape(-1, 2),
               np.array(mode, bool), reports,
               pipe.nav.status().resets, aligned, pipe.rejections(), wall)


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
    nan = None
    row = {"dataset": ds.name, "vehicle": ds.vehicle,
           "outage_s": round(sum(b - a for a, b in windows_us) * 1e-6, 1) if windows_us else 0.0}
    sol = Track(run.time_us, run.lla) if len(run.time_us) else None
    h_rms = peer_rms = None
    n_ref = 0
    ends, inside, detail = [], [], []
    if sol is not None and run.aligned_us is not None:
        t, e = _errors_at_reference(sol, ds.reference)
        aided = (t >= run.aligned_us + int(SETTLE_S * 1e6))
        for a, b in windows_us:
            aided &= ~((t >= a) & (t < b))
        # a reference epoch is aided where the solution then (the last output at or before it)
        # had GPS: the output at the first fix after an outage is made before that fix is fused
        last = np.clip(np.searchsorted(run.time_us, t, side="right") - 1, 0, len(run.time_us) - 1)
        aided &= run.aided[last]
        h = np.hypot(e[:, 0], e[:, 1])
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
        if not windows_us and n_ref:
            scored = t[aided] if ds.peer is None else common
            fit = time_fit(sol, ds.reference, scored)
            row["time_fit"] = None if fit is None else {"shift_ms": fit[0], "h_rms_m": fit[1]}
            if ds.peer is not None:
                fit = time_fit(ds.peer, ds.reference, scored)
                row["peer_time_fit"] = None if fit is None else {"shift_ms": fit[0], "h_rms_m": fit[1]}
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
    row.update({
        "h_rms_aided_m": h_rms,
        "peer_h_rms_aided_m": peer_rms,
        "outage_end_median_m": float(np.median(ends)) if ends else nan,
        "outage_end_max_m": float(np.max(ends)) if ends else nan,
        "end_inside_3sigma_frac": float(np.mean(inside)) if inside else nan,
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
        "n_ref": n_ref,
        "reference": ds.reference_name,
        "peer": ds.peer_name,
        "settings": ", ".join([f"{k.removeprefix('filter.')}={v:g}" if isinstance(v, float)
                                else f"{k.removeprefix('filter.')}={v}"
                               for k, v in ds.settings.items()] + [f"--set {x}" for x in extra]) or "defaults",
        "aligned_s": None if run.aligned_us is None else round((run.aligned_us - ds.start_us) * 1e-6, 2),
        "windows_s": [[round((a - ds.start_us) * 1e-6, 1), round((b - ds.start_us) * 1e-6, 1)] for a, b in windows_us],
        "outage_ends": detail,
        "fix_outcomes": dict(Counter(r.outcome.name.lower() for r in run.reports)),
        "inputs_dropped": run.rejections,  # by the codec and the filter, by reason
        "wall_s": round(run.wall_s, 2),
    })
    if math.isinf(row["reacquire_max_s"] or 0.0):
        row["reacquire_max_s"] = None
        row["never_reacquired"] = True
    return row


def run_dataset(ds: Dataset, extra: list[str] = ()) -> list[dict]:
    """The dataset with all its GPS, then with the outages withheld: one row each."""
    rows = []
    for windows_s in ([], outage_windows(ds.duration_s)):
        w_us = [(ds.start_us + int(a * 1e6), ds.start_us + int(b * 1e6)) for a, b in windows_s]
        rows.append(score(ds, stream(ds, w_us, extra), w_us, extra))
    return rows


# -- targets -------------------------------------------------------------------------------

def targets(rows: list[dict]) -> list[tuple[str, bool | None, str]]:
    """(target, met, detail) for each of issue 12's targets that this bench measures."""
    out = []

    def check(name, vals, ok):
        vals = [(r["dataset"], r["outage_s"], v) for r, v in vals if v is not None]
        if not vals:
            out.append((name, None, "nothing measured"))
            return
        bad = [f"{d}/{o:g}s {v:.3g}" for d, o, v in vals if not ok(v)]
        out.append((name, not bad, "all rows" if not bad else "; ".join(bad)))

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

HEADERS = ["dataset", "outage s", "aided RMS m", "peer m", "end med m", "end max m", "in 3sig", "reacq s",
           "resets", "rej frac", "NIS/dof", "peer NIS", "n ref", "gap resets", "aligned s", "wall s"]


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
    entries = registry()
    if getattr(args, "quick", False):
        entries = [e for e in entries if e.name == QUICK]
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
        info[ds.name] = {"reference": ds.reference_name, "peer": ds.peer_name, "notes": ds.notes,
                         "reader_counts": ds.counts, "imu": len(ds.imu), "gnss": len(ds.gnss),
                         "duration_s": round(ds.duration_s, 1)}
        rows.extend(run_dataset(ds, extra))
    total = time.perf_counter() - t0
    table = [[r["dataset"], r["outage_s"], *(_na(r[k]) for k in KEYS[3:]), r["n_ref"], r["resets_after_time_jump"],
              _na(r["aligned_s"]), r["wall_s"]] for r in rows]
    print_table(HEADERS, table)
    for n in not_run:
        print(f"not run: {n}")
    print("settings: " + "; ".join(f"{r['dataset']}: {r['settings']}" for r in rows if r["outage_s"] == 0))
    print("targets (issue 12):")
    tg = targets(rows)
    for name, met, detail in tg:
        print(f"  {'MET    ' if met else 'NOT MET' if met is False else 'n/a    '} {name}: {detail}")
    print(f"{total:.1f} s")
    write_json(getattr(args, "json", None), {"data": str(data), "rows": rows, "not_run": not_run, "datasets": info,
                                             "targets": [{"target": n, "met": m, "detail": d} for n, m, d in tg],
                                             "wall_s": round(total, 1)})
    return 0


def _na(v):
    return "-" if v is None else v
