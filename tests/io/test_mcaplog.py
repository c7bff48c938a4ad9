"""The MCAP logger: round trip, folders, failures at open and mid-run, crash safety."""

import json
import math
import os
import subprocess
import sys
import textwrap
import threading

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from navsvc.errors import LogError
from navsvc.io.mcaplog import McapLogger, flatten, quat_enu_flu, run_metadata
from navsvc.io.mcapread import LogReader
from navsvc.rotation import euler_to_quat, quat_to_dcm
from navsvc.types import (EventKind, FilterStatus, FixOutcome, FixReport, GnssFix, ImuSample, NavEvent,
                          NavMode, NavSolution, TruthSample)


def _solution(t, k):
    return NavSolution(time_us=t, mode=NavMode.AIDED if k % 7 else NavMode.PREDICTION,
                       lat_rad=0.78 + 1e-7 * k, lon_rad=0.26 - 3e-8 * k, alt_m=100.0 + 0.01 * k,
                       pos_n=(0.1 * k, -0.2 * k, 0.001 * k), vel_n=(1.0 / 3.0, 2.0, -0.5),
                       quat_nb=(math.cos(0.1), 0.0, 0.0, math.sin(0.1)), pos_sigma_m=(1.5, 1.25, 3.0),
                       vel_sigma_m_s=(0.1, 0.1, 0.2), att_sigma_rad=(0.01, 0.01, 0.05),
                       gyro_bias_b=(1e-5, -2e-5, 3e-5), accel_bias_b=(0.01, 0.02, -0.03),
                       time_since_fix_us=None if k < 3 else 1000 * k)


