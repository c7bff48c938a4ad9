"""The deployment files (deploy/): the example configuration loads, the systemd unit's and the
container's command lines are ones navsvc takes, what the container file copies exists, and the
image builds and answers where a container builder runs (skipped elsewhere)."""

import re
import shlex
import shutil
import subprocess
from pathlib import Path

import pytest

from navsvc.cli import _parser, main
from navsvc.service import load_config

ROOT = Path(__file__).resolve().parents[2]
DEPLOY = ROOT / "deploy"


def test_the_example_configuration_loads_and_leaves_the_vehicles_own_settings_to_it(capsys):
    cfg = load_config(str(DEPLOY / "navsvc.toml"))
    assert cfg.log.compression == "zstd" and cfg.codec.own_compid == 197
    assert cfg.codec.realtime_priority > 0 and "CAP_SYS_NICE" in _unit()["AmbientCapabilities"][0]
    from navsvc.service import explicit_keys
    # the lag and the antenna are left to the vehicle's parameters (a key given would win over them)
    assert not {"filter.gps.latency_s", "filter.gps.lever_arm_b"} & explicit_keys(str(DEPLOY / "navsvc.toml"), [])
    assert main(["config", "--config", str(DEPLOY / "navsvc.toml")]) == 0


def _unit() -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for line in (DEPLOY / "navsvc.service").read_text().splitlines():
        if "=" in line and not line.startswith(("#", "[")):
            k, _, v = line.partition("=")
            out.setdefault(k.strip(), []).append(v.strip())
    return out


def _navsvc_args(command: str, env: dict[str, str]) -> list[str]:
    words = shlex.split(re.sub(r"\$\{(\w+)\}", lambda m: env[m.group(1)], command))
    assert words[0].endswith("/navsvc")
    return words[1:]


def test_the_systemd_units_commands_are_navsvcs():
    unit = _unit()
    env = dict(e.split("=", 1) for e in unit["Environment"])
    run = _parser().parse_args(_navsvc_args(unit["ExecStart"][0], env))
    assert run.command == "run" and run.config == "/etc/navsvc/navsvc.toml" and run.source == "/dev/ttyACM0,921600"
    assert run.out == ["udpout:127.0.0.1:14550"] and run.quiet
    pre = _parser().parse_args(_navsvc_args(unit["ExecStartPre"][0], env))
    assert pre.command == "warm-up" and pre.config == run.config
    assert unit["KillSignal"] == ["SIGTERM"] and "/etc/navsvc" in unit["ReadWritePaths"][0]


def test_systemd_analyze_verifies_the_unit(tmp_path):
    tool = shutil.which("systemd-analyze") or pytest.skip("systemd-analyze not installed")
    unit = tmp_path / "navsvc.service"
    unit.write_text((DEPLOY / "navsvc.service").read_text().replace("/opt/navsvc/bin/navsvc", "/bin/true"))
    r = subprocess.run([tool, "verify", str(unit)], capture_output=True, text=True, timeout=60)
    # (a machine without a running systemd may add lines of its own: none may be about the unit)
    assert [line for line in r.stderr.splitlines() if "navsvc.service" in line] == [], r.stderr


def _containerfile() -> list[tuple[str, str]]:
    text = (DEPLOY / "Containerfile").read_text().replace("\\\n", " ")
    return [tuple(line.split(None, 1)) for line in text.splitlines() if line.strip() and not line.startswith("#")]


def test_the_container_copies_what_exists_and_runs_a_command_navsvc_takes():
    import json
    steps = _containerfile()
    for op, arg in steps:
        if op == "COPY":
            *sources, _dest = arg.split()
            for s in sources:
                assert (ROOT / s).exists(), f"COPY {s}: no such path in the repository"
    entry = json.loads(next(a for op, a in steps if op == "ENTRYPOINT"))
    cmd = json.loads(next(a for op, a in steps if op == "CMD"))
    args = _parser().parse_args(entry[1:] + cmd)
    assert entry[0] == "navsvc" and args.command == "run" and args.source == "udpin:0.0.0.0:14550"
    assert any(op == "RUN" and "navsvc warm-up" in a for op, a in steps)  # the kernels are in the image


def _builder() -> str | None:
    for tool in ("docker", "podman"):
        exe = shutil.which(tool)
        if exe and subprocess.run([exe, "info"], capture_output=True, timeout=30).returncode == 0:
            return exe
    return None


def test_the_image_builds_and_starts():
    exe = _builder() or pytest.skip("no container builder running here (docker or podman)")
    tag = "navsvc-test:deploy"
    subprocess.run([exe, "build", "-f", "deploy/Containerfile", "-t", tag, "."], cwd=ROOT, check=True, timeout=1800)
    r = subprocess.run([exe, "run", "--rm", "--entrypoint", "navsvc", tag, "config"], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0 and "[codec]" in r.stdout


def test_warm_up_prepares_the_kernels_ahead_of_a_run(capsys):
    assert main(["warm-up", "--config", str(DEPLOY / "navsvc.toml")]) == 0
    err = capsys.readouterr().err
    assert err.startswith("navsvc: kernels ready in ") and "aided reached" in err
