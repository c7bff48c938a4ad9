"""PX4 ULog logs (``.ulg``) as navsvc samples on one timeline, read with pyulog.

What becomes what (time is the topic's ``timestamp``, microseconds since the
autopilot booted, or on SITL's lockstep clock):

- ``sensor_combined`` -> :class:`ImuSample`: ``gyro_rad`` rad/s and
  ``accelerometer_m_s2`` m/s^2, body FRD, each the mean over its integration
  interval; where a log has no ``sensor_combined`` (or ``imu_source`` says so),
  ``vehicle_imu``'s ``delta_angle``/``delta_velocity`` over their ``dt``, one
  multi instance (``imu_instance``);
- ``vehicle_magnetometer`` (calibrated, body frame, gauss), else ``sensor_mag``
  (the driver's board frame, uncalibrated) -> the latest field on each IMU sample;
- ``vehicle_gps_position`` (the selected receiver), else ``sensor_gps`` ->
  :class:`GnssFix`; PX4 1.14 renamed ``lat``/``lon`` (1e-7 deg) and ``alt`` (mm)
  to ``latitude_deg``, ``longitude_deg``, ``altitude_msl_m``: both are read;
  ``eph``/``epv`` m and ``s_variance_m_s`` m/s are the receiver's 1-sigma accuracies;
- ``vehicle_local_position`` (EKF2's output about ``ref_lat``/``ref_lon``/``ref_alt``,
  with ``vehicle_attitude``) -> :class:`ReferenceSample` ``EKF2``, and
  ``vehicle_global_position`` -> ``GPOS``: the autopilot's solutions beside navsvc's,
  as ``XKF1`` and ``POS`` are for ArduPilot;
- SITL's ``vehicle_global_position_groundtruth`` (+ ``vehicle_local_position_groundtruth``
  velocities, ``vehicle_attitude_groundtruth``) -> :class:`TruthSample`.

The parameters tell the GPS latency (``EKF2_GPS_DELAY`` ms), the antenna
position (``EKF2_GPS_POS_*`` less ``EKF2_IMU_POS_*``, body FRD) and the
declination EKF2 used (``EKF2_MAG_DECL`` deg): :meth:`UlogLog.filter_settings`.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import param
from ..errors import InputError
from ..types import GnssFix, ImuSample, ReferenceSample, TruthSample
from .dataflash import ImportReport
from . import vehicleparams
from .codec import vehicle_kind
from .tables import TableImporter, plausible_times

ULOG_MAGIC = b"ULog\x01\x12\x35"
IMU_TOPICS = ("sensor_combined", "vehicle_imu")
GPS_TOPICS = ("vehicle_gps_position", "sensor_gps")
MAG_TOPICS = ("vehicle_magnetometer", "sensor_mag")
EKF_TOPICS = ("vehicle_local_position", "vehicle_global_position", "vehicle_attitude")
TRUTH_TOPICS = ("vehicle_global_position_groundtruth", "vehicle_local_position_groundtruth",
                "vehicle_attitude_groundtruth")
USED_TOPICS = (*IMU_TOPICS, *GPS_TOPICS, *MAG_TOPICS, *EKF_TOPICS, *TRUTH_TOPICS)
# PX4's own spherical Earth for its local-position map projection (geo.h CONSTANTS_RADIUS_OF_EARTH)
_PX4_EARTH_RADIUS_M = 6371000.0
_RANK = {ImuSample: 0, GnssFix: 1, TruthSample: 2}  # order of samples at the same time_us


@dataclass(frozen=True, slots=True)
class UlogConfig:
    """Which topics and instances of a ULog to use."""

    imu_source: str = param("auto", choices=("auto", "sensor_combined", "vehicle_imu"),
                            doc="IMU topic; auto: sensor_combined, else vehicle_imu")
    imu_instance: int = param(-1, lo=-1, hi=15, doc="vehicle_imu instance; -1: the lowest the log has")
    gps_instance: int = param(-1, lo=-1, hi=15, doc="GPS topic instance; -1: the lowest the log has")
    mag_instance: int = param(-1, lo=-1, hi=15, doc="magnetometer instance; -1: the lowest the log has")
    mag_max_age_us: int = param(150_000, unit="us", lo=0, hi=2_000_000,
                                doc="an IMU sample carries the latest magnetometer record at most this old")


class UlogLog:
    """An imported ULog: typed samples, references, parameters and the import report.

    The same interface as :class:`navsvc.io.dataflash.DataflashLog`, so replay,
    convert and compare treat both alike. Build it with :func:`open_ulog`.
    """

    def __init__(self, samples: list, references: list[ReferenceSample], report: ImportReport,
                 params: dict[str, float], ulog, vehicle: str | None = None):
        self.vehicle = vehicle  # filter.vehicle of vehicle_status.system_type, None if unknown
        self._samples = samples
        self._references = references
        self.report = report
        self.params = params  # the autopilot's parameters, last value of each
        self.ulog = ulog  # pyulog's ULog, for every topic (convert)

    @property
    def imu_rate_hz(self) -> float | None:
        t = [s.time_us for s in self._samples if isinstance(s, ImuSample)]
        if len(t) < 2:
            return None
        return 1e6 / float(np.median(np.diff(t)))

    def filter_settings(self) -> dict[str, object]:
        """Filter configuration the log itself tells (``--set`` keys of the filter section):
        its parameters (``EKF2_GPS_DELAY``, ``EKF2_GPS_POS_*``, ``EKF2_MAG_DECL``...) and IMU
        rate through the table a live vehicle's and a DataFlash log's go through
        (:func:`navsvc.io.vehicleparams.filter_settings`), and the kind of vehicle
        ``vehicle_status`` says it is."""
        return vehicleparams.filter_settings(self.params, self.imu_rate_hz, self.vehicle)

    def samples(self, lanes: bool = False) -> Iterator[ImuSample | GnssFix | TruthSample]:
        """IMU, GNSS and truth samples in time order (IMU first at equal times). The chosen IMU
        instance's alone, with or without ``lanes`` (the ULog's other instances are not read yet)."""
        return iter(self._samples)

    def references(self, source: str | None = None) -> list[ReferenceSample]:
        """The log's reference solutions in time order, all or those of one ``source``."""
        return [r for r in self._references if source is None or r.source == source]