def _write_everything(path, n=400):
    """A log with every topic; returns what went in, per topic, in order."""
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    sent = {"raw": [], "solution": [], "imu": [], "mav": []}
    with McapLogger(path, run_metadata({"filter": {"gps": {"pos_noise_m": 0.5}}, "log": {"on": True}},
                                       scenario="survey", seed=7)) as log:
        for k in range(n):
            t = 1_000_000 + 5000 * k
            msg = mavlink2.MAVLink_raw_imu_message(t, k, -k, 1000, 1, 2, 3, 4, 5, 6)
            frame = bytes(msg.pack(mav))
            log.raw(t, frame)
            log.mavlink(t, frame)
            imu = ImuSample(t, (0.001 * k, 0.0, -0.002), (0.1, -0.2, -9.81))
            log.imu(imu)
            sol = _solution(t, k)
            log.solution(sol)
            sent["raw"].append((t, "in", frame))
            sent["solution"].append(sol)
            sent["imu"].append(imu)
            sent["mav"].append(msg)
            if k % 40 == 0:
                fix = GnssFix(t, 3, 0.78, 0.26, 101.0, (1.0, 2.0), None, h_acc_m=1.2, v_acc_m=2.0, satellites=12)
                log.gnss(fix)
                log.fix_report(FixReport(t, FixOutcome.ACCEPTED, "ok", 0.2, 0.1, 1.0,
                                         (0.1, 0.2, 0.3, 0.01, 0.02), (1.0, 1.0, 2.0, 0.01, 0.01)))
                log.truth(TruthSample(t, 0.78, 0.26, 100.0, (1.0, 2.0, 0.0), (1.0, 0.0, 0.0, 0.0)))
                log.filter_inside(t, {"x": np.arange(3.0), "p_diag": [1.0, float("inf")], "r_scale": 1.0})
                log.status(FilterStatus(t, NavMode.AIDED, True, False, 0, 0.1, 0.2, 0.3, 1.0, 2.0, 0.1, 1.0,
                                        k // 40 + 1, 0, 0))
            if k == 100:
                log.event(NavEvent(t, EventKind.GPS_LOST, "GPS lost"))
                log.text(t, "warning", "hello from the test")
    return sent, log


def test_round_trip_gives_back_every_message(tmp_path):
    path = tmp_path / "run.mcap"
    sent, log = _write_everything(path)
    assert log.failures == 0 and log.messages_written > 0
    reader = LogReader(path)
    assert reader.complete and reader.recovered.startswith("complete")
    assert reader.metadata["navsvc"]["scenario"] == "survey"
    assert reader.metadata["navsvc"]["seed"] == "7"
    assert reader.metadata["config"] == {"filter.gps.pos_noise_m": "0.5", "log.on": "true"}

    assert list(reader.raw_frames()) == sent["raw"] == list(reader.raw_frames("in"))
    assert list(reader.raw_frames("out")) == []

    got = list(reader.messages(["/navsvc/solution"]))
    assert len(got) == len(sent["solution"])
    for (topic, t, d), sol in zip(got, sent["solution"]):
        assert t == sol.time_us == d["time_us"]
        assert d["mode"] == int(sol.mode) and d["mode_name"] == sol.mode.name
        for name in ("lat_rad", "lon_rad", "alt_m", "time_since_fix_us"):
            assert d[name] == getattr(sol, name)  # floats exact: JSON keeps repr
        for name in ("pos_n", "vel_n", "quat_nb", "pos_sigma_m", "gyro_bias_b", "accel_bias_b"):
            assert tuple(d[name]) == getattr(sol, name)

    assert list(reader.samples("/navsvc/solution", NavSolution)) == sent["solution"]  # the same samples back
    assert list(reader.samples("/imu", ImuSample)) == sent["imu"]
    reports = list(reader.samples("/navsvc/fix_report", FixReport))
    assert len(reports) == 10 and reports[0].outcome is FixOutcome.ACCEPTED
    assert next(reader.samples("/navsvc/event", NavEvent)).kind is EventKind.GPS_LOST
    assert next(reader.samples("/gnss", GnssFix)).vel_ne == (1.0, 2.0)

    imu = [d for _, _, d in reader.messages(["/imu"])]
    assert [tuple(d["gyro_b"]) for d in imu] == [s.gyro_b for s in sent["imu"]]

    mav = [d for _, _, d in reader.messages(["/mavlink/in/RAW_IMU"])]
    assert [(d["time_usec"], d["xacc"], d["yacc"], d["_sysid"]) for d in mav] == \
           [(m.time_usec, m.xacc, m.yacc, 1) for m in sent["mav"]]

    counts = reader.topics()
    # 400 solutions over 2 s: the Foxglove topics at their default 10 Hz
    assert counts["/navsvc/solution/fix"] == counts["/navsvc/pose"] == counts["/tf"] == 20
    assert counts["/truth"] == 10 and counts["/truth/fix"] == 10  # truth at 2.5 Hz: every one
    assert counts["/navsvc/error"] == 19  # not at the first solution: its truth comes after it
    assert counts["/gnss"] == counts["/gnss/fix"] == counts["/truth/fix"] == 10
    assert counts["/log"] == 2 and counts["/navsvc/event"] == 1

    inside = next(d for _, _, d in reader.messages(["/navsvc/filter"]))
    assert inside["x"] == [0.0, 1.0, 2.0] and inside["p_diag"] == [1.0, None]  # inf -> null


def _frame(cls, payload: bytes, v1: bool, signed: bool, seq: int) -> bytes:
    """A frame of ``cls`` carrying ``payload`` as it comes off the wire (CRC right)."""
    crc_of = lambda body: mavlink2.x25crc(body + bytes((cls.crc_extra,))).crc  # noqa: E731
    if v1:
        body = bytes((0xFE, len(payload), seq, 7, 42, cls.id)) + payload
        return body + crc_of(body[1:]).to_bytes(2, "little")
    body = bytes((0xFD, len(payload), 1 if signed else 0, 0, seq, 7, 42, cls.id & 0xFF, (cls.id >> 8) & 0xFF,
                  cls.id >> 16)) + payload
    frame = body + crc_of(body[1:]).to_bytes(2, "little")
    return frame + bytes(13) if signed else frame


def _as_pymavlink_decodes(frame: bytes) -> bytes:
    """The JSON the logger wrote when it decoded each frame with pymavlink (its former way)."""
    from navsvc.io.mcaplog import encode_json
    msg = mavlink2.MAVLink(None).decode(bytearray(frame))
    d = {name: getattr(msg, name) for name in msg.fieldnames}
    d["_sysid"], d["_compid"], d["_seq"] = msg.get_srcSystem(), msg.get_srcComponent(), msg.get_seq()
    return encode_json(d)


def test_decoded_topics_are_what_pymavlink_decodes_for_every_message(tmp_path):
    """The /mavlink/<dir>/<TYPE> JSON, made from the frame bytes, is byte for byte what decoding the
    frame with pymavlink gave: every message of the dialect, random payloads (NaN floats, non-ASCII
    text), MAVLink 1, MAVLink 2 truncated and signed."""
    from mcap.reader import make_reader
    rng = np.random.default_rng(5)
    path = tmp_path / "mav.mcap"
    want: dict[str, list[bytes]] = {}
    with McapLogger(path) as log:
        for k, cls in enumerate(mavlink2.mavlink_map.values()):
            size = cls.unpacker.size
            for case in range(4):
                payload = rng.integers(0, 256, size, dtype=np.uint8).tobytes()
                v1 = case == 0 and cls.id < 256
                if case == 1:  # MAVLink 2 drops trailing zeros
                    payload = payload[:max(1, size // 2)]
                    payload = payload.rstrip(b"\0") or b"\0"
                frame = _frame(cls, payload, v1, case == 2, (k + case) & 0xFF)
                log.mavlink(1000 + k, frame, "out" if case == 3 else "in")
                topic = f"/mavlink/{'out' if case == 3 else 'in'}/{cls.msgname}"
                want.setdefault(topic, []).append(_as_pymavlink_decodes(frame))
    got: dict[str, list[bytes]] = {}
    with open(path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            got.setdefault(channel.topic, []).append(message.data)
    assert len(got) == len(want) > 2 * len(mavlink2.mavlink_map) - 10
    for topic, data in want.items():
        assert got[topic] == data, topic


def test_foxglove_topics_carry_the_solution(tmp_path):
    path = tmp_path / "fox.mcap"
    with McapLogger(path, foxglove_rate_hz=0) as log:
        log.solution(_solution(2_500_000, 10))
        for k in range(1, 50):
            log.solution(_solution(2_500_000 + 1000 * k, 10))
    r = LogReader(path)
    assert r.topics()["/tf"] == 50  # rate 0: with every solution
    fix = next(d for _, _, d in r.messages(["/navsvc/solution/fix"]))
    assert fix["timestamp"] == {"sec": 2, "nsec": 500_000_000}
    assert fix["latitude"] == pytest.approx(math.degrees(0.78 + 1e-6))
    # ENU covariance from NED sigmas (1.5, 1.25, 3.0)
    assert fix["position_covariance"] == [1.5625, 0, 0, 0, 2.25, 0, 0, 0, 9.0]
    assert fix["position_covariance_type"] == 2
    pose = next(d for _, _, d in r.messages(["/navsvc/pose"]))["pose"]
    assert pose["position"] == {"x": -2.0, "y": 1.0, "z": -0.01}


@pytest.mark.parametrize("rpy", [(0.0, 0.0, 0.0), (0.1, -0.2, 0.3), (1.0, 0.5, -2.5), (-0.3, 1.2, 3.0)])
def test_foxglove_attitude_is_flu_in_enu(rpy):
    q_nb = euler_to_quat(*rpy)
    enu_ned = np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, -1]])
    frd_flu = np.diag([1.0, -1, -1])
    expected = enu_ned @ quat_to_dcm(q_nb) @ frd_flu
    got = quat_to_dcm(quat_enu_flu(tuple(q_nb)))
    np.testing.assert_allclose(got, expected, atol=1e-12)


def test_a_folder_gets_a_timestamped_file(tmp_path):
    folder = tmp_path / "logs"  # does not exist yet: created
    with McapLogger(folder) as a, McapLogger(folder) as b:
        pass
    assert a.path.parent == folder and a.path.name.startswith("navsvc-") and a.path.suffix == ".mcap"
    assert a.path != b.path  # same second: still two files
    assert LogReader(a.path).complete and LogReader(b.path).complete


def test_unwritable_folder_is_one_clear_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(LogError) as e:
        McapLogger(blocker / "sub")
    assert str(blocker / "sub") in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(LogError):
        McapLogger(blocker / "x.mcap")


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="no /dev/full")
def test_disk_full_at_start_is_one_clear_error():
    with pytest.raises(LogError, match="No space left"):
        McapLogger("/dev/full")


def _run(script: str) -> dict:
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(script)], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode in (0, -9), out.stderr
    return out


