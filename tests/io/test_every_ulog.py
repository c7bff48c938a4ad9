"""Every ULog a user brings: topics missing, empty or on other instances, appended data, no GPS.

GIVEN ULogs written by pyulog from the shared SITL log with topics removed, moved to another
instance or emptied (and the shared hardware logs as they are), WHEN they are replayed or
converted, THEN each replays what it has and says in one line what it lacks, or exits 1 with
one line where there is nothing to navigate with: never a traceback.
"""

from __future__ import annotations

import types
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pyulog", reason="reading ULog needs pyulog (a base dependency)")

from navsvc.bench.real import data_folder  # noqa: E402
from navsvc.cli import main  # noqa: E402
from navsvc.errors import InputError  # noqa: E402
from navsvc.io.ulog import UlogConfig, _Importer, open_ulog  # noqa: E402

PX4 = data_folder() / "px4-sitl"
SITL = PX4 / "sample_px4_events.ulg"
needs_logs = pytest.mark.skipif(not SITL.exists(), reason=f"shared data not found at {PX4}")
TOPICS = ("sensor_combined", "vehicle_gps_position", "vehicle_magnetometer", "vehicle_local_position",
          "vehicle_global_position", "vehicle_attitude", "vehicle_status")


def _ulog(tmp_path: Path, name: str, edit=None, seconds: float = 4.0) -> Path:
    """``seconds`` of the SITL log's used topics from 10 s on (EKF2 global from there), edited
    by ``edit(data_list) -> data_list``, written by pyulog."""
    from pyulog import ULog
    u = ULog(str(SITL))
    start = u.start_timestamp + 10_000_000
    keep = []
    for d in u.data_list:
        if d.name in TOPICS:
            rows = (d.data["timestamp"] >= start) & (d.data["timestamp"] < start + seconds * 1e6)
            d.data = {k: v[rows] for k, v in d.data.items()}
            keep.append(d)
    u._data_list = edit(keep) if edit else keep
    path = tmp_path / f"{name}.ulg"
    u.write_ulog(str(path))
    return path


def _run(capsys, *argv) -> tuple[int, str, str]:
    rc = main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


def _without(*names):
    return lambda ds: [d for d in ds if d.name not in names]


@needs_logs
def test_a_log_without_gps_exits_1_with_one_line_and_still_converts(tmp_path, capsys):
    path = _ulog(tmp_path, "nogps", _without("vehicle_gps_position"))
    rc, out, err = _run(capsys, "replay", str(path), "-o", str(tmp_path / "r.mcap"), "--quiet")
    assert rc == 1 and err.count("\n") == 1 and "no GPS fixes in it: nothing to navigate with" in err
    assert "no vehicle_gps_position or sensor_gps: no GNSS fixes" in out  # the summary says what it had
    rc, out, err = _run(capsys, "convert", str(path), "-o", str(tmp_path / "c.mcap"))
    assert rc == 0 and not err


@needs_logs
def test_a_log_without_imu_exits_1_with_one_line(tmp_path, capsys):
    path = _ulog(tmp_path, "noimu", _without("sensor_combined"))
    rc, _out, err = _run(capsys, "replay", str(path), "-o", str(tmp_path / "r.mcap"), "--quiet")
    assert rc == 1 and err.count("\n") == 1 and "no IMU samples in it" in err


@needs_logs
def test_a_log_without_ekf2_replays_and_says_there_is_no_comparison(tmp_path, capsys):
    path = _ulog(tmp_path, "noekf", _without("vehicle_local_position", "vehicle_global_position"))
    rc, out, err = _run(capsys, "replay", str(path), "-o", str(tmp_path / "r.mcap"), "--quiet")
    assert rc == 0 and not err
    assert "no vehicle_local_position: no EKF2 solution to compare with" in out
    assert "navsvc-EKF2" not in out


@needs_logs
def test_ekf2_without_a_global_position_is_one_note(tmp_path, capsys):
    def invalid(ds):
        for d in ds:
            if d.name == "vehicle_local_position":
                d.data["xy_global"] = np.zeros_like(d.data["xy_global"])
        return ds
    log = open_ulog(_ulog(tmp_path, "noglobal", invalid))
    assert not log.references("EKF2")
    assert any("EKF2 never had a valid global position" in n for n in log.report.notes)
    assert log.report.dropped["vehicle_local_position without a global reference or not valid"] > 0