def is_ulog(path: str | Path) -> bool:
    try:
        with open(path, "rb") as f:
            return f.read(len(ULOG_MAGIC)) == ULOG_MAGIC
    except OSError:
        return False


def open_ulog(path: str | Path, config: UlogConfig | None = None) -> UlogLog:
    """Import a PX4 ULog.

    Raises
    ------
    InputError
        pyulog is missing, the file is not a ULog, or it has neither IMU nor GPS topics.
    """
    cfg = config or UlogConfig()
    path = Path(path)
    try:
        with path.open("rb") as f:
            head = f.read(len(ULOG_MAGIC))
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if head != ULOG_MAGIC:
        raise InputError(f"{path}: not a PX4 ULog (it does not start with the ULog header)")
    try:
        with open(os.devnull, "w") as null, contextlib.redirect_stdout(null):
            # pyulog prints a line where it meets damage: the import report says so instead
            ulog = _reader()(str(path))
    except Exception as exc:  # pyulog raises bare Exceptions and struct errors on damage
        raise InputError(f"{path}: not a readable ULog ({type(exc).__name__}: {exc})") from None
    with np.errstate(all="ignore"):  # damaged values (NaN cast to int...) are checked and counted, not warned
        return _Importer(path, ulog, cfg).run()


def _reader():
    """pyulog's ULog, made safe against a message that declares more than the file has left.

    pyulog (1.3) takes a message in the definitions section larger than 10 kB for damage and
    seeks back to one byte past its header; where the file ended inside it, fewer bytes were
    read than it seeks back, so it reads the same messages again, for ever. Such a message
    is the end of the file instead.
    """
    try:
        from pyulog import ULog
    except ImportError:
        raise InputError("reading ULog needs pyulog: pip install pyulog") from None

    class SafeULog(ULog):
        def _check_packet_corruption(self, header):
            corrupt = super()._check_packet_corruption(header)
            f = self._file_handle
            if corrupt and f.tell() >= os.fstat(f.fileno()).st_size:
                return False  # nothing to seek back to: the next read ends the section
            return corrupt

    return SafeULog


