"""The command line. Thin: parses, calls the owner of each command, maps errors to exit codes.

Exit codes, each failure with one line on stderr:

0 done; 1 failed while running (a link that cannot be opened or fails, a log
that cannot be written or filled the disk, an input with nothing navsvc can
use in it); 2 bad usage (a flag, a configuration or a file of the wrong kind:
:class:`~navsvc.errors.UsageError`); 130 interrupted (Ctrl-C) in any command
but ``run``, which stops cleanly on SIGINT/SIGTERM and exits 0 or 1 as above.
"""

from __future__ import annotations

import argparse
import math
import sys

from . import __version__
from .errors import NavsvcError, UsageError


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one clear line, exit 2
        self.exit(2, f"navsvc: {message}\n")


def _seconds(text: str) -> float:
    """A positive, finite number of seconds (argparse turns the ValueError into one line, exit 2)."""
    v = float(text)
    if not math.isfinite(v) or v <= 0:
        raise ValueError(text)
    return v


_seconds.__name__ = "duration (positive seconds)"


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="navsvc", description="GNSS/INS navigation service (cascade INS/DGPS Kalman filter)")
    p.add_argument("--version", action="version", version=f"navsvc {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    _add_run(sub)
    _add_sim(sub)
    _add_configuration(sub)
    _add_logs(sub)
    _add_batch(sub)
    _add_bench(sub)
    return p


def _add_run(sub) -> None:
    """``navsvc run``: the service."""
    run = sub.add_parser("run", help="run the service (default source: the built-in emitter)")
    run.add_argument("--source", default="sim", help="sim | pymavlink connection (udpin:0.0.0.0:14550) | FILE (.mcap, .tlog)")
    run.add_argument("--scenario", default="survey", help="emitter scenario NAME or FILE.toml (with --source sim)")
    run.add_argument("--seed", type=int, default=1, help="emitter seed (with --source sim)")
    run.add_argument("--out", action="append", default=[], help="pymavlink connection to send the output to (repeatable)")
    run.add_argument("--log", default="logs", help="log folder or FILE.mcap (default: logs/)")
    run.add_argument("--no-log", action="store_true", help="do not write an MCAP log")
    run.add_argument("--log-max-mb", type=float, default=None, metavar="MB",
                     help="cut the log into files of this size, each a whole MCAP (log.max_mb)")
    run.add_argument("--config", help="FILE.toml")
    run.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override one configuration field")
    run.add_argument("--duration", type=_seconds, help="stop after S seconds of data")
    run.add_argument("--fast", action="store_true", help="do not pace the emitter in real time")
    run.add_argument("--quiet", action="store_true", help="no live status line")
    run.add_argument("--foxglove", nargs="?", const="", metavar="HOST:PORT",
                     help="serve the topics live to Foxglove (default 127.0.0.1:8765; needs navsvc[foxglove])")
    run.add_argument("--baudrate", type=int, help="serial bit rate where the device has no ,BAUD (default 115200)")
    run.add_argument("--sysid", type=int, help="our MAVLink system id (codec.own_sysid, default 1)")
    run.add_argument("--compid", type=int, help="our MAVLink component id (codec.own_compid, default 197)")


def _add_sim(sub) -> None:
    """``navsvc sim``: the emitter on its own, or a recorded flight played as a vehicle."""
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
                     help="play a recorded flight (.BIN, .ulg, .tlog) as a live vehicle that answers requests")
    sim.add_argument("--autopilot", choices=("generic", "ardupilot", "px4"), default="generic",
                     help="with --from: what the vehicle says it is (ardupilot: no IMU until asked)")
    sim.add_argument("--speed", type=float, default=1.0, help="with --from: play this many times real time")


def _add_configuration(sub) -> None:
    """``navsvc scenarios``, ``config`` and ``warm-up``."""
    sub.add_parser("scenarios", help="list the built-in emitter scenarios")

    cfg = sub.add_parser("config", help="print the configuration (defaults, or a file with overrides) as TOML")
    cfg.add_argument("--config", help="FILE.toml to check and print")
    cfg.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")

    wu = sub.add_parser("warm-up", help="compile the filter's kernels now (after install, in an image build), "
                                        "so that the first run starts at once")
    wu.add_argument("--config", help="FILE.toml (its filter model decides which kernels)")
    wu.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")


