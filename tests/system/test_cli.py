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


@pytest.fixture
def odd_files(tmp_path):
    binary = tmp_path / "blob.toml"
    binary.write_bytes(bytes(range(256)) * 4)
    folder = tmp_path / "folder.toml"
    folder.mkdir()
    empty = tmp_path / "empty.tlog"
    empty.write_bytes(b"")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(os.urandom(4096))
    return {"binary": str(binary), "folder": str(folder), "empty": str(empty), "junk": str(junk),
            "bin": str(tmp_path / "FLIGHT.BIN")}


@pytest.mark.parametrize("argv,code,message", [
    (["run", "--config", "{binary}", "--no-log"], 2, "not a TOML file"),
    (["run", "--config", "{folder}", "--no-log"], 2, "is a directory"),
    (["run", "--scenario", "{binary}", "--no-log", "--quiet"], 2, "not a TOML file"),
    (["run", "--source", "{bin}", "--no-log", "--quiet"], 2, "use navsvc replay"),
    (["run", "--duration", "nan"], 2, "--duration"),
    (["run", "--duration", "-5"], 2, "--duration"),
    (["run", "--set", "filter.gps.lever_arm_b=[nan, 0, 0]"], 2, "filter.gps.lever_arm_b"),
    (["config", "--set", "codec.signing_key=abc"], 2, "signing_key"),
    (["config", "--config", "{binary}"], 2, "not a TOML file"),
    (["run", "--source", "{empty}", "--no-log", "--quiet", "--fast"], 1, "no MAVLink frames"),
    (["run", "--source", "{junk}", "--no-log", "--quiet", "--fast"], 1, "not an MCAP file"),
    (["replay", "{empty}", "-o", "{folder}/x.mcap", "--quiet"], 1, "no MAVLink frames"),
    (["replay", "{junk}", "-o", "{folder}/y.mcap", "--quiet"], 1, "not an MCAP file"),
])
def test_each_error_is_one_line_with_its_exit_code(odd_files, argv, code, message, capsys):
    # GIVEN a file or value of the wrong kind WHEN the command runs THEN one line, exit 2 for
    # usage and 1 for what fails while running
    argv = [a.format(**odd_files) for a in argv]
    try:
        got = main(argv)
    except SystemExit as e:
        got = e.code
    assert got == code
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("navsvc:")]
    assert len(err) == 1 and message in err[0], err


def test_a_duration_longer_than_the_scenario_is_said_in_one_line():
    # GIVEN the survey scenario WHEN --duration asks for more THEN its own length is used, and said
    from navsvc.service import _scenario_length
    length = load_scenario("survey").duration_s
    used, note = _scenario_length("survey", length + 100.0)
    assert used == length and note == (f"--duration {length + 100:g} s is longer than scenario survey "
                                       f"({length:g} s): running {length:g} s")
    assert _scenario_length("survey", 5.0) == (5.0, None)


class _FakeBackground:
    def __init__(self, config, say):
        self.closed = False

    def close(self):
        self.closed = True


def _cold_cache(monkeypatch, calls: list):
    """Kernels not in numba's cache (a first run on an install): the background compile faked."""
    import navsvc.warmup

    def cold(config):
        calls.append(config)
        return False

    started = []
    monkeypatch.setattr(navsvc.warmup, "load_cached", cold)
    monkeypatch.setattr(navsvc.warmup, "compile_in_background",
                        lambda config, say: started.append(_FakeBackground(config, say)) or started[-1])
    return started


def test_a_first_start_compiles_in_the_background_and_says_so_once(monkeypatch, capsys):
    # GIVEN kernels that are not in the cache yet (a first run on an install)
    calls = []
    started = _cold_cache(monkeypatch, calls)
    # WHEN the service starts THEN it runs at once, says once why it is slower for a while, and
    # ends the background compile with the run
    run(load_config(None, []), source="sim", scenario="survey", log=None, duration_s=0.5, fast=True)
    err = capsys.readouterr().err
    assert calls and err.count("compiling the filter's kernels in the background") == 1
    assert len(started) == 1 and started[0].closed
    # and --quiet keeps it quiet
    run(load_config(None, []), source="sim", scenario="survey", log=None, duration_s=0.5, fast=True, quiet=True)
    assert "compiling" not in capsys.readouterr().err and started[-1].closed


def test_a_start_refused_at_an_output_link_ends_the_background_compile_and_closes_what_it_opened(monkeypatch):
    # GIVEN kernels not in the cache (the background compile faked: the real one swaps every kernel
    # for its Python in this process) and a source link, one output link that opens and one refused
    from navsvc.errors import ConnectionStringError
    import navsvc.service
    started = _cold_cache(monkeypatch, [])
    opened = []

    def open_link(connection, baud=None):
        if connection.endswith(":0"):
            raise ConnectionStringError(f"{connection}: port 0 is not a destination")
        opened.append(MemoryLink([]))
        return opened[-1]

    monkeypatch.setattr(navsvc.service, "open_link", open_link)
    source = MemoryLink([])
    # WHEN the run starts THEN it is refused, and the compile (with its swap) and every link are closed
    with pytest.raises(ConnectionStringError):
        run(load_config(None, []), in_link=source, outputs=["udpout:127.0.0.1:14550", "udpout:127.0.0.1:0"],
            log=None, duration_s=0.5, fast=True, quiet=True)
    assert len(started) == 1 and started[0].closed
    assert len(opened) == 1 and opened[0].closed and source.closed


def test_a_wrong_scenario_is_said_before_the_kernels_are_prepared(monkeypatch, capsys):
    calls = []
    _cold_cache(monkeypatch, calls)
    assert main(["run", "--scenario", "no-such-scenario", "--no-log"]) == 2
    err = capsys.readouterr().err.strip()
    assert not calls and "unknown scenario" in err and len(err.splitlines()) == 1


def test_the_live_loop_runs_at_the_real_time_priority_asked_and_says_when_it_may_not(monkeypatch, capsys):
    # GIVEN codec.realtime_priority 40 and a thread's policy calls that record (the suite does
    # not change its own scheduling)
    from navsvc.service import _loop_scheduling
    calls = []
    monkeypatch.setattr(os, "sched_getscheduler", lambda pid: 0)
    monkeypatch.setattr(os, "sched_getparam", lambda pid: os.sched_param(0))
    monkeypatch.setattr(os, "sched_setscheduler", lambda pid, policy, param: calls.append((policy, param[0])))
    codec = load_config(None, ["codec.realtime_priority=40", "codec.switch_interval_ms=20"]).codec
    before = sys.getswitchinterval()
    # WHEN the loop runs THEN under SCHED_FIFO 40 and that switch interval, and as before afterwards
    notes = []
    with _loop_scheduling(codec, notes, quiet=False):
        assert calls == [(os.SCHED_FIFO, 40)] and sys.getswitchinterval() == 0.02
    assert calls[-1] == (0, 0) and sys.getswitchinterval() == before and not notes

    # and where it is not permitted: said once, in the summary's notes too, the loop run as usual
    def refused(pid, policy, param):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refused)
    with _loop_scheduling(codec, notes, quiet=False):
        pass
    (line,) = [x for x in capsys.readouterr().err.splitlines() if x.startswith("navsvc:")]
    assert "codec.realtime_priority 40: not applied (Operation not permitted; needs CAP_SYS_NICE)" in line
    assert notes == [line.removeprefix("navsvc: ")]
