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

    def _event_stream(self, block: int = 65536) -> Iterator[tuple[int, int, int]]:
        """(time_us, kind, index) as Python ints, converted a block at a time."""
        times, kinds, index = self._events()
        for a in range(0, len(times), block):
            yield from zip(times[a:a + block].tolist(), kinds[a:a + block].tolist(), index[a:a + block].tolist())

    # ------------------------------------------------------------------ outputs
    def samples(self) -> Iterator[ImuSample | GnssFix | TruthSample]:
        """Typed samples in time order, as decoded from the wire fields (see :mod:`sitl.wire`)."""
        w = self._wire
        gyro, acc, mag = wire.decode_imu(self.imu_msg, w["imu"])
        imu = _Rows({"t": w["imu_time_us"], "gyro": gyro, "acc": acc, "mag": mag})
        g = wire.decode_gps(w["gps"])
        gps = _Rows({"t": self.gnss.time_us, "fix": w["gps"]["fix_type"], "sats": w["gps"]["satellites_visible"],
                     **{k: g[k] for k in ("lat", "lon", "alt", "speed", "course", "vel_ok", "h_acc", "v_acc",
                                          "vel_acc", "acc_ok")}})
        hil = self.scenario.truth.message == "hil_state_quaternion"
        d = wire.decode_hil_state(w["sim"]) if hil else wire.decode_sim_state(w["sim"])
        # SIM_STATE takes the time of the IMU message before it; HIL_STATE_QUATERNION has its own
        idx = self._truth_index
        truth = _Rows({"t": self.truth.time_us[idx] if hil else w["imu_time_us"][idx], **d})
        for _, k, i in self._event_stream():
            if k == _IMU:
                b, j = imu(i)
                yield ImuSample(b["t"][j], tuple(b["gyro"][j]), tuple(b["acc"][j]), tuple(b["mag"][j]))
            elif k == _GPS:
                b, j = gps(i)
                speed, course = b["speed"][j], b["course"][j]
                vel = (speed * math.cos(course), speed * math.sin(course)) if b["vel_ok"][j] else None
                acc_ok = b["acc_ok"][j]
                yield GnssFix(b["t"][j], b["fix"][j], b["lat"][j], b["lon"][j], b["alt"][j], vel, None,
                              b["h_acc"][j] if acc_ok else None, b["v_acc"][j] if acc_ok else None,
                              b["vel_acc"][j] if acc_ok else None, b["sats"][j])
            elif k == _TRUTH:
                b, j = truth(i)
                yield TruthSample(b["t"][j], b["lat"][j], b["lon"][j], b["alt"][j], tuple(b["vel_n"][j]),
                                  tuple(b["quat"][j]))

    def frames(self) -> Iterator[tuple[int, bytes]]:
        """(time_us, one MAVLink 2 frame) in time order; the same seed gives the same bytes."""
        from pymavlink.dialects.v20 import common as mavlink2

        mav = mavlink2.MAVLink(None, srcSystem=self.sysid, srcComponent=self.compid)
        w = self._wire
        imu = _Rows({"t": self.truth.time_us, **w["imu"]})
        gps = _Rows({"t": self.gnss.time_us, **w["gps"]})
        sim = _Rows(w["sim"])
        mav_type = _MAV_TYPE.get(self.scenario.trajectory.kind, 0)
        imu_msg = self.imu_msg
        hil = self.scenario.truth.message == "hil_state_quaternion"
        for t, k, i in self._event_stream():
            if k == _IMU:
                b, j = imu(i)
                a, g, m = b["acc"][j], b["gyro"][j], b["mag"][j]
                if imu_msg == "raw":
                    msg = mavlink2.MAVLink_raw_imu_message(t, *a, *g, *m, 0, 0)
                elif imu_msg == "highres":
                    msg = mavlink2.MAVLink_highres_imu_message(t, *a, *g, *m, 0.0, 0.0, 0.0, 0.0, 0x1FF, 0)
                else:
                    msg = mavlink2.MAVLink_scaled_imu_message(t // 1000, *a, *g, *m, 0)
            elif k == _TRUTH and hil:
                b, j = sim(i)
                msg = mavlink2.MAVLink_hil_state_quaternion_message(
                    t, b["quat"][j], *b["gyro"][j], b["lat"][j], b["lon"][j], b["alt"][j],
                    *b["vel"][j], b["airspeed"][j], b["airspeed"][j], *b["acc"][j])
            elif k == _TRUTH:
                b, j = sim(i)
                msg = mavlink2.MAVLink_sim_state_message(
                    *b["quat"][j], *b["rpy"][j], *b["acc"][j], *b["gyro"][j], b["lat_deg"][j], b["lon_deg"][j],
                    b["alt"][j], 0.0, 0.0, *b["vel"][j], b["lat_int"][j], b["lon_int"][j])
            elif k == _GPS:
                b, j = gps(i)
                msg = mavlink2.MAVLink_gps_raw_int_message(
                    b["t"][j], b["fix_type"][j], b["lat"][j], b["lon"][j], b["alt"][j], b["eph"][j],
                    b["epv"][j], b["vel"][j], b["cog"][j], b["satellites_visible"][j],
                    b["alt_ellipsoid"][j], b["h_acc"][j], b["v_acc"][j], b["vel_acc"][j], 0, 0)
            elif k == _HB:
                msg = mavlink2.MAVLink_heartbeat_message(mav_type, mavlink2.MAV_AUTOPILOT_GENERIC, 0, 0,
                                                         mavlink2.MAV_STATE_ACTIVE, 3)
            else:
                msg = mavlink2.MAVLink_system_time_message(UNIX_EPOCH_AT_BOOT_US + t, t // 1000)
            frame = msg.pack(mav)
            mav.seq = (mav.seq + 1) % 256
            yield t, frame


class _Rows:
    """Row ``i`` of equal-length arrays as Python values, converted a block at a time.

    Each stream is read in increasing order, so every block is converted once
    and no stream is ever held whole as Python objects (a long run stays small).
    Calling it gives ``(block, j)``: the block's lists by name, and the row in it.
    """

    __slots__ = ("_arrays", "_size", "_first", "_block")

    def __init__(self, arrays: dict[str, np.ndarray], size: int = 4096):
        self._arrays, self._size = arrays, size
        self._first = -size
        self._block: dict[str, list] = {}

    def __call__(self, i: int) -> tuple[dict[str, list], int]:
        j = i - self._first
        if not 0 <= j < self._size:
            self._first = i - i % self._size
            self._block = {k: a[self._first:self._first + self._size].tolist() for k, a in self._arrays.items()}
            j = i - self._first
        return self._block, j
