"""navsvc sim / navsvc scenarios, the sinks and the pacer."""

import re
import socket

import pytest
from pymavlink import mavutil

from navsvc.cli import main
from navsvc.io.mcapread import LogReader
from navsvc.io.tlog import read_tlog
from sitl.emitter import START_US, UNIX_EPOCH_AT_BOOT_US, Emitter
from sitl.outputs import Pacer, open_sink, pump
from sitl.scenario import load_scenario


def test_scenarios_lists_every_builtin_one_line_each(capsys):
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    names = [ln.split()[0] for ln in lines]
    assert {"paper", "survey", "multirotor", "drive"} <= set(names) and all(len(ln.split()) > 3 for ln in lines)


def test_sim_to_mcap_writes_exactly_the_emitters_frames(tmp_path):
    out = tmp_path / "s.mcap"
    assert main(["sim", "--scenario", "survey", "--duration", "5", "--seed", "4", "--fast", "--quiet",
                 "--imu", "highres", "--out", str(out)]) == 0
    got = [(t, f) for t, link, f in LogReader(out).raw_frames()]
    want = list(Emitter(load_scenario("survey", {"duration_s": 5}), seed=4, imu_msg="highres").frames())
    assert got == want and len(got) > 2000
    # the IMU's true biases, once a second, for navsvc report
    biases = list(LogReader(out).messages(["/truth/biases"]))
    em = Emitter(load_scenario("survey", {"duration_s": 5}), seed=4)
    assert [t for _, t, _ in biases] == [START_US + k * 1_000_000 for k in range(6)]
    assert biases[2][2]["gyro_bias_b"] == pytest.approx(em.imu.errors.gyro_bias_b[400].tolist(), rel=1e-12)


def test_sim_overrides_and_ids(tmp_path):
    out = tmp_path / "o.mcap"
    assert main(["sim", "--scenario", "survey", "--set", "gnss.rate_hz=1", "--set", "imu.profile=ideal",
                 "--duration", "3", "--sysid", "7", "--compid", "2", "--fast", "--quiet", "--out", str(out)]) == 0
    got = [f for _, _, f in LogReader(out).raw_frames()]
    sc = load_scenario("survey", {"duration_s": 3, "gnss.rate_hz": 1, "imu.profile": "ideal"})
    assert got == [f for _, f in Emitter(sc, sysid=7, compid=2).frames()]
    assert main(["sim", "--scenario", "survey", "--set", "gnss.rate_hz=-1", "--fast", "--out", str(out)]) == 2


def test_sim_to_tlog_is_stamped_with_the_boot_epoch(tmp_path):
    out = tmp_path / "p.tlog"
    assert main(["sim", "--scenario", "paper", "--duration", "2", "--fast", "--quiet", "--out", str(out)]) == 0
    got = list(read_tlog(out))
    want = list(Emitter(load_scenario("paper", {"duration_s": 2})).frames())
    assert [(t - UNIX_EPOCH_AT_BOOT_US, f) for t, f in got] == want


def test_sim_to_a_plain_file_writes_bare_frames_pymavlink_reads(tmp_path):
    out = tmp_path / "flight.mav"
    assert main(["sim", "--scenario", "paper", "--duration", "1", "--fast", "--quiet", "--out", str(out)]) == 0
    want = list(Emitter(load_scenario("paper", {"duration_s": 1})).frames())
    assert out.read_bytes() == b"".join(f for _, f in want)
    conn = mavutil.mavlink_connection(str(out), notimestamps=True, dialect="common")
    n = 0
    while conn.recv_match() is not None:
        n += 1
    conn.close()
    assert n == len(want)


@pytest.mark.parametrize("argv,match", [
    (["sim", "--scenario", "nope", "--fast", "--out", "x.mcap"], "unknown scenario 'nope'"),
    (["sim", "--scenario", "survey", "--duration", "-3", "--fast", "--out", "x.mcap"],
     r"trajectory\.duration_s = -3\.0: out of range"),
])
def test_bad_sim_arguments_exit_2_with_one_line(capsys, argv, match, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and re.search(match, err)


def _free_udp_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_udpout_reaches_a_pymavlink_listener():
    port = _free_udp_port()
    rx = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", dialect="common")
    try:
        em = Emitter(load_scenario("survey", {"duration_s": 0.5}), sysid=9)
        frames = list(em.frames())
        got = []
        with open_sink(f"udpout:127.0.0.1:{port}", sysid=9) as sink:
            for t, f in frames:
                sink.write(t, f)
                while (m := rx.recv_match(blocking=False)) is not None:
                    got.append(m)
        for _ in range(200):
            m = rx.recv_match(blocking=True, timeout=0.05)
            if m is None:
                break
            got.append(m)
    finally:
        rx.close()
    types = {m.get_type() for m in got}
    assert {"HEARTBEAT", "RAW_IMU", "GPS_RAW_INT", "SIM_STATE", "SYSTEM_TIME"} <= types
    assert len(got) >= 0.9 * len(frames) and all(m.get_srcSystem() == 9 for m in got)
    gps = next(m for m in got if m.get_type() == "GPS_RAW_INT")
    assert gps.h_acc > 0 and gps.v_acc > 0 and gps.vel_acc > 0  # MAVLink 2 extensions arrived


def test_pacer_sleeps_until_the_simulated_time_has_passed():
    now = [100.0]
    slept = []

    def sleep(s):
        slept.append(s)
        now[0] += s

    p = Pacer(clock=lambda: now[0], sleep=sleep)
    n = pump([(1_000_000, b"a"), (1_000_000, b"b"), (1_500_000, b"c"), (1_500_500, b"d"), (3_000_000, b"e")],
             _ListSink(), p)
    assert n == 5 and slept == pytest.approx([0.5, 1.5])  # 0.5 ms steps are not worth a sleep


class _ListSink:
    def __init__(self):
        self.frames = []

    def write(self, t, f):
        self.frames.append((t, f))