def test_write_failure_mid_run_is_counted_and_navigation_goes_on(tmp_path):
    # A file-size limit makes the OS refuse writes past 200 kB: a real mid-run write failure.
    path = tmp_path / "full.mcap"
    out = _run(f"""
        import json, resource, signal
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000))
        from navsvc.io.mcaplog import McapLogger
        log = McapLogger({str(path)!r})
        done = 0
        for k in range(20000):
            log.raw(5000 * k, bytes(range(40)) * 2)   # raises nothing
            done += 1
        log.close()
        print(json.dumps({{"done": done, "failures": log.failures, "stopped": log.stopped,
                          "written": log.messages_written, "error": log.last_error}}))
    """)
    res = json.loads(out.stdout)
    assert res["done"] == 20000 and res["stopped"] and res["failures"] >= 1
    assert "File too large" in res["error"]
    assert "logging stopped, navigation continues" in out.stderr
    reader = LogReader(path)  # what was flushed before the failure is readable
    frames = list(reader.raw_frames())
    assert not reader.complete and 0 < len(frames) <= res["written"] < 20000
    assert [t for t, _, _ in frames] == [5000 * k for k in range(len(frames))]


def test_kill_9_loses_at_most_the_last_flush_interval(tmp_path):
    path = tmp_path / "killed.mcap"
    _run(f"""
        import os, signal
        from navsvc.io.mcaplog import McapLogger
        log = McapLogger({str(path)!r}, flush_interval_s=1.0)
        for k in range(3500):  # 3.5 s of log time at 1 kHz, far less than one 64 KiB chunk per second
            log.raw(1000 * k, b"x" * 20)
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    reader = LogReader(path)
    assert not reader.complete and "truncated" in reader.recovered
    times = [t for t, _, _ in reader.raw_frames()]
    assert times == [1000 * k for k in range(len(times))]
    assert times[-1] >= 3_500_000 - 1_000 - 1_000_000  # at most one flush interval lost


def test_bad_values_are_counted_not_raised(tmp_path):
    path = tmp_path / "bad.mcap"
    with McapLogger(path) as log:
        log.raw(-5, b"abc")  # MCAP times are unsigned
        log.json("/x", 1, {"obj": object()}, "x", {"type": "object"})
        log.raw(10, b"def")
    assert log.failures == 2 and not log.stopped
    assert [f for _, _, f in LogReader(path).raw_frames()] == [b"def"]


def test_writing_after_close_is_a_no_op(tmp_path):
    path = tmp_path / "closed.mcap"
    log = McapLogger(path)
    log.raw(1, b"a")
    log.close()
    log.raw(2, b"b")
    log.solution(_solution(3, 1))
    log.text(4, "info", "late")
    log.close()
    assert log.messages_written == 1 and log.failures == 0
    r = LogReader(path)
    assert r.complete and r.topics() == {"/mavlink/raw/in": 1}


def test_flatten_writes_strings():
    assert flatten({"a": {"b": 1, "c": [1.0, 2.0], "d": None}, "e": "x"}) == \
           {"a.b": "1", "a.c": "[1.0, 2.0]", "a.d": "null", "e": "x"}


def test_live_error_is_solution_minus_interpolated_truth(tmp_path):
    from navsvc.earth import ned_to_lla
    origin = (0.78, 0.26, 100.0)
    vel = (10.0, -5.0, 1.0)
    path = tmp_path / "err.mcap"
    offset = (1.5, -0.5, 0.25)
    with McapLogger(path, foxglove_rate_hz=0) as log:  # with every solution, to see every case
        for k in range(200):
            t = k * 0.02
            if k % 5 == 0:  # truth at 10 Hz: solutions between fall back on the truth velocity
                tp = tuple(v * t for v in vel)
                log.truth(TruthSample(round(t * 1e6), *ned_to_lla(tp, origin), vel, (1.0, 0.0, 0.0, 0.0)))
            p = tuple(v * t + o for v, o in zip(vel, offset))
            sol = _solution(round(t * 1e6), k)
            lat, lon, alt = ned_to_lla(p, origin)
            log.solution(NavSolution(sol.time_us, NavMode.AIDED, lat, lon, alt, p, (10.1, -5.0, 1.0),
                                     *[getattr(sol, f) for f in ("quat_nb", "pos_sigma_m", "vel_sigma_m_s",
                                                                 "att_sigma_rad", "gyro_bias_b", "accel_bias_b",
                                                                 "time_since_fix_us")]))
    errs = [d for _, _, d in LogReader(path).messages(["/navsvc/error"])]
    assert len(errs) == 200
    for d in errs:
        np.testing.assert_allclose(d["pos_err_ned_m"], offset, atol=2e-3)
        np.testing.assert_allclose(d["vel_err_ned_m_s"], (0.1, 0.0, 0.0), atol=1e-9)
        assert d["pos_3sigma_m"] == [4.5, 3.75, 9.0]


def test_run_metadata_records_version_revision_and_info():
    from navsvc.io.mcaplog import git_revision
    git_revision.cache_clear()  # (asked once per process: this one may have asked before a commit)
    meta = run_metadata({"a": {"b": 2}}, scenario="survey", seed=4, overrides=["a.b=2"], missing=None)
    nav = meta["navsvc"]
    assert nav["version"] and nav["scenario"] == "survey" and nav["seed"] == "4"
    assert nav["overrides"] == '["a.b=2"]' and "missing" not in nav
    assert meta["config"] == {"a.b": "2"}
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                          cwd=os.path.dirname(__file__))
    if head.returncode != 0:
        pytest.skip("not a git checkout")
    assert nav["git_revision"].startswith(head.stdout.strip()[:7])


def test_a_deferred_log_closes_and_flushes_only_when_idle(tmp_path):
    """A live loop's log (defer) closes a full chunk, and flushes when due, only in idle(): never in
    the middle of a frame's handling. What it holds reads back whole."""
    path = tmp_path / "deferred.mcap"
    frame = bytes(mavlink2.MAVLink_raw_imu_message(1, 2, 3, 4, 5, 6, 7, 8, 9, 10).pack(
        mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)))
    with McapLogger(path, chunk_size=4096, flush_interval_s=0.05) as log:
        log.defer()
        for k in range(400):  # 2 s of log time at 200 Hz: ~8 KiB per 0.05 s
            log.raw(1_000_000 + 5000 * k, frame)
        assert len(log.chunk_close_s) == 0  # full and past its flush time, but not idle yet
        # a topic's first message (its schema and channel records) does not close the full chunk either
        log.text(2_990_000, "info", "a new topic in the middle of a frame")
        assert len(log._writer._chunk) > 4096 and len(log.chunk_close_s) == 0
        log.idle()
        assert len(log.chunk_close_s) == 1 and os.path.getsize(path) > 4096  # the due flush
        log.raw(2_995_000, frame)
        log.idle()  # a small chunk, no flush due: left open
        assert len(log.chunk_close_s) == 1
    assert sum(1 for _ in LogReader(path).raw_frames()) == 401