class _Importer(TableImporter):
    def __init__(self, path: Path, ulog, cfg: UlogConfig):
        super().__init__()
        self.path, self.ulog, self.cfg = path, ulog, cfg
        self.topics: dict[str, dict[int, dict]] = {}
        center = log_center_us(ulog)
        for d in ulog.data_list:
            rows = len(d.data.get("timestamp", ()))
            if rows == 0 or any(len(v) != rows for v in d.data.values()):
                # pyulog leaves out topics with no records; a damaged file can still give one
                self.notes.append(f"{d.name} {d.multi_id}: no whole records: not used")
                continue
            data = self.keep(d.name, d.data, plausible_times(d.data["timestamp"], center),
                             "with a time far from the log's (damage)")
            if len(data["timestamp"]):
                self.topics.setdefault(d.name, {})[d.multi_id] = data

    def run(self) -> UlogLog:
        imu_topic = self.imu_topic()
        gps_topic = next((t for t in GPS_TOPICS if t in self.topics), None)
        if imu_topic is None and gps_topic is None:
            damaged = " (the file is damaged: these may be what could not be read)" if getattr(
                self.ulog, "file_corruption", False) else ""
            raise InputError(f"{self.path}: no {'/'.join(IMU_TOPICS)} or {'/'.join(GPS_TOPICS)} topic{damaged}: "
                             "not a vehicle log navsvc can use")
        samples: list = []
        if imu_topic is None:
            self.notes.append("no sensor_combined or vehicle_imu: no inertial samples")
        else:
            samples += self.imu(imu_topic)
        if gps_topic is None:
            self.notes.append("no vehicle_gps_position or sensor_gps: no GNSS fixes")
        else:
            samples += self.gnss(gps_topic)
        samples += self.truth()
        samples.sort(key=lambda s: (s.time_us, _RANK[type(s)]))
        refs = self.ekf2() + self.gpos()
        refs.sort(key=lambda r: r.time_us)
        params = self.params()
        # every topic neither read (used, or chosen among instances) nor dropped: an alternative
        # not taken (sensor_gps beside vehicle_gps_position) counts here as well
        skipped = {n: sum(len(d["timestamp"]) for d in inst.values())
                   for n, inst in sorted(self.topics.items()) if n not in self.used and n not in self.instances}
        missing = tuple(g for g in (IMU_TOPICS, GPS_TOPICS, MAG_TOPICS, EKF_TOPICS[:1], TRUTH_TOPICS[:1])
                        if not any(t in self.topics for t in g))
        missing = tuple("/".join(g) for g in missing)
        if self.ulog.dropouts:
            lost = sum(d.duration for d in self.ulog.dropouts)
            self.notes.append(f"the logger dropped data {len(self.ulog.dropouts)} times ({lost} ms in all)")
        if getattr(self.ulog, "file_corruption", False):
            self.notes.append("the file is damaged: pyulog skipped what it could not read")
        origin = self.origin()
        report = ImportReport(
            path=str(self.path), start_us=samples[0].time_us if samples else None,
            end_us=samples[-1].time_us if samples else None, used=self.used, dropped=self.dropped,
            skipped=skipped, missing=missing, instances=self.instances, chosen=self.chosen, origin=origin,
            gps_epoch_us=None, truncated_bytes=0, garbage_bytes=0, notes=tuple(self.notes))
        return UlogLog(samples, refs, report, params, self.ulog, self.vehicle())

    def params(self) -> dict[str, float]:
        """The parameters, last value of each; one that is not a finite number (a damaged
        file's) is left out and counted."""
        out: dict[str, float] = {}
        bad = 0
        for name, value in [*self.ulog.initial_parameters.items(),
                            *((n, v) for _t, n, v in self.ulog.changed_parameters)]:
            try:
                v = float(value)
            except (TypeError, ValueError):
                v = math.nan
            if math.isfinite(v):
                out[name] = v
            else:
                bad += 1
        if bad:
            self.notes.append(f"{bad} parameter values are not numbers (damage): not used")
        return out

    def vehicle(self) -> str | None:
        st = self.topics.get("vehicle_status", {}).get(0)
        if st is None or "system_type" not in st or not len(st["system_type"]):
            return None
        return vehicle_kind(int(st["system_type"][-1]))  # a MAV_TYPE, as a HEARTBEAT's

    # -- helpers ------------------------------------------------------------------------------

    def select(self, topic: str, wanted: int) -> dict | None:
        inst = self.topics.get(topic)
        if not inst:
            return None
        i = self.choose(topic, tuple(sorted(inst)), wanted)
        if i is None:
            return None
        for other, d in inst.items():
            if other != i:
                self.drop(f"{topic} of other instances", len(d["timestamp"]))
        return dict(inst[i])

    def need(self, topic: str, d: dict, fields: tuple) -> bool:
        lacking = [f for f in fields if f not in d]
        if lacking:
            self.notes.append(f"{topic}: no field {', '.join(lacking)} (a PX4 version navsvc does not know): "
                              "not used")
            self.drop(f"{topic} without {lacking[0]}", len(d["timestamp"]))
        return not lacking

    def increasing(self, topic: str, d: dict, key: str = "time_us") -> dict:
        """``d`` in time order, rows repeating an earlier time dropped (and counted)."""
        t = d[key]
        order = np.argsort(t, kind="stable")
        if np.any(order != np.arange(len(t))):
            self.notes.append(f"{topic}: records out of time order: sorted")
            d = {k: v[order] for k, v in d.items()}
        return self.one_per_time(topic, d, key)

    @staticmethod
    def sample_time(d: dict) -> np.ndarray:
        """``timestamp_sample`` where it is set (some topics leave it 0), else ``timestamp``."""
        t = d["timestamp"].astype(np.int64)
        if "timestamp_sample" in d:
            ts = d["timestamp_sample"].astype(np.int64)
            t = np.where(ts > 0, ts, t)
        return t

    # -- topics --------------------------------------------------------------------------------

    def imu_topic(self) -> str | None:
        want = self.cfg.imu_source
        if want != "auto":
            if want not in self.topics:
                self.notes.append(f"imu_source {want}: the log has no such topic")
                return None
            return want
        return next((t for t in IMU_TOPICS if t in self.topics), None)

    def imu(self, topic: str) -> list[ImuSample]:
        if topic == "sensor_combined":
            d = self.select(topic, -1)
            if d is None or not self.need(topic, d, ("gyro_rad[0]", "accelerometer_m_s2[0]")):
                return []
            d["time_us"] = d["timestamp"].astype(np.int64)
            gyro = np.stack([d[f"gyro_rad[{i}]"] for i in range(3)], axis=1).astype(float)
            accel = np.stack([d[f"accelerometer_m_s2[{i}]"] for i in range(3)], axis=1).astype(float)
            sensor = 0
        else:
            d = self.select(topic, self.cfg.imu_instance)
            if d is None or not self.need(topic, d, ("delta_angle[0]", "delta_velocity[0]", "delta_angle_dt",
                                                     "delta_velocity_dt")):
                return []
            d["time_us"] = self.sample_time(d)
            d = self.keep(topic, d, (d["delta_angle_dt"] > 0) & (d["delta_velocity_dt"] > 0), "with a zero dt")
            gyro = np.stack([d[f"delta_angle[{i}]"] for i in range(3)], axis=1) / (d["delta_angle_dt"][:, None] * 1e-6)
            accel = np.stack([d[f"delta_velocity[{i}]"] for i in range(3)], axis=1) / (
                d["delta_velocity_dt"][:, None] * 1e-6)
            sensor = self.chosen[topic]
        d["gyro"], d["accel"] = gyro, accel
        d = self.keep(topic, d, np.isfinite(gyro).all(axis=1) & np.isfinite(accel).all(axis=1), "not finite")
        d = self.increasing(topic, d)
        mag = self.mag_at(d["time_us"])
        self.used[topic] = len(d["time_us"])
        return [ImuSample(t, tuple(g), tuple(a), mag_b=None if not math.isfinite(m[0]) else tuple(m),
                          sensor_id=sensor)
                for t, g, a, m in zip(d["time_us"].tolist(), d["gyro"].tolist(), d["accel"].tolist(), mag.tolist())]

    def mag_at(self, times: np.ndarray) -> np.ndarray:
        """The field (gauss, FRD) of the latest magnetometer record at each IMU time; NaN where none is fresh."""
        out = np.full((len(times), 3), np.nan)
        topic = next((t for t in MAG_TOPICS if t in self.topics), None)
        if topic is None:
            self.notes.append("no vehicle_magnetometer or sensor_mag: IMU samples carry no magnetic field")
            return out
        d = self.select(topic, self.cfg.mag_instance)
        cols = ("magnetometer_ga[0]", "magnetometer_ga[1]", "magnetometer_ga[2]") if topic == "vehicle_magnetometer" \
            else ("x", "y", "z")
        if d is None or not self.need(topic, d, cols):
            return out
        if topic == "sensor_mag":
            self.notes.append("magnetometer from sensor_mag: the driver's field, not calibrated")
        d["time_us"] = self.sample_time(d)
        d["field"] = np.stack([d[c] for c in cols], axis=1).astype(float)
        d = self.keep(topic, d, np.isfinite(d["field"]).all(axis=1), "not finite")
        d = self.increasing(topic, d)
        if not len(d["time_us"]):
            return out
        j = np.searchsorted(d["time_us"], times, side="right") - 1
        fresh = (j >= 0) & (times - d["time_us"][np.maximum(j, 0)] <= self.cfg.mag_max_age_us)
        out[fresh] = d["field"][j[fresh]]
        self.used[topic] = len(d["time_us"])
        return out

    def gnss(self, topic: str) -> list[GnssFix]:
        d = self.select(topic, self.cfg.gps_instance)
        if d is None:
            return []
        if "latitude_deg" in d:
            lat, lon = d["latitude_deg"].astype(float), d["longitude_deg"].astype(float)
        elif "lat" in d and "lon" in d:
            lat, lon = d["lat"] * 1e-7, d["lon"] * 1e-7
        else:
            self.need(topic, d, ("latitude_deg",))
            return []
        if "altitude_msl_m" in d:
            alt = d["altitude_msl_m"].astype(float)
        elif "alt" in d:
            alt = d["alt"] * 1e-3
        else:
            self.need(topic, d, ("altitude_msl_m",))
            return []
        if not self.need(topic, d, ("fix_type",)):
            return []
        d["time_us"] = d["timestamp"].astype(np.int64)
        d["lat_rad"], d["lon_rad"], d["alt_m"] = np.radians(lat), np.radians(lon), alt
        n = len(lat)
        nan = np.full(n, np.nan)
        for key, col in (("vn", "vel_n_m_s"), ("ve", "vel_e_m_s"), ("vd", "vel_d_m_s"), ("h_acc", "eph"),
                         ("v_acc", "epv"), ("s_acc", "s_variance_m_s"), ("yaw", "heading")):
            d[key] = d[col].astype(float) if col in d else nan
        d["vel_ok"] = d["vel_ned_valid"].astype(bool) if "vel_ned_valid" in d else np.isfinite(d["vn"])
        d["sats"] = d["satellites_used"].astype(int) if "satellites_used" in d else np.full(n, -1)
        d = self.keep(topic, d, np.isfinite(d["lat_rad"]) & np.isfinite(d["lon_rad"]) & np.isfinite(d["alt_m"]),
                      "not finite")
        d = self.increasing(topic, d)
        self.used[topic] = len(d["time_us"])
        sensor = self.chosen.get(topic, 0)
        out = []
        for i in range(len(d["time_us"])):
            vel_ok = bool(d["vel_ok"][i]) and math.isfinite(d["vn"][i]) and math.isfinite(d["ve"][i])
            yaw = float(d["yaw"][i])
            out.append(GnssFix(
                time_us=int(d["time_us"][i]), fix_type=int(d["fix_type"][i]),
                lat_rad=float(d["lat_rad"][i]), lon_rad=float(d["lon_rad"][i]), alt_m=float(d["alt_m"][i]),
                vel_ne=(float(d["vn"][i]), float(d["ve"][i])) if vel_ok else None,
                vel_d=float(d["vd"][i]) if vel_ok and math.isfinite(d["vd"][i]) else None,
                h_acc_m=_opt(d["h_acc"][i]), v_acc_m=_opt(d["v_acc"][i]), vel_acc_m_s=_opt(d["s_acc"][i]),
                satellites=int(d["sats"][i]) if d["sats"][i] >= 0 else None,
                yaw_rad=yaw if math.isfinite(yaw) else None, sensor_id=sensor))
        return out

    def origin(self) -> tuple | None:
        lp = self.topics.get("vehicle_local_position", {}).get(0)
        if lp is None or "ref_lat" not in lp:
            return None
        ok = lp["xy_global"].astype(bool) if "xy_global" in lp else np.ones(len(lp["timestamp"]), bool)
        if not ok.any():
            return None
        return (math.radians(float(lp["ref_lat"][ok][-1])), math.radians(float(lp["ref_lon"][ok][-1])),
                float(lp["ref_alt"][ok][-1]))

    def attitude_at(self, topic: str, times: np.ndarray) -> list | None:
        """The quaternion (w, x, y, z) of ``topic`` nearest each time (within 50 ms), or None."""
        att = self.topics.get(topic, {}).get(0)
        if att is None or "q[0]" not in att:
            return None
        ta = self.sample_time(att)
        q = np.stack([att[f"q[{i}]"] for i in range(4)], axis=1).astype(float)
        order = np.argsort(ta, kind="stable")
        ta, q = ta[order], q[order]
        j = _nearest(ta, times)
        near = np.abs(ta[j] - times) <= 50_000
        q = q[j] / np.linalg.norm(q[j], axis=1, keepdims=True)
        q = np.where(q[:, :1] < 0.0, -q, q)
        self.used[topic] = len(ta)
        return [tuple(v) if ok and np.isfinite(v).all() else None for v, ok in zip(q.tolist(), near)]

    def ekf2(self) -> list[ReferenceSample]:
        topic = "vehicle_local_position"
        d = self.select(topic, 0)
        if d is None:
            self.notes.append("no vehicle_local_position: no EKF2 solution to compare with")
            return []
        if not self.need(topic, d, ("x", "y", "z", "ref_lat", "ref_lon", "ref_alt")):
            return []
        d["time_us"] = self.sample_time(d)
        ok = np.ones(len(d["time_us"]), bool)
        for flag in ("xy_global", "z_global", "xy_valid", "z_valid"):
            if flag in d:
                ok &= d[flag].astype(bool)
        d = self.keep(topic, d, ok, "without a global reference or not valid")
        d = self.increasing(topic, d)
        if not len(d["time_us"]):
            self.notes.append("vehicle_local_position: EKF2 never had a valid global position "
                              "(xy_global/z_global, xy_valid/z_valid)" + self.ekf2_gps_use()
                              + ": no EKF2 solution to compare with")
            return []
        lat, lon = px4_reproject(d["ref_lat"], d["ref_lon"], d["x"], d["y"])
        alt = d["ref_alt"].astype(float) - d["z"]
        if len(np.unique(d["ref_lat"])) > 1 or len(np.unique(d["ref_lon"])) > 1:
            self.notes.append("EKF2's origin (ref_lat/ref_lon) moves during the log: each record uses its own")
        vel = np.stack([d["vx"], d["vy"], d["vz"]], axis=1).astype(float).tolist() if "vx" in d else None
        quat = self.attitude_at("vehicle_attitude", d["time_us"])
        out = [ReferenceSample(t, "EKF2", la, lo, al, tuple(vel[i]) if vel else None, quat[i] if quat else None)
               for i, (t, la, lo, al) in enumerate(zip(d["time_us"].tolist(), lat.tolist(), lon.tolist(),
                                                       alt.tolist()))]
        self.used[topic] = len(out)
        return out

    def ekf2_gps_use(self) -> str:
        """Why EKF2 had no global position, as its ``estimator_status`` says (``""`` where it says
        nothing): whether it ever fused GPS (``control_mode_flags`` bit 2, CS_GPS) and which of
        its GPS quality checks failed (``gps_check_fail_flags``)."""
        st = self.topics.get("estimator_status", {}).get(0)
        if not st or "control_mode_flags" not in st or not len(st["control_mode_flags"]):
            return ""
        if np.any(st["control_mode_flags"].astype(np.uint64) & np.uint64(1 << _CS_GPS)):
            return "; estimator_status: EKF2 fused GPS at times"
        said = "; estimator_status: EKF2 never fused GPS"
        if "gps_check_fail_flags" in st:
            failed = int(np.bitwise_or.reduce(st["gps_check_fail_flags"].astype(np.uint64)))
            names = [name for bit, name in enumerate(_GPS_CHECKS) if failed & (1 << bit)]
            if names:
                said += " (its GPS checks failed: " + ", ".join(names) + ")"
        return said

    def gpos(self) -> list[ReferenceSample]:
        topic = "vehicle_global_position"
        d = self.select(topic, 0)
        if d is None or not self.need(topic, d, ("lat", "lon", "alt")):
            return []
        d["time_us"] = self.sample_time(d)
        d = self.keep(topic, d, np.isfinite(d["lat"]) & np.isfinite(d["lon"]) & np.isfinite(d["alt"]), "not finite")
        d = self.increasing(topic, d)
        out = [ReferenceSample(t, "GPOS", math.radians(la), math.radians(lo), float(al), None)
               for t, la, lo, al in zip(d["time_us"].tolist(), d["lat"].tolist(), d["lon"].tolist(),
                                        d["alt"].tolist())]
        self.used[topic] = len(out)
        return out

    def truth(self) -> list[TruthSample]:
        topic = "vehicle_global_position_groundtruth"
        d = self.select(topic, 0)
        if d is None:
            return []
        if not self.need(topic, d, ("lat", "lon", "alt")):
            return []
        d["time_us"] = self.sample_time(d)
        d = self.keep(topic, d, np.isfinite(d["lat"]) & np.isfinite(d["lon"]) & np.isfinite(d["alt"]), "not finite")
        d = self.increasing(topic, d)
        t = d["time_us"]
        lpg = self.topics.get("vehicle_local_position_groundtruth", {}).get(0)
        if lpg is not None and all(c in lpg for c in ("vx", "vy", "vz")) and len(lpg["timestamp"]) > 1:
            tl = self.sample_time(lpg)
            order = np.argsort(tl, kind="stable")
            vel = np.stack([np.interp(t, tl[order], lpg[c][order].astype(float)) for c in ("vx", "vy", "vz")], axis=1)
            self.used["vehicle_local_position_groundtruth"] = len(tl)
        else:
            vel = np.full((len(t), 3), np.nan)
            self.notes.append("no vehicle_local_position_groundtruth: truth velocity unknown")
        quat = self.attitude_at("vehicle_attitude_groundtruth", t)
        if quat is None:
            self.notes.append("no vehicle_attitude_groundtruth: truth attitude unknown")
        nanq = (math.nan,) * 4
        self.used[topic] = len(t)
        return [TruthSample(ts, math.radians(la), math.radians(lo), float(al), tuple(v),
                            (quat[i] or nanq) if quat else nanq)
                for i, (ts, la, lo, al, v) in enumerate(zip(t.tolist(), d["lat"].tolist(), d["lon"].tolist(),
                                                            d["alt"].tolist(), vel.tolist()))]


