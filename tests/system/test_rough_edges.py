"""What a new user trips on, each said in one line with the right exit code (GIVEN the mistake WHEN
the command runs THEN one line that names it, and nothing left behind)."""

import random
import socket

import pytest

from navsvc.cli import main
from navsvc.io.mcaplog import McapLogger


def _free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


def _lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith("navsvc:")]


def test_a_silent_link_says_nothing_was_received_not_that_a_file_was_empty(capsys):
    src = f"udpin:127.0.0.1:{_free_udp_port()}"
    assert main(["run", "--source", src, "--duration", "1", "--no-log", "--quiet"]) == 1
    (line,) = _lines(capsys.readouterr().err)
    assert line.startswith(f"navsvc: {src}: no MAVLink frames received in 1 s") and "in it" not in line


def test_a_tlog_of_junk_is_said_once_and_leaves_no_empty_log(tmp_path, capsys):
    junk = tmp_path / "junk.tlog"
    junk.write_bytes(random.Random(1).randbytes(3000))
    out = tmp_path / "out.mcap"
    assert main(["replay", str(junk), "-o", str(out), "--quiet"]) == 1
    cap = capsys.readouterr()
    assert cap.out == ""  # no summary of nothing
    (line,) = _lines(cap.err)
    assert "no MAVLink frames received in it to replay (rejected: " in line
    assert "a replay's own output log" not in line  # that hint is for an MCAP
    assert not out.exists()


def test_a_report_of_an_empty_log_fails(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    empty = tmp_path / "empty.mcap"
    with McapLogger(empty, {}):
        pass
    assert main(["report", str(empty), "-o", str(tmp_path / "rep")]) == 1
    (line,) = _lines(capsys.readouterr().err)
    assert "nothing to report" in line and "an empty report is in" in line
    assert (tmp_path / "rep" / "summary.json").exists()  # what the log holds, said there too


@pytest.mark.parametrize("out", ["udpout:127.0.0.1:0", "tcp:127.0.0.1:0"])
def test_port_zero_is_no_destination(out, capsys):
    assert main(["run", "--out", out, "--duration", "1", "--no-log", "--quiet"]) == 2
    (line,) = _lines(capsys.readouterr().err)
    assert "port 0 is not a destination" in line


def test_a_baudrate_with_no_serial_link_is_said(capsys):
    src = f"udpin:127.0.0.1:{_free_udp_port()}"
    assert main(["run", "--source", src, "--baudrate", "57600", "--duration", "1", "--no-log", "--quiet"]) == 2
    (line,) = _lines(capsys.readouterr().err)
    assert line.startswith("navsvc: --baudrate 57600: no serial link takes it") and src in line


def test_bench_help_describes_every_benchmark_and_seeds(capsys):
    from navsvc.bench import BENCHMARKS
    with pytest.raises(SystemExit):
        main(["bench", "--help"])
    text = capsys.readouterr().out
    for name, what in BENCHMARKS.items():
        assert f"  {name:<10} {what}" in text
    assert "--seeds SEEDS         paper, scenarios: seeds per row" in text