class _Gated:
    """A log file whose writes from the write-behind thread wait until ``go`` is set."""

    def __init__(self, f):
        self.f, self.go = f, threading.Event()

    def write(self, b):
        if threading.current_thread() is not threading.main_thread():
            self.go.wait()
        return self.f.write(b)

    def __getattr__(self, name):
        return getattr(self.f, name)


def test_a_live_log_whose_disk_stalls_drops_whole_chunks_counted_said_and_never_waits(tmp_path, caplog):
    # GIVEN a live loop's log (two chunks may wait for its writer thread) whose disk stalls
    path = tmp_path / "stalled.mcap"
    frame = bytes(mavlink2.MAVLink_raw_imu_message(1, 2, 3, 4, 5, 6, 7, 8, 9, 10).pack(
        mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)))
    log = McapLogger(path, chunk_size=4096, flush_interval_s=0.05, write_behind=2)
    gate = log._writer._stream = _Gated(log._writer._stream)
    log.defer()
    # WHEN 2 s of frames at 200 Hz go through the loop (a flush every 0.05 s), then the disk is back
    for k in range(400):
        log.raw(1_000_000 + 5000 * k, frame)
        log.idle()
    assert log.dropped_messages > 300  # (each flush's chunk, with the notices said in it)
    gate.go.set()
    for k in range(400, 440):
        log.raw(1_000_000 + 5000 * k, frame)
        log.idle()
    log.close()
    # THEN the chunks beyond the two waiting were dropped, counted message by message (the file
    # holds every message written but those), warned about once, said on /log; the log not stopped
    from mcap.reader import make_reader
    with open(path, "rb") as f:
        in_file = make_reader(f).get_summary().statistics.message_count
    assert in_file == log.messages_written - log.dropped_messages and not log.stopped
    assert sum("the disk fell behind" in r.getMessage() for r in caplog.records) == 1
    reader = LogReader(path)
    frames = [t for t, _, _ in reader.raw_frames()]
    assert 0 < len(frames) < 440 and frames[-1] == 1_000_000 + 5000 * 439  # the last, after the stall
    said = [m["message"] for _, _, m in reader.messages(["/log"])]
    assert said and all("messages dropped here (the disk fell behind the writer)" in m for m in said)


