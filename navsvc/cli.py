"""The command line. Thin: parses, calls the owner of each command, maps errors to exit codes.

Exit codes: 0 done, 1 failed while running, 2 bad usage or configuration
(one clear line on stderr), 130 interrupted.
"""

from __future__ import annotations

import argparse
import sys

from . import __version__
from .errors import NavsvcError


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one clear line, exit 2
        self.exit(2, f"navsvc: {message}\n")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="navsvc", description="GNSS/INS navigation service (cascade INS/DGPS Kalman filter)")
    p.add_argument("--version", action="version", version=f"navsvc {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    run = sub.add_parser("run", help="run the service (default source: the built-in emitter)")
    run.add_argument("--source", default="sim", help="sim | pymavlink connection (udpin:0.0.0.0:14550) | FILE (.mcap, .tlog)")
    run.add_argument("--scenario", default="survey", help="emitter scenario NAME or FILE.toml (with --source sim)")
    run.add_argument("--seed", type=int, default=1, help="emitter seed (with --source sim)")
    run.add_argument("--out", action="append", default=[], help="pymavlink connection to send the output to (repeatable)")
    run.add_argument("--log", default="logs", help="log folder or FILE.mcap (default: logs/)")
    run.add_argument("--no-log", action="store_true", help="do not write an MCAP log")
    run.add_argument("--config", help="FILE.toml")
    run.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override one configuration field")
    run.add_argument("--duration", type=float, help="stop after S seconds of data")
    run.add_argument("--fast", action="store_true", help="do not pace the emitter in real time")
    run.add_argument("--quiet", action="store_true", help="no live status line")

    sim = sub.add_parser("sim", help="run the synthetic vehicle emitter on its own")
    sim.add_argument("--scenario", default="survey", help="NAME or FILE.toml")
    sim.add_argument("--seed", type=int, default=1)
    sim.add_argument("--duration", type=float)
    sim.add_argument("--out", default="udpout:127.0.0.1:14550", help="pymavlink connection or FILE.mcap / FILE.tlog")
    sim.add_argument("--fast", action="store_true", help="as fast as possible instead of real time")
    sim.add_argument("--imu", choices=("raw", "highres", "scaled"), help="IMU message (default: the scenario's)")
    sim.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                     help="override one scenario field (gnss.rate_hz=1)")
    sim.add_argument("--sysid", type=int, default=1, help="MAVLink system id")
    sim.add_argument("--compid", type=int, default=1, help="MAVLink component id")
    sim.add_argument("--quiet", action="store_true")
    sim.add_argument("--from", dest="from_log", metavar="LOG",
                     help="play a recorded flight (.BIN, .tlog) as a live vehicle that answers requests")
    sim.add_argument("--autopilot", choices=("generic", "ardupilot", "px4"), default="generic",
                     help="with --from: what the vehicle says it is (ardupilot: no IMU until asked)")
    sim.add_argument("--speed", type=float, default=1.0, help="with --from: play this many times real time")

    sub.add_parser("scenarios", help="list the built-in emitter scenarios")

    cfg = sub.add_parser("config", help="print the configuration (defaults, or a file with overrides) as TOML")
    cfg.add_argument("--config", help="FILE.toml to check and print")
    cfg.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")

    rep = sub.add_parser("replay", help="re-run the filter on a log (.mcap, .tlog, .BIN)")
    rep.add_argument("log")
    rep.add_argument("-o", "--output", help="output MCAP (default: beside the input, *-replay.mcap)")
    rep.add_argument("--config", help="FILE.toml")
    rep.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    rep.add_argument("--realtime", action="store_true", help="pace the replay in real time")
    rep.add_argument("--out", action="append", default=[], help="re-emit the solution over MAVLink")
    rep.add_argument("--gps-outage", action="append", default=[], metavar="START:END", help="drop GPS between these seconds of the log")
    rep.add_argument("--quiet", action="store_true")

    conv = sub.add_parser("convert", help="convert an ArduPilot .BIN or .tlog to MCAP without running the filter")
    conv.add_argument("log")
    conv.add_argument("-o", "--output", required=True)
    conv.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                      help="DataFlash importer setting, e.g. imu_instance=1, ekf_core=1")

    rp = sub.add_parser("report", help="figures and a summary of a log")
    rp.add_argument("log")
    rp.add_argument("-o", "--output", required=True, help="output folder")

    b = sub.add_parser("bench", help="benchmarks: paper, scenarios, speed, log, real, live")
    b.add_argument("which", choices=("paper", "scenarios", "speed", "log", "real", "live"))
    b.add_argument("--seeds", type=int, default=None)
    b.add_argument("--json", help="write the results to FILE")
    b.add_argument("--quick", action="store_true", help="a shorter run (for smoke tests)")
    b.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="configuration override for every dataset (bench real only)")
    return p


def _dispatch(args) -> int:
    if args.command == "run":
        from .service import run_command
        return run_command(args)
    if args.command == "sim":
        from sitl.cli import sim_command
        return sim_command(args)
    if args.command == "scenarios":
        from sitl.cli import scenarios_command
        return scenarios_command(args)
    if args.command == "config":
        from .service import config_command
        return config_command(args)
    if args.command == "replay":
        from .replay import replay_command
        return replay_command(args)
    if args.command == "convert":
        from .io.convert import convert_command
        return convert_command(args)
    if args.command == "report":
        from .report import report_command
        return report_command(args)
    if args.command == "bench":
        from .bench import bench_command
        return bench_command(args)
    raise AssertionError(args.command)


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        args = parser.parse_args(["run", *(argv or [])])
    try:
        return _dispatch(args)
    except NavsvcError as exc:
        print(f"navsvc: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
