"""The emitter: a scenario and a seed become typed samples and MAVLink 2 frames.

Everything is generated up front (vectorised) on first use; :meth:`Emitter.samples`
and :meth:`Emitter.frames` then walk the same wire values in time order, so
the samples are exactly what a perfect decoder of the frames yields.

Timeline: ``time_us`` is simulated time since boot. The run (the trajectory's
t = 0, where the paper's INS starts) begins at ``START_US`` = 1 ms after boot:
not at 0, because MAVLink reads a zero timestamp as "none", and no later, so
that ``time_us / 1e6`` reads as seconds of the run to within a millisecond.
Every schedule of a scenario (outages, glitches...) is in seconds of the run;
``outage_windows`` / ``glitch_windows`` give them exactly, in ``time_us``.

- IMU samples from the run's start every 1/rate to its duration inclusive;
- HEARTBEAT and SYSTEM_TIME at the start and every second after;
- GNSS fixes as :mod:`sitl.gnss` says (the first valid 1/rate into the run);
- truth (SIM_STATE, or HIL_STATE_QUATERNION by ``truth.message``; TruthSample)
  at the IMU rate, or at ``truth.rate_hz``, on IMU epochs, right after the
  IMU message.

At equal times the order is HEARTBEAT, SYSTEM_TIME, IMU, GPS_RAW_INT, truth.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from functools import cached_property

import numpy as np

from navsvc.errors import ConfigError
from navsvc.types import GnssFix, ImuSample, TruthSample

from . import gnss as gnss_model
from . import imu as imu_model
from . import trajectory, wire
from .scenario import Scenario, load_scenario

START_US = 1_000  # the run starts 1 ms after boot (a zero MAVLink timestamp means "none")
UNIX_EPOCH_AT_BOOT_US = 1_767_225_600_000_000  # 2026-01-01T00:00:00Z: SYSTEM_TIME's wall clock at boot

_HB, _SYSTIME, _IMU, _GPS, _TRUTH = range(5)  # also the order of messages at equal times
_MAV_TYPE = {"paper": 1, "survey": 1, "multirotor": 2, "drive": 10}  # FIXED_WING, QUADROTOR, GROUND_ROVER


class Emitter:
    """A synthetic vehicle: truth, IMU and GNSS of ``scenario`` drawn from ``seed``.

    Parameters
    ----------
    scenario : Scenario or str
        A loaded scenario, or a name / file for :func:`sitl.scenario.load_scenario`.
    seed : int
        Fixes every random draw: the same seed gives the same samples and bytes.
    imu_msg : {"raw", "highres", "scaled"}, optional
        IMU message (default: the scenario's ``imu.message``).
    sysid, compid : int
        MAVLink system and component ids of the frames.
    """

    def __init__(self, scenario: Scenario | str, seed: int = 1, imu_msg: str | None = None,
                 sysid: int = 1, compid: int = 1):
        self.scenario = load_scenario(scenario) if isinstance(scenario, str) else scenario
        self.seed = int(seed)
        self.imu_msg = imu_msg or self.scenario.imu.message
        if self.imu_msg not in imu_model.MESSAGES:
            raise ConfigError(f"imu message {self.imu_msg!r}: must be one of {', '.join(imu_model.MESSAGES)}")
        if self.imu_msg == "scaled" and round(1e6 / self.scenario.imu.rate_hz) % 1000:
            raise ConfigError(f"{self.scenario.source or 'scenario'}: imu.rate_hz = {self.scenario.imu.rate_hz!r}: "
                              f"SCALED_IMU carries whole milliseconds, so the period must be one")
        if self.seed < 0:
            raise ConfigError(f"seed = {seed!r}: must be a whole number >= 0")
        for name, v in (("sysid", sysid), ("compid", compid)):
            if not 1 <= int(v) <= 255:
                raise ConfigError(f"{name} = {v!r}: out of range [1, 255]")
        self.sysid, self.compid = int(sysid), int(compid)
        sc = self.scenario
        self.outage_windows: list[tuple[int, int]] = gnss_model.outage_windows(sc.gnss, sc.duration_s, START_US)
        self.glitch_windows: list[tuple[int, int]] = gnss_model.glitch_windows(sc.gnss, START_US)

    # ------------------------------------------------------------------ the model
    def _rng(self, stream: int) -> np.random.Generator:
        # one independent stream per sensor: changing the GNSS leaves the IMU noise alone
        return np.random.default_rng(np.random.SeedSequence([self.seed, stream]))

    @cached_property
    def truth(self) -> trajectory.Truth:
        """Full-precision truth at the IMU rate."""
        return trajectory.generate(self.scenario.trajectory, self.scenario.imu.rate_hz, START_US)

    @cached_property
    def imu(self) -> imu_model.ImuData:
        """The IMU model's output (SI, before wire quantisation) and its drawn errors."""
        return imu_model.simulate_truth(self.scenario.imu, self.truth, self._rng(1))

    @cached_property
    def gnss(self) -> gnss_model.GnssData:
        """The receiver's output (SI, before wire quantisation)."""
        return gnss_model.simulate(self.scenario.gnss, self.truth, self.scenario.duration_s, self._rng(2))

    def initial_truth(self) -> TruthSample:
        """The true state at the run's start (``START_US``), full precision: where the paper's INS starts."""
        return self.truth_sample(0)

    def truth_sample(self, i: int) -> TruthSample:
        """Full-precision truth at IMU epoch ``i``."""
        t = self.truth
        return TruthSample(int(t.time_us[i]), float(t.lat[i]), float(t.lon[i]), float(t.alt[i]),
                           tuple(map(float, t.vel_n[i])), tuple(map(float, t.quat_nb[i])))

    def true_biases(self, every_us: int = 1_000_000) -> list[tuple[int, tuple, tuple]]:
        """(time_us, gyro bias rad/s, accel bias m/s^2) of the IMU model, every ``every_us`` from the start."""
        t = self.truth.time_us
        step = max(1, every_us // int(t[1] - t[0])) if len(t) > 1 else 1
        err = self.imu.errors
        return [(int(t[i]), tuple(map(float, err.gyro_bias_b[i])), tuple(map(float, err.accel_bias_b[i])))
                for i in range(0, len(t), step)]

    @cached_property
    def _truth_index(self) -> np.ndarray:
        step = 1
        if self.scenario.truth.rate_hz > 0:
            step = round(self.scenario.imu.rate_hz / self.scenario.truth.rate_hz)
        return np.arange(0, len(self.truth), step)

    @cached_property
    def _wire(self) -> dict:
        t, m = self.truth, self.imu_msg
        imu = wire.imu_fields(m, self.imu.gyro_b, self.imu.accel_b, self.imu.mag_b)
        i = self._truth_index
        if self.scenario.truth.message == "sim_state":
            sim = wire.sim_state_fields(t.quat_nb[i], t.euler[i], t.accel_b[i], t.gyro_b[i], t.lat[i], t.lon[i],
                                        t.alt[i], t.vel_n[i])
        else:
            sim = wire.hil_state_fields(t.quat_nb[i], t.gyro_b[i], t.accel_b[i], t.lat[i], t.lon[i], t.alt[i],
                                        t.vel_n[i])
        return {"imu": imu, "imu_time_us": wire.imu_time_us(m, t.time_us), "gps": wire.gps_fields(self.gnss),
                "sim": sim}

    def _events(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(time_us, kind, index) of every message, in emission order."""
        t_imu = self.truth.time_us
        t_hb = np.arange(START_US, int(t_imu[-1]) + 1, 1_000_000, dtype=np.int64)
        parts = [(t_hb, _HB), (t_hb, _SYSTIME), (t_imu, _IMU), (self.gnss.time_us, _GPS),
                 (t_imu[self._truth_index], _TRUTH)]
        times = np.concatenate([p[0] for p in parts])
        kinds = np.concatenate([np.full(len(p[0]), p[1]) for p in parts])
        index = np.concatenate([np.arange(len(p[0])) for p in parts])
        order = np.lexsort((index, kinds, times))
        return times[order], kinds[order], index[order]

    # ------------------------------------------------------------------ outputs
    def samples(self) -> Iterator[ImuSample | GnssFix | TruthSample]:
        """Typed samples in time order, as decoded from the wire fields (see :mod:`sitl.wire`)."""
        w = self._wire
        gyro, acc, mag = (a.tolist() for a in wire.decode_imu(self.imu_msg, w["imu"]))
        imu_t = w["imu_time_us"].tolist()
        g = wire.decode_gps(w["gps"])
        gps = self.gnss
        g_rows = list(zip(gps.time_us.tolist(), w["gps"]["fix_type"].tolist(), g["lat"].tolist(),
                          g["lon"].tolist(), g["alt"].tolist(), g["speed"].tolist(), g["course"].tolist(),
                          g["vel_ok"].tolist(), g["h_acc"].tolist(), g["v_acc"].tolist(), g["vel_acc"].tolist(),
                          g["acc_ok"].tolist(), w["gps"]["satellites_visible"].tolist()))
        hil = self.scenario.truth.message == "hil_state_quaternion"
        s = wire.decode_hil_state(w["sim"]) if hil else wire.decode_sim_state(w["sim"])
        s_rows = list(zip(s["lat"].tolist(), s["lon"].tolist(), s["alt"].tolist(), s["vel_n"].tolist(),
                          s["quat"].tolist()))
        # SIM_STATE takes the time of the IMU message before it; HIL_STATE_QUATERNION has its own
        truth_t = self.truth.time_us[self._truth_index].tolist() if hil else \
            [imu_t[i] for i in self._truth_index.tolist()]
        _, kinds, index = self._events()
        for k, i in zip(kinds.tolist(), index.tolist()):
            if k == _IMU:
                yield ImuSample(imu_t[i], tuple(gyro[i]), tuple(acc[i]), tuple(mag[i]))
            elif k == _GPS:
                t, fix, lat, lon, alt, speed, course, vok, ha, va, vela, aok, sats = g_rows[i]
                vel = (speed * math.cos(course), speed * math.sin(course)) if vok else None
                yield GnssFix(t, fix, lat, lon, alt, vel, None,
                              ha if aok else None, va if aok else None, vela if aok else None, sats)
            elif k == _TRUTH:
                lat, lon, alt, vel, q = s_rows[i]
                yield TruthSample(truth_t[i], lat, lon, alt, tuple(vel), tuple(q))

    def frames(self) -> Iterator[tuple[int, bytes]]:
        """(time_us, one MAVLink 2 frame) in time order; the same seed gives the same bytes."""
        from pymavlink.dialects.v20 import common as mavlink2

        mav = mavlink2.MAVLink(None, srcSystem=self.sysid, srcComponent=self.compid)
        w = self._wire
        imu_t = self.truth.time_us.tolist()
        acc, gyro, mag = (w["imu"][k].tolist() for k in ("acc", "gyro", "mag"))
        gf = {k: v.tolist() for k, v in w["gps"].items()}
        gps_t = self.gnss.time_us.tolist()
        sim = {k: v.tolist() for k, v in w["sim"].items()}
        mav_type = _MAV_TYPE.get(self.scenario.trajectory.kind, 0)
        imu_msg = self.imu_msg
        hil = self.scenario.truth.message == "hil_state_quaternion"
        times, kinds, index = self._events()
        for t, k, i in zip(times.tolist(), kinds.tolist(), index.tolist()):
            if k == _IMU:
                a, g, m = acc[i], gyro[i], mag[i]
                if imu_msg == "raw":
                    msg = mavlink2.MAVLink_raw_imu_message(imu_t[i], *a, *g, *m, 0, 0)
                elif imu_msg == "highres":
                    msg = mavlink2.MAVLink_highres_imu_message(imu_t[i], *a, *g, *m, 0.0, 0.0, 0.0, 0.0, 0x1FF, 0)
                else:
                    msg = mavlink2.MAVLink_scaled_imu_message(imu_t[i] // 1000, *a, *g, *m, 0)
            elif k == _TRUTH and hil:
                msg = mavlink2.MAVLink_hil_state_quaternion_message(
                    t, sim["quat"][i], *sim["gyro"][i], sim["lat"][i], sim["lon"][i], sim["alt"][i],
                    *sim["vel"][i], sim["airspeed"][i], sim["airspeed"][i], *sim["acc"][i])
            elif k == _TRUTH:
                q, rpy = sim["quat"][i], sim["rpy"][i]
                vel = sim["vel"][i]
                msg = mavlink2.MAVLink_sim_state_message(
                    *q, *rpy, *sim["acc"][i], *sim["gyro"][i], sim["lat_deg"][i], sim["lon_deg"][i],
                    sim["alt"][i], 0.0, 0.0, *vel, sim["lat_int"][i], sim["lon_int"][i])
            elif k == _GPS:
                msg = mavlink2.MAVLink_gps_raw_int_message(
                    gps_t[i], gf["fix_type"][i], gf["lat"][i], gf["lon"][i], gf["alt"][i], gf["eph"][i],
                    gf["epv"][i], gf["vel"][i], gf["cog"][i], gf["satellites_visible"][i],
                    gf["alt_ellipsoid"][i], gf["h_acc"][i], gf["v_acc"][i], gf["vel_acc"][i], 0, 0)
            elif k == _HB:
                msg = mavlink2.MAVLink_heartbeat_message(mav_type, mavlink2.MAV_AUTOPILOT_GENERIC, 0, 0,
                                                         mavlink2.MAV_STATE_ACTIVE, 3)
            else:
                msg = mavlink2.MAVLink_system_time_message(UNIX_EPOCH_AT_BOOT_US + t, t // 1000)
            frame = msg.pack(mav)
            mav.seq = (mav.seq + 1) % 256
            yield t, frame