_CS_GPS = 2  # estimator_status.control_mode_flags: GPS fused
# estimator_status.gps_check_fail_flags, by bit (PX4's GPS_CHECK_FAIL_*)
_GPS_CHECKS = ("fix type", "satellite count", "PDOP", "horizontal error", "vertical error", "speed error",
               "horizontal drift", "vertical drift", "horizontal speed", "vertical speed")


def px4_reproject(ref_lat_deg, ref_lon_deg, x_m, y_m) -> tuple[np.ndarray, np.ndarray]:
    """Latitude and longitude (rad) of local ``x`` north, ``y`` east about a reference, as PX4 computes them.

    PX4's ``MapProjection::reproject``: an azimuthal equidistant projection on
    a sphere of radius 6371 km. EKF2's local positions are defined by it, so
    they map back onto the latitude and longitude it fused only this way.
    """
    lat0, lon0 = np.radians(np.asarray(ref_lat_deg, float)), np.radians(np.asarray(ref_lon_deg, float))
    x_rad = np.asarray(x_m, float) / _PX4_EARTH_RADIUS_M
    y_rad = np.asarray(y_m, float) / _PX4_EARTH_RADIUS_M
    c = np.hypot(x_rad, y_rad)
    sin_c, cos_c = np.sin(c), np.cos(c)
    with np.errstate(invalid="ignore", divide="ignore"):
        lat = np.where(c > 0, np.arcsin(cos_c * np.sin(lat0) + x_rad * sin_c * np.cos(lat0) / np.where(c > 0, c, 1)),
                       lat0)
        lon = np.where(c > 0, lon0 + np.arctan2(y_rad * sin_c, c * np.cos(lat0) * cos_c - x_rad * np.sin(lat0) * sin_c),
                       lon0)
    return lat, lon


