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
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from navsvc.errors import ConfigError
from navsvc.types import GnssFix, ImuSample, TruthSample

from . import gnss as gnss_model
from . import imu as imu_model
from . import recorded, trajectory, wire
from .scenario import UNIX_EPOCH_AT_BOOT_US, Scenario, load_scenario  # noqa: F401  (its home is the scenario's)

START_US = 1_000  # the run starts 1 ms after boot (a zero MAVLink timestamp means "none")

PIECE_S = 20.0  # seconds of run generated at a time: memory stays flat in the run's length
_HB, _SYSTIME, _IMU, _GPS, _TRUTH = range(5)  # also the order of messages at equal times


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

    def _truth_stream(self):
        """The truth a piece at a time: a :class:`sitl.trajectory.TruthStream` of the motion
        program, or for ``kind = "recorded"`` a :class:`sitl.recorded.RecordedStream` of its file."""
        cfg, rate_hz = self.scenario.trajectory, self.scenario.imu.rate_hz
        if cfg.kind == "recorded":
            return recorded.RecordedStream(cfg, rate_hz, START_US)
        return trajectory.TruthStream(cfg, rate_hz, START_US)

    @cached_property
    def _whole(self) -> tuple[trajectory.Truth, imu_model.ImuData]:
        stream = self._truth_stream()
        t = stream.rows(0, len(stream))
        imu = self._imu_stream(len(t))
        t = imu.real.moved(0, len(t), t)
        return t, imu.rows(0, len(t), t.gyro_b, t.accel_b, t.mat_nb(), t)

    @property
    def truth(self) -> trajectory.Truth:
        """Full-precision truth at the IMU rate, the whole run at once (short runs, tests); with the
        body's vibration motion where the IMU has vibration lines (sitl.realistic.ImuErrorsModel.moved)."""
        return self._whole[0]

    @property
    def imu(self) -> imu_model.ImuData:
        """The IMU model's output (SI, before wire quantisation) and its drawn errors, whole."""
        return self._whole[1]

    @cached_property
    def gnss(self) -> gnss_model.GnssData:
        """The receiver's output (SI, before wire quantisation), whole."""
        g = self._gnss_stream(len(self.truth))
        return g.fixes(0, g.n, self.truth)

    def _imu_stream(self, n: int) -> imu_model.ImuStream:
        return imu_model.ImuStream(self.scenario.imu, n, self._rng(1), key=(self.seed, 11))

    def _gnss_stream(self, n: int) -> gnss_model.GnssStream:
        dt_us = round(1e6 / self.scenario.imu.rate_hz)
        return gnss_model.GnssStream(self.scenario.gnss, START_US, (n - 1) * dt_us, self.scenario.duration_s,
                                     self._rng(2), key=(self.seed, 12))

    def drawn_errors(self) -> dict[str, str]:
        """The errors drawn once for the run (turn-on biases, scale factors, misalignment, mounting,
        latencies...), as text for a log's metadata: with the truth records of :meth:`stream`, what a
        run needs to judge the filter's own estimates of them."""
        s = self._imu_stream(0)  # the one-off draws come first: no need to draw the run for them
        out = {"seed": str(self.seed), "gyro_turn_on_bias_rad_s": str(s.g_on.tolist()),
               "accel_turn_on_bias_m_s2": str(s.a_on.tolist()), "gyro_scale_factor": str(s.g_k.tolist()),
               "accel_scale_factor": str(s.a_k.tolist())}
        if s.real.on:
            out.update(s.real.drawn())
        real = gnss_model.realistic.GnssErrorsModel(self.scenario.gnss, (self.seed, 12))
        out["gnss_latency_told_s"] = str(self.scenario.gnss.latency_s)
        if real.on:
            out.update(real.drawn())
        return out

    def initial_truth(self) -> TruthSample:
        """The true state at the run's start (``START_US``), full precision: where the paper's INS starts."""
        t = self._imu_stream(1).real.moved(0, 1, self._truth_stream().rows(0, 1))
        return TruthSample(int(t.time_us[0]), float(t.lat[0]), float(t.lon[0]), float(t.alt[0]),
                           tuple(map(float, t.vel_n[0])), tuple(map(float, t.quat_nb[0])))

    def truth_sample(self, i: int) -> TruthSample:
        """Full-precision truth at IMU epoch ``i``."""
        t = self.truth
        return TruthSample(int(t.time_us[i]), float(t.lat[i]), float(t.lon[i]), float(t.alt[i]),
                           tuple(map(float, t.vel_n[i])), tuple(map(float, t.quat_nb[i])))

    def true_biases(self, every_us: int = 1_000_000) -> list[tuple[int, tuple, tuple]]:
        """(time_us, gyro bias rad/s, accel bias m/s^2) of the IMU model, every ``every_us`` from the start."""
        return [(t, r["gyro_bias_b"], r["accel_bias_b"]) for t, r in self.truth_records(every_us)
                if r["kind"] == "imu"]

    def truth_records(self, every_us: int = 1_000_000) -> Iterator[tuple[int, dict]]:
        """The drawn errors over the run, streamed: see :meth:`stream`."""
        for t, item in self.stream(records=True, frames=False, every_us=every_us):
            yield t, item

    def _pieces(self) -> Iterator[_Piece]:
        """The run a piece at a time (``PIECE_S`` of it), each with its truth, IMU and GNSS arrays."""
        sc = self.scenario
        ts = self._truth_stream()
        n = len(ts)
        imu = self._imu_stream(n)
        gnss = self._gnss_stream(n)
        step = max(1, round(PIECE_S * sc.imu.rate_hz))
        tstep = round(sc.imu.rate_hz / sc.truth.rate_hz) if sc.truth.rate_hz > 0 else 1
        pending: list[gnss_model.GnssData] = []
        a = 0
        while a < n:
            b = a + step if n - (a + step) >= 2 else n  # the last piece has two rows at least (interpolation)
            last = b == n
            tr = imu.real.moved(a, b, ts.rows(a, b))
            data = imu.rows(a, b, tr.gyro_b, tr.accel_b, tr.mat_nb(), tr)
            ja, jb = gnss.index_range(int(tr.time_us[0]), None if last else int(tr.time_us[b - a]))
            pending.append(gnss.fixes(ja, jb, tr))
            g = gnss_model.join(pending)
            due = np.ones(len(g.time_us), bool) if last else g.time_us < tr.time_us[b - a]
            pending = [gnss_model.take(g, ~due)]
            t_end = int(tr.time_us[b - a]) if not last else int(tr.time_us[-1]) + 1
            first_truth = -(-a // tstep) * tstep
            yield _Piece(a, b, last, tr, data, gnss_model.take(g, due), np.arange(first_truth, b, tstep),
                         int(tr.time_us[0]), t_end)
            a = b

    def _wire(self, p: _Piece) -> dict:
        t, m = p.truth, self.imu_msg
        imu = wire.imu_fields(m, p.imu.gyro_b, p.imu.accel_b, p.imu.mag_b)
        i = p.truth_rows - p.a
        if self.scenario.truth.message == "sim_state":
            sim = wire.sim_state_fields(t.quat_nb[i], t.euler[i], t.accel_b[i], t.gyro_b[i], t.lat[i], t.lon[i],
                                        t.alt[i], t.vel_n[i])
        else:
            sim = wire.hil_state_fields(t.quat_nb[i], t.gyro_b[i], t.accel_b[i], t.lat[i], t.lon[i], t.alt[i],
                                        t.vel_n[i])
        return {"imu": imu, "imu_time_us": wire.imu_time_us(m, p.imu_time_us), "gps": wire.gps_fields(p.gnss),
                "sim": sim}

    def _events(self, p: _Piece) -> Iterator[tuple[int, int, int]]:
        """(time_us, kind, row in the piece) of every message of piece ``p``, in emission order."""
        first_hb = START_US + -(-(p.t0_us - START_US) // 1_000_000) * 1_000_000
        t_hb = np.arange(first_hb, min(p.t1_us, int(self._last_us) + 1), 1_000_000, dtype=np.int64)
        t_imu = p.truth.time_us[:p.b - p.a]
        parts = [(t_hb, _HB), (t_hb, _SYSTIME), (t_imu[p.imu_keep], _IMU), (p.gnss.time_us, _GPS),
                 (t_imu[p.truth_rows[p.truth_keep] - p.a], _TRUTH)]
        rows = [np.arange(len(t_hb)), np.arange(len(t_hb)), np.flatnonzero(p.imu_keep),
                np.arange(len(p.gnss.time_us)), np.flatnonzero(p.truth_keep)]
        times = np.concatenate([q[0] for q in parts])
        kinds = np.concatenate([np.full(len(q[0]), q[1]) for q in parts])
        index = np.concatenate(rows)
        order = np.lexsort((index, kinds, times))
        yield from zip(times[order].tolist(), kinds[order].tolist(), index[order].tolist())

    @cached_property
    def _last_us(self) -> int:
        ts = self._truth_stream()
        return int(ts.time_us(len(ts) - 1, len(ts))[0])

    # ------------------------------------------------------------------ outputs
    def samples(self) -> Iterator[ImuSample | GnssFix | TruthSample]:
        """Typed samples in time order, as decoded from the wire fields (see :mod:`sitl.wire`)."""
        hil = self.scenario.truth.message == "hil_state_quaternion"
        for p in self._pieces():
            w = self._wire(p)
            gyro, acc, mag = wire.decode_imu(self.imu_msg, w["imu"])
            imu = {"t": w["imu_time_us"].tolist(), "gyro": gyro.tolist(), "acc": acc.tolist(), "mag": mag.tolist()}
            g = wire.decode_gps(w["gps"])
            gps = {"t": p.gnss.time_us.tolist(), "fix": w["gps"]["fix_type"].tolist(),
                   "sats": w["gps"]["satellites_visible"].tolist(),
                   **{k: g[k].tolist() for k in ("lat", "lon", "alt", "speed", "course", "vel_ok", "h_acc",
                                                 "v_acc", "vel_acc", "acc_ok")}}
            d = wire.decode_hil_state(w["sim"]) if hil else wire.decode_sim_state(w["sim"])
            # SIM_STATE takes the time of the IMU message before it; HIL_STATE_QUATERNION has its own
            i = p.truth_rows - p.a
            truth = {"t": (p.truth.time_us[i] if hil else w["imu_time_us"][i]).tolist(),
                     **{k: v.tolist() for k, v in d.items()}}
            for _, k, j in self._events(p):
                if k == _IMU:
                    yield ImuSample(imu["t"][j], tuple(imu["gyro"][j]), tuple(imu["acc"][j]), tuple(imu["mag"][j]))
                elif k == _GPS:
                    speed, course = gps["speed"][j], gps["course"][j]
                    vel = (speed * math.cos(course), speed * math.sin(course)) if gps["vel_ok"][j] else None
                    acc_ok = gps["acc_ok"][j]
                    yield GnssFix(gps["t"][j], gps["fix"][j], gps["lat"][j], gps["lon"][j], gps["alt"][j], vel,
                                  None, gps["h_acc"][j] if acc_ok else None, gps["v_acc"][j] if acc_ok else None,
                                  gps["vel_acc"][j] if acc_ok else None, gps["sats"][j])
                elif k == _TRUTH:
                    yield TruthSample(truth["t"][j], truth["lat"][j], truth["lon"][j], truth["alt"][j],
                                      tuple(truth["vel_n"][j]), tuple(truth["quat"][j]))

    def frames(self) -> Iterator[tuple[int, bytes]]:
        """(time_us, one MAVLink 2 frame) in time order; the same seed gives the same bytes."""
        return self.stream()

    def stream(self, records: bool = False, frames: bool = True,
               every_us: int = 1_000_000) -> Iterator[tuple[int, bytes | dict]]:
        """(time_us, MAVLink 2 frame) in time order and, with ``records``, (time_us, dict) truth
        records of the errors drawn, interleaved in time: ``kind = "imu"`` every ``every_us``
        (gyro and accelerometer bias, and what else the profile draws over time) and
        ``kind = "gnss"`` per fix sent (its position error, NED m, and what the receiver drew)."""
        from pymavlink.dialects.v20 import common as mavlink2

        mav = mavlink2.MAVLink(None, srcSystem=self.sysid, srcComponent=self.compid)
        mav_type = self.scenario.mav_type
        imu_msg = self.imu_msg
        hil = self.scenario.truth.message == "hil_state_quaternion"
        dt_us = round(1e6 / self.scenario.imu.rate_hz)
        rec_step = max(1, every_us // dt_us)
        for p in self._pieces():
            recs = self._records(p, rec_step) if records else []
            r = 0
            if not frames:
                yield from recs
                continue
            w = self._wire(p)
            imu = {k: v.tolist() for k, v in w["imu"].items()}
            imu_t = p.imu_time_us.tolist()
            gps = {k: v.tolist() for k, v in w["gps"].items()}
            gps_t = p.gnss.time_us.tolist()
            sim = {k: v.tolist() for k, v in w["sim"].items()}
            for t, k, j in self._events(p):
                while r < len(recs) and recs[r][0] <= t:
                    yield recs[r]
                    r += 1
                if k == _IMU:
                    a, g, m = imu["acc"][j], imu["gyro"][j], imu["mag"][j]
                    ts = imu_t[j]
                    if imu_msg == "raw":
                        msg = mavlink2.MAVLink_raw_imu_message(ts, *a, *g, *m, 0, 0)
                    elif imu_msg == "highres":
                        msg = mavlink2.MAVLink_highres_imu_message(ts, *a, *g, *m, 0.0, 0.0, 0.0, 0.0, 0x1FF, 0)
                    else:
                        msg = mavlink2.MAVLink_scaled_imu_message(ts // 1000, *a, *g, *m, 0)
                elif k == _TRUTH and hil:
                    msg = mavlink2.MAVLink_hil_state_quaternion_message(
                        t, sim["quat"][j], *sim["gyro"][j], sim["lat"][j], sim["lon"][j], sim["alt"][j],
                        *sim["vel"][j], sim["airspeed"][j], sim["airspeed"][j], *sim["acc"][j])
                elif k == _TRUTH:
                    msg = mavlink2.MAVLink_sim_state_message(
                        *sim["quat"][j], *sim["rpy"][j], *sim["acc"][j], *sim["gyro"][j], sim["lat_deg"][j],
                        sim["lon_deg"][j], sim["alt"][j], 0.0, 0.0, *sim["vel"][j], sim["lat_int"][j],
                        sim["lon_int"][j])
                elif k == _GPS:
                    msg = mavlink2.MAVLink_gps_raw_int_message(
                        gps_t[j], gps["fix_type"][j], gps["lat"][j], gps["lon"][j], gps["alt"][j], gps["eph"][j],
                        gps["epv"][j], gps["vel"][j], gps["cog"][j], gps["satellites_visible"][j],
                        gps["alt_ellipsoid"][j], gps["h_acc"][j], gps["v_acc"][j], gps["vel_acc"][j], 0, 0)
                elif k == _HB:
                    msg = mavlink2.MAVLink_heartbeat_message(mav_type, mavlink2.MAV_AUTOPILOT_GENERIC, 0, 0,
                                                             mavlink2.MAV_STATE_ACTIVE, 3)
                else:
                    msg = mavlink2.MAVLink_system_time_message(UNIX_EPOCH_AT_BOOT_US + t, t // 1000)
                frame = msg.pack(mav)
                mav.seq = (mav.seq + 1) % 256
                yield t, frame
            yield from recs[r:]

    def _records(self, p: _Piece, rec_step: int) -> list[tuple[int, dict]]:
        """The truth records of piece ``p`` in time order (see :meth:`stream`)."""
        rows = np.arange(-(-p.a // rec_step) * rec_step, p.b, rec_step)
        e = p.imu.errors
        out = []
        for i in rows:
            j = i - p.a
            rec = {"kind": "imu", "gyro_bias_b": tuple(map(float, e.gyro_bias_b[j])),
                   "accel_bias_b": tuple(map(float, e.accel_bias_b[j]))}
            rec.update({k: (tuple(map(float, v[j])) if np.ndim(v[j]) else float(v[j]))
                        for k, v in e.extra.items()})
            out.append((int(p.truth.time_us[j]), rec))
        g = p.gnss
        for j in range(len(g.time_us)):
            rec = {"kind": "gnss", "valid_us": int(g.valid_us[j]), "error_n_m": tuple(map(float, g.error_n[j])),
                   "glitch_n_m": tuple(map(float, g.glitch_n[j]))}
            rec.update({k: (tuple(map(float, v[j])) if np.ndim(v[j]) else v[j].item())
                        for k, v in g.extra.items()})
            out.append((int(g.time_us[j]), rec))
        out.sort(key=lambda x: x[0])
        return out


@dataclass
class _Piece:
    """One piece of the run: IMU rows ``[a, b)`` and what is emitted in ``[t0_us, t1_us)``."""

    a: int
    b: int
    last: bool
    truth: trajectory.Truth  # rows a .. b (b when it exists)
    imu: imu_model.ImuData  # rows a .. b - 1
    gnss: gnss_model.GnssData  # the fixes delivered in the piece
    truth_rows: np.ndarray  # the run's rows whose truth message is sent
    t0_us: int
    t1_us: int

    @property
    def imu_time_us(self) -> np.ndarray:
        return self.imu.time_us if self.imu.time_us is not None else self.truth.time_us[:self.b - self.a]

    @property
    def imu_keep(self) -> np.ndarray:
        return self.imu.keep if self.imu.keep is not None else np.ones(self.b - self.a, bool)

    @property
    def truth_keep(self) -> np.ndarray:
        """A truth message follows its IMU message: a dropped IMU sample takes its SIM_STATE with it."""
        return self.imu_keep[self.truth_rows - self.a]
