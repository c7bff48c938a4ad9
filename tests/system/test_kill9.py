"""kill -9 of a live run (issue 27): what the log holds against what the run had sent.

GIVEN ``navsvc run`` with its log, sending LOCAL_POSITION_NED to us, WHEN it is killed with
SIGKILL (no handler runs), THEN the log (a truncated MCAP, read as such) holds the solutions up
to at most ``log.flush_interval_s`` (0.1 s) of data before the newest position it sent.
"""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time

from pymavlink import mavutil

from navsvc.io.mcapread import LogReader


def _port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_kill_9_of_a_live_run_loses_at_most_a_tenth_of_a_second_of_its_log(tmp_path):
    log, port = tmp_path / "run.mcap", _port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", dialect="common")
    p = subprocess.Popen([sys.executable, "-m", "navsvc", "run", "--log", str(log), "--duration", "120", "--quiet",
                          "--out", f"udpout:127.0.0.1:{port}"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    sent_ms = []
    try:
        end = time.monotonic() + 60
        while time.monotonic() < end and len(sent_ms) < 150:  # 3 s of positions at 50 Hz
            m = gcs.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.5)
            if m is not None:
                sent_ms.append(m.time_boot_ms)
        # WHEN it is killed just after a position came
        while (m := gcs.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.5)) is None:
            pass
        p.send_signal(signal.SIGKILL)
        sent_ms.append(m.time_boot_ms)
        p.wait(10)
    finally:
        p.kill()
        gcs.close()
    assert len(sent_ms) > 150
    reader = LogReader(log)
    assert not reader.complete
    logged = [t for _, t, _ in reader.messages(["/navsvc/solution"])]
    # THEN what the log lacks of what was sent is at most 0.1 s of data (and 1 ms of rounding)
    lost_s = (sent_ms[-1] - logged[-1] // 1000) / 1e3
    assert logged and lost_s <= 0.1 + 1e-3, lost_s