def log_center_us(ulog) -> int:
    """The middle of a ULog's time: the median of its topics' median timestamps (one flipped
    bit moves a record, not a median)."""
    med = [np.median(t[t > 0]) for t in (d.data.get("timestamp", np.zeros(0)) for d in ulog.data_list)
           if (t > 0).any()]
    return int(np.median(med)) if med else 0


def _nearest(times: np.ndarray, t: np.ndarray) -> np.ndarray:
    hi = np.clip(np.searchsorted(times, t), 0, len(times) - 1)
    lo = np.maximum(hi - 1, 0)
    return np.where(np.abs(times[lo] - t) <= np.abs(times[hi] - t), lo, hi)


def _opt(v: float) -> float | None:
    return float(v) if math.isfinite(v) and v > 0 else None


# -- every topic, for Foxglove --------------------------------------------------------------------

_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?$")


def topic_messages(data, center_us: int | None = None) -> Iterator[tuple[int, dict]]:
    """One pyulog topic instance as ``(time_us, message)``, its flattened fields nested again.

    pyulog names array and struct members ``gyro_rad[0]``, ``esc[1].esc_rpm``;
    Foxglove's plots address ``gyro_rad[0]`` and ``esc[1].esc_rpm`` of nested
    JSON. Padding fields are left out; NaN becomes null when logged. With
    ``center_us`` (:func:`log_center_us`), records at implausible times are left out.
    """
    keep = None if center_us is None else plausible_times(data.data["timestamp"], center_us)
    plan = []
    for name in data.data:
        if name == "timestamp" or "_padding" in name:
            continue
        parts = []
        for p in name.split("."):
            m = _PART.match(p)
            if m is None:
                parts = None
                break
            parts.append((m.group(1), None if m.group(2) is None else int(m.group(2))))
        if parts:
            plan.append((parts, data.data[name].tolist()))
    times = data.data["timestamp"].astype(np.int64).tolist()
    for i, t in enumerate(times):
        if keep is not None and not keep[i]:
            continue
        msg: dict = {"timestamp": t}
        for parts, col in plan:
            node = msg
            for k, (key, idx) in enumerate(parts):
                last = k == len(parts) - 1
                if idx is None:
                    if last:
                        node[key] = col[i]
                    else:
                        node = node.setdefault(key, {})
                else:
                    arr = node.setdefault(key, [])
                    while len(arr) <= idx:
                        arr.append(None if last else {})
                    if last:
                        arr[idx] = col[i]
                    else:
                        node = arr[idx]
        yield t, msg