def test_an_untimed_log_closes_its_chunks_only_when_full(tmp_path):
    """A replay at full speed (flush_interval_s None) closes a chunk when it is full, never by log
    time; with a size cap it still starts the next segment where a chunk closed."""
    frame = bytes(mavlink2.MAVLink_raw_imu_message(1, 2, 3, 4, 5, 6, 7, 8, 9, 10).pack(
        mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)))
    timed, untimed = tmp_path / "timed.mcap", tmp_path / "untimed.mcap"
    for path, interval in ((timed, 0.05), (untimed, None)):
        with McapLogger(path, chunk_size=4096, flush_interval_s=interval) as log:
            for k in range(2000):  # 10 s of log time at 200 Hz, ~130 KiB of records
                log.raw(1_000_000 + 5000 * k, frame)
    chunks = {p: LogReader(p).chunks for p in (timed, untimed)}
    assert chunks[timed] >= 199  # one per 0.05 s
    assert 25 <= chunks[untimed] <= 40  # one per 4 KiB
    assert [f for _, _, f in LogReader(untimed).raw_frames()] == [f for _, _, f in LogReader(timed).raw_frames()]
    capped = tmp_path / "capped.mcap"
    with McapLogger(capped, chunk_size=4096, flush_interval_s=None, max_bytes=8000) as log:
        for k in range(2000):
            log.raw(1_000_000 + 5000 * k, frame)
    segments = sorted(tmp_path.glob("capped*.mcap"))
    assert len(segments) >= 2
    assert sum(sum(1 for _ in LogReader(p).raw_frames()) for p in segments) == 2000


