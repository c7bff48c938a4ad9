"""The command line as a user meets it: exit codes, one clear line, clean stop, bad input counted."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from navsvc.cli import main
from navsvc.io.links import MemoryLink
from navsvc.io.mcapread import LogReader
from navsvc.service import load_config, run
from sitl.emitter import Emitter
from sitl.scenario import load_scenario


@pytest.mark.parametrize("argv,message", [
    (["run", "--bogus"], "unrecognized arguments: --bogus"),
    (["run", "--set", "filter.gps.timeout_s=-1"], "filter.gps.timeout_s = -1: out of range"),
    (["run", "--set", "filter.nope=1"], "unknown field 'filter.nope'"),
    (["run", "--scenario", "no-such-scenario", "--no-log"], "unknown scenario"),
    (["replay", "missing.mcap"], "no such file"),
])
def test_bad_usage_exits_2_with_one_line(argv, message, capsys):
    with pytest.raises(SystemExit) as e:
        code = main(argv)
        raise SystemExit(code)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_a_port_already_in_use_is_a_runtime_failure_exit_1(capsys):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    try:
        assert main(["run", "--source", f"udpin:127.0.0.1:{port}", "--no-log", "--quiet"]) == 1
    finally:
        s.close()
    assert "port already in use" in capsys.readouterr().err


def test_sigterm_stops_cleanly_with_the_log_closed_and_counts_printed(tmp_path):
    log = tmp_path / "run.mcap"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen([sys.executable, "-m", "navsvc", "run", "--log", str(log), "--duration", "120"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (log.exists() and log.stat().st_size > 50_000):
            time.sleep(0.2)
        p.send_signal(signal.SIGTERM)
        out, err = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == 0, err
    assert "messages in" in out and "log:" in out
    r = LogReader(log)
    assert r.complete and r.topics().get("/navsvc/summary") == 1


def test_garbage_between_frames_is_counted_and_navigation_goes_on(tmp_path):
    em = Emitter(load_scenario("survey", {"duration_s": 40.0}), seed=2)
    chunks = []
    for i, (_, f) in enumerate(em.frames()):
        if i % 50 == 0:
            chunks.append(b"\xfd\x09garbage\xfe")  # a magic byte with junk after it
        if i % 333 == 0:
            f = f[:-1] + bytes([f[-1] ^ 0xFF])  # a bad CRC
        chunks.append(f)
    summary = run(load_config(), in_link=MemoryLink(chunks), out_links=[], log=str(tmp_path / "g.mcap"),
                  quiet=True)
    assert summary["rejected"].get("bad_crc", 0) >= 20
    assert summary["rejected"].get("garbage", 0) > 0
    assert summary["vs_truth"]["horiz_rms_m"] < 3.0
    counts = [m for _, _, m in LogReader(tmp_path / "g.mcap").messages(["/navsvc/rejections"])]
    assert counts and counts[-1].get("bad_crc", 0) >= 20


def test_a_recorded_log_is_a_source_too(tmp_path):
    from pathlib import Path
    golden = Path(__file__).resolve().parents[1] / "golden" / "survey-30s.mcap"
    summary = run(load_config(), source=str(golden), log=str(tmp_path / "again.mcap"), fast=True, quiet=True)
    assert summary["fixes"]["accepted"] > 100
    assert summary["vs_truth"]["horiz_rms_m"] < 3.0