# syslog levels of PX4's logged text (0 emergency .. 7 debug) as foxglove.Log levels (1 debug .. 5 fatal)
_LOG_LEVEL = {0: 5, 1: 5, 2: 5, 3: 4, 4: 3, 5: 2, 6: 2, 7: 1}


def every_topic(ulog) -> Iterator[tuple[int, str, str, dict]]:
    """Every record of every topic, and the logged text, in time order.

    Yields ``(time_us, topic, schema_name, message)``: ``/px4/<topic>`` (a
    multi instance above 0 as ``/px4/<topic>/<instance>``) with schema
    ``px4.<topic>``, and PX4's text lines as ``foxglove.Log`` on ``/px4/log``.
    Records at implausible times (:func:`plausible_times`) are left out.
    """
    import heapq
    center = log_center_us(ulog)

    def tagged(d):
        topic = f"/px4/{d.name}" + (f"/{d.multi_id}" if d.multi_id else "")
        rows = len(d.data.get("timestamp", ()))
        if rows == 0 or any(len(v) != rows for v in d.data.values()):
            return
        for t, m in topic_messages(d, center):
            yield t, topic, f"px4.{d.name}", m

    def text():
        for m in ulog.logged_messages:
            if not plausible_times(np.array([int(m.timestamp)]), center)[0]:
                continue
            level = int(m.log_level)
            level = level - ord("0") if level >= ord("0") else level  # stored as the ASCII digit
            sec, us = divmod(int(m.timestamp), 1_000_000)
            yield int(m.timestamp), "/px4/log", "foxglove.Log", {
                "timestamp": {"sec": sec, "nsec": us * 1000}, "level": _LOG_LEVEL.get(level & 7, 0),
                "message": m.message, "name": "px4", "file": "", "line": 0}

    yield from heapq.merge(*(tagged(d) for d in ulog.data_list), text(), key=lambda x: x[0])