@needs_logs
def test_gps_on_another_instance_and_two_instances(tmp_path):
    def moved(ds):
        for d in ds:
            if d.name == "vehicle_gps_position":
                d.multi_id = 1
        return ds
    log = open_ulog(_ulog(tmp_path, "gps1", moved))
    assert log.report.chosen["vehicle_gps_position"] == 1 and log.report.used["vehicle_gps_position"] > 10

    def doubled(ds):
        import copy
        gps = next(d for d in ds if d.name == "vehicle_gps_position")
        other = copy.copy(gps)
        other.multi_id, other.msg_id = 1, max(d.msg_id for d in ds) + 1
        other.data = {k: v.copy() for k, v in gps.data.items()}
        return [*ds, other]
    log = open_ulog(_ulog(tmp_path, "gps01", doubled), UlogConfig(gps_instance=1))
    assert log.report.chosen["vehicle_gps_position"] == 1
    assert log.report.instances["vehicle_gps_position"] == (0, 1)
    assert log.report.dropped["vehicle_gps_position of other instances"] == log.report.used["vehicle_gps_position"]


@needs_logs
def test_the_shared_hardware_logs(tmp_path, capsys):
    # appended data sections, no GPS: every sensor_combined record, and one line why not replayed
    from pyulog import ULog
    appended = PX4 / "sample_appended_multiple.ulg"
    log = open_ulog(appended)
    assert log.report.used["sensor_combined"] == len(ULog(str(appended)).get_dataset("sensor_combined")
                                                     .data["timestamp"]) == 2373
    rc, _out, err = _run(capsys, "replay", str(appended), "-o", str(tmp_path / "a.mcap"), "--quiet")
    assert rc == 1 and err.count("\n") == 1 and "no GPS fixes" in err
    # the Cube Orange: EKF2 never had a global origin, the logger dropped data once
    small = open_ulog(PX4 / "sample_log_small.ulg")
    assert small.report.used["vehicle_gps_position"] == 32 and not small.references("EKF2")
    assert any("dropped data 1 times" in n for n in small.report.notes)
    # and the note says why, as its estimator_status does: EKF2 never fused GPS, two of its checks failing
    assert any("EKF2 never fused GPS (its GPS checks failed: horizontal error, speed error)" in n
               for n in small.report.notes)


def test_why_ekf2_had_no_global_position_is_read_from_its_status():
    t = np.arange(3) * 100_000
    common = {("sensor_combined", 0): {"timestamp": t}}
    fused = _fake({**common, ("estimator_status", 0): {"timestamp": t, "control_mode_flags": [3, 7, 7],
                                                       "gps_check_fail_flags": [1, 0, 0]}})
    assert _Importer(Path("x.ulg"), fused, UlogConfig()).ekf2_gps_use() == "; estimator_status: EKF2 fused GPS at times"
    never = _fake({**common, ("estimator_status", 0): {"timestamp": t, "control_mode_flags": [3, 3, 3],
                                                       "gps_check_fail_flags": [2, 0, 2 | 512]}})
    assert _Importer(Path("x.ulg"), never, UlogConfig()).ekf2_gps_use() == \
        "; estimator_status: EKF2 never fused GPS (its GPS checks failed: satellite count, vertical speed)"
    assert _Importer(Path("x.ulg"), _fake(common), UlogConfig()).ekf2_gps_use() == ""


def _fake(topics: dict, params=None):
    data = [types.SimpleNamespace(name=n, multi_id=i, data={k: np.asarray(v) for k, v in d.items()})
            for (n, i), d in topics.items()]
    return types.SimpleNamespace(data_list=data, initial_parameters=params or {}, changed_parameters=[],
                                 dropouts=[], logged_messages=[])


def test_zero_rows_and_parameters_that_are_not_numbers_are_notes():
    t = np.arange(4) * 4000
    sc = {"timestamp": t, **{f"gyro_rad[{i}]": np.zeros(4) for i in range(3)},
          **{f"accelerometer_m_s2[{i}]": np.full(4, -9.8) for i in range(3)}}
    empty = {"timestamp": np.array([], np.uint64), "lat": np.array([], np.int32)}
    fake = _fake({("sensor_combined", 0): sc, ("vehicle_gps_position", 0): empty,
                  ("vehicle_local_position", 0): {"timestamp": np.array([], np.uint64)}},
                 {"EKF2_GPS_DELAY": "1x0", "EKF2_MAG_DECL": 3.0})
    log = _Importer(Path("z.ulg"), fake, UlogConfig()).run()
    assert log.report.used == {"sensor_combined": 4}
    assert "vehicle_gps_position 0: no whole records: not used" in log.report.notes
    assert "1 parameter values are not numbers (damage): not used" in log.report.notes
    assert log.params == {"EKF2_MAG_DECL": 3.0}