def _add_logs(sub) -> None:
    """``navsvc replay``, ``convert`` and ``report``: a log's commands."""
    rep = sub.add_parser("replay", help="re-run the filter on a log (.mcap, .tlog, .BIN, .ulg)")
    rep.add_argument("log")
    rep.add_argument("-o", "--output", help="output MCAP (default: beside the input, *-replay.mcap)")
    rep.add_argument("--config", help="FILE.toml")
    rep.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    rep.add_argument("--realtime", action="store_true", help="pace the replay in real time")
    rep.add_argument("--out", action="append", default=[], help="re-emit the solution over MAVLink")
    rep.add_argument("--gps-outage", action="append", default=[], metavar="START:END", help="drop GPS between these seconds of the log")
    rep.add_argument("--smooth", action="store_true",
                     help="smooth the whole run after it (RTS): /navsvc/smoothed in the log, smoothed-* comparison rows")
    rep.add_argument("--gps-spoof", action="append", default=[], metavar="KIND:START:END:SIZE[:DIR_DEG]",
                     help="attack the fixes: jam, drag, drag-pos, accel, accel-pos, step, time, meacon (docs/31.md)")
    rep.add_argument("--quiet", action="store_true")

    conv = sub.add_parser("convert", help="convert an ArduPilot .BIN or .tlog, or a PX4 .ulg, to MCAP without running the filter")
    conv.add_argument("log")
    conv.add_argument("-o", "--output", required=True)
    conv.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                      help="importer setting, e.g. imu_instance=1, ekf_core=1 (.BIN), imu_source=vehicle_imu (.ulg)")

    rp = sub.add_parser("report", help="figures and a summary of a log")
    rp.add_argument("log")
    rp.add_argument("-o", "--output", required=True, help="output folder")
    rp.add_argument("--smooth", action="store_true", help="a flight log is replayed with --smooth: the smoothed figure")


def _add_batch(sub) -> None:
    """``navsvc batch`` and ``calibrate``: many logs at once."""
    bt = sub.add_parser("batch", help="replay many logs, or fly a scenario's seeds, as Ray tasks; one table")
    bt.add_argument("logs", nargs="*", metavar="LOG_OR_DIR", help="logs, or folders searched for the types replay reads")
    bt.add_argument("-o", "--output", default="logs/batch", help="folder for each task's MCAP, report and result "
                    "(what is done there is skipped; default logs/batch)")
    bt.add_argument("--scenario", help="fly this emitter scenario's seeds instead of replaying logs")
    bt.add_argument("--seeds", type=int, help="with --scenario: seeds 1..N (default 10)")
    bt.add_argument("--quick", action="store_true", help="with --scenario: 240 s runs, as bench scenarios --quick")
    bt.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override one configuration field")
    bt.add_argument("--gps-outage", action="append", default=[], metavar="START:END",
                    help="drop GPS between these seconds of each log")
    bt.add_argument("--smooth", action="store_true", help="replay each log with --smooth (smoothed_vs_* columns)")
    bt.add_argument("--workers", type=int, help="tasks at once (default: every CPU of the local Ray or the cluster)")
    bt.add_argument("--address", help="Ray cluster to run on (auto or HEAD:6379 on a cluster node, ray://HEAD:10001 "
                    "from outside; default: a local Ray)")
    bt.add_argument("--json", help="write the table and the set's statistics to FILE.json")
    bt.add_argument("--csv", help="write the table to FILE.csv")
    bt.add_argument("--report", action="store_true", help="also draw each log's navsvc report figures")
    bt.add_argument("--quiet", action="store_true", help="no progress bar")

    cal = sub.add_parser("calibrate", help="measure the real sensors of the shared data (IMU noise, vibration, "
                         "GNSS error, timing); write an emitter profile")
    cal.add_argument("dataset", nargs="*", metavar="DATASET",
                     help="dataset names of bench real, or a prefix (ardupilot), or all (default)")
    cal.add_argument("--profile", metavar="FILE.toml", help="write the emitter scenario of these datasets' sensors")
    cal.add_argument("--json", help="write every measurement to FILE.json")


