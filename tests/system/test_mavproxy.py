"""MAVProxy as a real peer of navsvc on loopback (GIVEN MAVProxy listening for a vehicle, WHEN
navsvc runs with its output there, THEN MAVProxy detects the component, shows its STATUSTEXT, and
forwards the origin navsvc sends when asked through it)."""

import math
import shutil
import socket
import subprocess
import sys
import time

import pytest

pytest.importorskip("MAVProxy", reason="MAVProxy (in the test extra: pip install -e '.[test]')")

from pymavlink import mavutil  # noqa: E402


def _port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


def test_mavproxy_sees_the_component_its_statustext_and_the_origin_on_request(tmp_path):
    master, fwd = _port(), _port()
    exe = shutil.which("mavproxy.py") or pytest.skip("mavproxy.py not on PATH")
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{fwd}", dialect="common", source_system=255,
                                     source_component=190)
    mp = subprocess.Popen([sys.executable, exe, f"--master=udpin:127.0.0.1:{master}", f"--out=udpout:127.0.0.1:{fwd}",
                           "--non-interactive", "--no-state", "--target-system=1", "--target-component=197"],
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path)
    nav = None
    try:
        time.sleep(3.0)  # MAVProxy's start-up
        nav = subprocess.Popen([sys.executable, "-m", "navsvc", "run", "--scenario", "survey", "--duration", "30",
                                "--out", f"udpout:127.0.0.1:{master}", "--no-log", "--quiet",
                                "--set", "codec.origin_interval_s=0"], stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
        seen: dict[str, list] = {}
        asked_at = None
        end = time.monotonic() + 40
        while time.monotonic() < end:
            m = gcs.recv_match(blocking=True, timeout=0.5)
            if m is None or m.get_srcComponent() != 197:
                continue
            t = m.get_type()
            seen.setdefault(t, []).append((time.monotonic(), m))
            if t == "GPS_GLOBAL_ORIGIN" and asked_at is None:  # the one sent at alignment: now ask for it
                asked_at = time.monotonic()
                gcs.mav.command_long_send(1, 197, mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 49, 0, 0, 0, 0, 0, 0)
            if asked_at is not None and len(seen.get("GPS_GLOBAL_ORIGIN", [])) >= 2:
                break
        acks = [m for _, m in seen.get("COMMAND_ACK", []) if m.command == mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE]
        assert acks and acks[0].result == 0 and acks[0].target_system == 255
        (t1, o1), (t2, o2) = seen["GPS_GLOBAL_ORIGIN"][:2]
        assert o2.latitude == o1.latitude and t2 - asked_at < 1.0
        assert any("aligned" in m.text for _, m in seen.get("STATUSTEXT", []))
    finally:
        for p in (nav, mp):
            if p is not None:
                p.terminate()
        out = mp.communicate(timeout=20)[0]
        if nav is not None:
            nav.wait(10)
        gcs.close()
    assert "Detected vehicle 1:197" in out
    assert "AP: aligned" in out  # MAVProxy's console shows our STATUSTEXT


def test_the_emitter_through_mavproxy_is_navigated(tmp_path):
    # GIVEN the emitter as a vehicle whose link MAVProxy holds (its master), MAVProxy forwarding
    # the vehicle's stream to navsvc, with its own GCS heartbeats and stream requests in it
    vehicle, to_nav, to_gcs = _port(), _port(), _port()
    exe = shutil.which("mavproxy.py") or pytest.skip("mavproxy.py not on PATH")
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{to_gcs}", dialect="common", source_system=255,
                                     source_component=190)
    mp = subprocess.Popen([sys.executable, exe, f"--master=udpin:127.0.0.1:{vehicle}", f"--out=udpout:127.0.0.1:{to_nav}",
                           "--non-interactive", "--no-state"],
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path)
    procs = [mp]
    try:
        time.sleep(3.0)  # MAVProxy's start-up
        procs.append(subprocess.Popen([sys.executable, "-m", "navsvc", "run", "--source", f"udpin:127.0.0.1:{to_nav}",
                                       "--out", f"udpout:127.0.0.1:{to_gcs}", "--no-log", "--quiet",
                                       "--duration", "30"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        procs.append(subprocess.Popen([sys.executable, "-m", "navsvc", "sim", "--scenario", "survey", "--duration", "40",
                                       "--out", f"udpout:127.0.0.1:{vehicle}", "--quiet"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        # WHEN navsvc has run on it for a while
        positions, aided = [], []
        end = time.monotonic() + 45
        while time.monotonic() < end and len(positions) < 50:
            m = gcs.recv_match(type=["LOCAL_POSITION_NED", "ESTIMATOR_STATUS"], blocking=True, timeout=0.5)
            if m is None or m.get_srcComponent() != 197:
                continue
            if m.get_type() == "LOCAL_POSITION_NED":
                positions.append(m)
            elif m.flags & mavutil.mavlink.ESTIMATOR_POS_HORIZ_ABS:
                aided.append(m)
        # THEN it aligned on the forwarded stream and sends GPS-aided positions (the survey flies
        # at some 20 m/s: speed is the check that the forwarded samples are the vehicle's)
        assert len(positions) >= 50 and aided
        assert aided[-1].pos_horiz_accuracy < 5.0
        assert max(math.hypot(p.vx, p.vy) for p in positions) > 5.0
    finally:
        for p in reversed(procs):
            p.terminate()
        mp.communicate(timeout=20)
        for p in procs[1:]:
            p.wait(10)
        gcs.close()


def test_a_vehicle_that_obeys_mavproxys_stream_requests_is_asked_again_at_once(tmp_path):
    # GIVEN an ArduPilot flight played as a vehicle that obeys stream requests (25 Hz IMU, its
    # log's), behind MAVProxy, which asks it for everything at 4 Hz (its default --streamrate)
    # every 15 s
    from navsvc.bench.real import data_folder
    from navsvc.service import load_config, run
    flight = data_folder() / "ardupilot-sitl" / "00000004.BIN"
    if not flight.exists():
        pytest.skip(f"shared logs not at {flight.parent}")
    vehicle, to_nav = _port(), _port()
    exe = shutil.which("mavproxy.py") or pytest.skip("mavproxy.py not on PATH")
    mp = subprocess.Popen([sys.executable, exe, f"--master=udpin:127.0.0.1:{vehicle}", f"--out=udpout:127.0.0.1:{to_nav}",
                           "--non-interactive", "--no-state"],
                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tmp_path)
    procs = [mp]
    try:
        time.sleep(3.0)  # MAVProxy's start-up
        procs.append(subprocess.Popen([sys.executable, "-m", "navsvc", "sim", "--from", str(flight), "--autopilot",
                                       "ardupilot", "--out", f"udpout:127.0.0.1:{vehicle}", "--quiet"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        # WHEN navsvc runs on MAVProxy's output for 32 s of data
        s = run(load_config(None, ["codec.request_imu_hz=25"]), source=f"udpin:127.0.0.1:{to_nav}",
                duration_s=32, quiet=True, log=None)
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            p.wait(10)
    # THEN each pull-down was asked back at once: the IMU within 10 % of its 25 Hz (direct: 1,034
    # in 40 s; MAVProxy asks twice in 32 s, and each costs the first 240 ms step)
    assert s["stream_reasserted"] >= 1
    assert s["received"]["RAW_IMU"] >= 0.9 * 25 * 32
    # AND the bridged gaps cost no reset and no time in prediction (before the bridge's noise, 3
    # runs of 7 reset after a gap in a roll)
    assert "reset" not in s["fixes"] and "PREDICTION" not in s["mode_time_s"]