def test_every_row_dropped_leaves_an_empty_topic_not_an_error():
    t = np.arange(3) * 4000
    sc = {"timestamp": t, **{f"gyro_rad[{i}]": np.full(3, np.nan) for i in range(3)},
          **{f"accelerometer_m_s2[{i}]": np.zeros(3) for i in range(3)}}
    lp = {"timestamp": t, **{k: np.zeros(3) for k in ("x", "y", "z", "ref_lat", "ref_lon", "ref_alt")},
          "xy_global": np.zeros(3, bool)}
    log = _Importer(Path("n.ulg"), _fake({("sensor_combined", 0): sc, ("vehicle_local_position", 0): lp}),
                    UlogConfig()).run()
    assert log.report.dropped["sensor_combined not finite"] == 3 and not list(log.samples())


@needs_logs
def test_counts_say_what_they_count(tmp_path, capsys):
    path = _ulog(tmp_path, "counts")
    rc, out, _err = _run(capsys, "replay", str(path), "-o", str(tmp_path / "r.mcap"), "--quiet")
    assert rc == 0
    first = out.splitlines()[0]
    assert "samples in (read from the log, not MAVLink)" in first and "messages out" in first
    assert "0 messages in" not in first
    rc, out, _err = _run(capsys, "convert", str(path), "-o", str(tmp_path / "c.mcap"))
    # the topics navsvc does not read are still written, and the summary says so
    assert "not read by navsvc:" in out and "written as logged, read or not:" in out
    assert "types not used" not in out


def test_a_report_names_its_clock():
    from navsvc.analysis.report import clock_of
    assert clock_of(1_710_773_350_354_000) == "UNIX time, the log's own clock"  # PX4 SITL's ULog
    assert clock_of(104_000_000) == "the autopilot's clock since boot"  # an ArduPilot .BIN


@needs_logs
def test_a_flipped_timestamp_is_dropped_and_counted(tmp_path, capsys):
    def flipped(ds):
        sc = next(d for d in ds if d.name == "sensor_combined")
        sc.data["timestamp"] = sc.data["timestamp"].copy()
        sc.data["timestamp"][100] |= np.uint64(1 << 62)  # one bit: 146,000 years later
        return ds
    path = _ulog(tmp_path, "flipped", flipped)
    log = open_ulog(path)
    assert log.report.dropped["sensor_combined with a time far from the log's (damage)"] == 1
    assert log.report.end_us - log.report.start_us < 5_000_000
    rc, _out, err = _run(capsys, "convert", str(path), "-o", str(tmp_path / "c.mcap"))
    assert rc == 0 and not err  # that record would not fit an MCAP's time


@needs_logs
def test_a_definition_declaring_more_than_the_file_holds_ends_it(tmp_path):
    # GIVEN a ULog whose first format message declares 65535 bytes, cut 66,000 bytes after it:
    # pyulog 1.3 alone steps through the rest a byte at a time and, once the 65535 bytes run
    # past the end, seeks back before where it started, for ever
    import signal
    from navsvc.bench.fuzz import _ulog_messages
    data = bytearray(_ulog(tmp_path, "whole").read_bytes())
    i = next(off for off, _size, typ in _ulog_messages(data) if typ == ord("F"))
    data[i:i + 2] = (0xFFFF).to_bytes(2, "little")
    bad = tmp_path / "bad.ulg"
    assert len(data) > i + 66_000
    bad.write_bytes(bytes(data[:i + 66_000]))

    def hang(*_):
        raise TimeoutError("open_ulog did not return")
    old = signal.signal(signal.SIGALRM, hang)
    signal.alarm(60)
    try:
        # WHEN it is imported THEN it is refused with one line, soon
        with pytest.raises(InputError, match="the file is damaged"):
            open_ulog(bad)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