def _add_bench(sub) -> None:
    """``navsvc bench NAME``: the benchmarks (their names and help from ``bench.BENCHMARKS``)."""
    from .bench import BENCHMARKS
    b = sub.add_parser("bench", help="benchmarks: " + ", ".join(BENCHMARKS),
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Each benchmark prints a table (and --json FILE writes it):\n" +
                       "\n".join(f"  {k:<10} {v}" for k, v in BENCHMARKS.items()))
    b.add_argument("which", choices=tuple(BENCHMARKS), metavar="BENCHMARK", help=", ".join(BENCHMARKS))
    b.add_argument("--profile", choices=("realistic", "consumer-model-matched"), default=None,
                   help="scenarios: the sensors' errors (default realistic)")
    b.add_argument("--hours", type=float, default=None, help="soak: hours of survey (default 24); smooth: of the "
                                                              "400 Hz flight (default 1)")
    b.add_argument("--seeds", type=int, default=None,
                   help="paper, scenarios: seeds per row (default 20 and 5; --quick 2)")
    b.add_argument("--repeats", type=int, default=None,
                   help="live: latency runs with the log (default 5; --quick 2); smooth: pairs of replays in turn "
                        "(default 1); hostile: rounds of the probes (default 1)")
    b.add_argument("--json", help="write the results to FILE")
    b.add_argument("--quick", action="store_true", help="a shorter run (for smoke tests)")
    b.add_argument("--live", action="store_true",
                   help="soak: navsvc run with its log on the emitter over UDP in real time (--hours, default 4)")
    b.add_argument("--fast", action="store_true",
                   help="soak --live: the same live loop, log and vehicle client on a clock that follows the data, "
                        "as fast as it goes (memory per hour of data)")
    b.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="configuration override for every dataset (bench real, fromlog), probe (hostile) or "
                        "navsvc run (live)")
    b.add_argument("--blind", action="store_true",
                   help="real: only the blind rows (a live vehicle that tells nothing); default told and blind")
    b.add_argument("--told", action="store_true", help="real: only the told rows (the log's parameters given)")
    b.add_argument("--only", action="append", default=[], metavar="NAME",
                   help="real, fromlog: only the datasets (logs) whose name contains NAME; hostile: the probes; "
                        "live: the sections latency, repeats, default, rates (repeatable)")
    b.add_argument("--split", choices=("development", "validation"), default=None,
                   help="real: only one half of the corpus")
    b.add_argument("--smooth", action="store_true",
                   help="real: smooth each pass after it too (the smoothed columns and issue 29's targets)")
    b.add_argument("--cases", type=int, help="fuzz: damaged files to run (default 10,000; --quick 300)")
    b.add_argument("--workers", type=int, help="fuzz: worker processes at once (default 1)")
    b.add_argument("--case", type=int, action="append", metavar="K",
                   help="fuzz: rerun only case K of the --cases run (its same damaged file; repeatable)")
    b.add_argument("--data", help="batch, fuzz: the shared data folder (default: ../shared/data beside the repository)")
    b.add_argument("--baseline", metavar="DIR",
                   help="speed: also replay the log with the navsvc checked out in DIR (another commit), in turn")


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
    if args.command == "warm-up":
        from .warmup import warm_up_command
        return warm_up_command(args)
    if args.command == "replay":
        from .replay import replay_command
        return replay_command(args)
    if args.command == "convert":
        from .io.convert import convert_command
        return convert_command(args)
    if args.command == "report":
        from .analysis.report import report_command
        return report_command(args)
    if args.command == "batch":
        from .batch import batch_command
        return batch_command(args)
    if args.command == "calibrate":
        from .analysis.calibrate import calibrate_command
        return calibrate_command(args)
    if args.command == "bench":
        return _bench(args)
    raise AssertionError(args.command)


def _bench(args) -> int:
    """``navsvc bench NAME``: each bench's ``run``; the fuzz bench is handed :func:`main`, the
    command line it drives."""
    if args.which == "paper":
        from .bench.paper import run
    elif args.which == "scenarios":
        from .bench.scenarios import run
    elif args.which == "log":
        from .bench.log import run
    elif args.which == "real":
        from .bench.real import run
    elif args.which == "batch":
        from .bench.batch import run
    elif args.which == "soak":
        from .bench.soak import run
    elif args.which == "live":
        from .bench.live import run
    elif args.which == "smooth":
        from .bench.smooth import run
    elif args.which == "spoof":
        from .bench.spoof import run
    elif args.which == "simreal":
        from .bench.simreal import run
    elif args.which == "fuzz":
        from .bench.fuzz import run
        return run(args, main)
    elif args.which == "fromlog":
        from .bench.fromlog import run
    elif args.which == "hostile":
        from .bench.hostile import run
    else:
        from .bench.speed import run
    return run(args)


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        args = parser.parse_args(["run", *(argv or [])])
    try:
        return _dispatch(args)
    except NavsvcError as exc:
        print(f"navsvc: {exc}", file=sys.stderr)
        return 2 if isinstance(exc, UsageError) else 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
