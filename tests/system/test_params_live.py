"""navsvc's parameters with pymavlink as a real ground station on loopback (GIVEN `navsvc run` with a
--config file and its output to a GCS, WHEN the GCS lists the parameters, sets one of the next
start and one in effect at once, THEN it gets every value, the echoes, the file holds the value,
and the attitude comes at the rate set)."""

import socket
import subprocess
import sys
import time
import tomllib

from pymavlink import mavutil

from navsvc.io import mavparams


def _port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


def _wait(gcs, kind, until, timeout=15.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = gcs.recv_match(type=kind, blocking=True, timeout=0.5)
        if m is not None and m.get_srcComponent() == 197 and until(m):
            return m
    return None


def test_a_ground_station_lists_sets_and_sees_attitude(tmp_path):
    port = _port()
    cfg = tmp_path / "navsvc.toml"
    cfg.write_text("# bench vehicle\n[filter.gps]\nlatency_s = 0.1\n")
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", dialect="common", source_system=255,
                                     source_component=190)
    nav = subprocess.Popen([sys.executable, "-m", "navsvc", "run", "--scenario", "survey", "--duration", "60",
                            "--out", f"udpout:127.0.0.1:{port}", "--no-log", "--quiet", "--config", str(cfg)],
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        assert _wait(gcs, "HEARTBEAT", lambda m: True, 60) is not None  # (a first run may compile)
        gcs.mav.param_request_list_send(1, 197)
        got = {}
        end = time.monotonic() + 10
        while time.monotonic() < end and len(got) < len(mavparams.PARAMS):
            m = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
            if m is not None and m.get_srcComponent() == 197:
                got[m.param_id] = m
        assert set(got) == {p.name for p in mavparams.PARAMS}
        assert abs(got["NS_GPS_LAG"].param_value - 0.1) < 1e-6
        gcs.mav.param_set_send(1, 197, b"NS_GPS_LAG", 0.25, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        echo = _wait(gcs, "PARAM_VALUE", lambda m: m.param_id == "NS_GPS_LAG")
        assert echo is not None and abs(echo.param_value - 0.25) < 1e-6
        assert tomllib.loads(cfg.read_text())["filter"]["gps"]["latency_s"] == 0.25
        assert cfg.read_text().startswith("# bench vehicle\n")
        gcs.mav.param_set_send(1, 197, b"NS_ATT_HZ", 20.0, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        first = _wait(gcs, "ATTITUDE", lambda m: True, 40)  # once aligned
        assert first is not None
        times = [first.time_boot_ms]
        while len(times) < 21:
            m = _wait(gcs, "ATTITUDE", lambda m: True, 5)
            assert m is not None
            times.append(m.time_boot_ms)
        # 20 Hz on the schedule's grid of sample time (the first one at once, off the grid)
        assert {b - a for a, b in zip(times[1:], times[2:])} == {50}
    finally:
        nav.terminate()
        err = nav.communicate(timeout=20)[1]
        gcs.close()
    assert "Traceback" not in err


def _lines_until(proc, wanted: str, timeout: float) -> str:
    """``proc``'s output (stdout, text) until a line holds ``wanted`` or ``timeout`` passed."""
    import threading
    lines, seen = [], threading.Event()

    def read():
        for line in proc.stdout:
            lines.append(line)
            if wanted in line:
                seen.set()

    threading.Thread(target=read, daemon=True).start()
    seen.wait(timeout)
    return "".join(lines)


def test_mavproxy_param_fetch_gets_every_parameter_without_an_ftp_timeout(tmp_path):
    pytest = __import__("pytest")
    pytest.importorskip("MAVProxy", reason="MAVProxy (in the test extra: pip install -e '.[test]')")
    import shutil
    exe = shutil.which("mavproxy.py") or pytest.skip("mavproxy.py not on PATH")
    # GIVEN navsvc sending (its first frame seen here: its start takes tens of seconds on a busy
    # machine, longer than MAVProxy's FTP retries of a request sent before anyone listened)
    port = _port()
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", port))
    probe.settimeout(180)
    nav = subprocess.Popen([sys.executable, "-m", "navsvc", "run", "--scenario", "survey", "--duration", "120",
                            "--out", f"udpout:127.0.0.1:{port}", "--no-log", "--quiet"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    mp = None
    try:
        probe.recv(2048)
        probe.close()
        # WHEN MAVProxy starts on that port and fetches the parameters
        mp = subprocess.Popen([sys.executable, exe, f"--master=udpin:127.0.0.1:{port}", "--non-interactive",
                               "--no-state", "--target-system=1", "--target-component=197", "--cmd=param fetch"],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path)
        out = _lines_until(mp, f"Received {len(mavparams.PARAMS)} parameters", 90)
    finally:
        nav.terminate()
        nav.wait(30)
        if mp is not None:
            mp.terminate()
            mp.wait(30)
    # THEN its FTP request is refused at once and it asks for the list, which comes whole
    assert "Detected vehicle 1:197" in out
    assert f"Received {len(mavparams.PARAMS)} parameters" in out
    assert "FTP: request timed out" not in out