def test_a_size_cap_cuts_the_log_into_segments_each_a_whole_mcap(tmp_path):
    # GIVEN a live run's log capped at 0.2 MB WHEN 30 s of the survey go through the live loop
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).parents[1] / "system"))
    from linkfaults import emitter_frames, live_run
    from mcap.reader import make_reader
    from navsvc.io.mcapread import LogReader
    frames = [(t / 1e6, f) for t, f in emitter_frames(30.0)]
    s, _, _ = live_run(frames, overrides=["log.max_mb=0.2"], log=str(tmp_path / "live.mcap"))
    whole, _, _ = live_run(frames, log=str(tmp_path / "whole.mcap"))
    segments = sorted(tmp_path.glob("live*.mcap"), key=lambda p: (p.name != "live.mcap", p.name))
    # THEN several files, none much beyond the cap, each with its summary, metadata and schemas,
    # and together every message of the uncapped log's
    assert len(segments) >= 3 and segments[0].name == "live.mcap" and segments[1].name == "live-001.mcap"
    assert all(p.stat().st_size < 0.2e6 + 70_000 for p in segments)
    total = 0
    for p in segments:
        with open(p, "rb") as f:
            summary = make_reader(f).get_summary()
        assert summary is not None and summary.statistics.message_count > 0
        assert "config" in {m.name for m in summary.metadata_indexes}
        total += summary.statistics.message_count
        assert sum(1 for _ in LogReader(p).messages(["/navsvc/solution"])) > 0
    with open(tmp_path / "whole.mcap", "rb") as f:
        assert total == make_reader(f).get_summary().statistics.message_count
