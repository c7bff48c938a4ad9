"""``navsvc sim`` and ``navsvc scenarios``: the emitter on its own."""

from __future__ import annotations

import sys
import time

from navsvc.config import apply_overrides

from .emitter import START_US, Emitter
from .outputs import Pacer, open_sink, pump
from .scenario import list_scenarios, load_scenario

def sim_command(args) -> int:
    """Emit a scenario to ``args.out`` (real time unless ``args.fast``); returns the exit code."""
    if getattr(args, "from_log", None):
        return from_log_command(args)
    overrides = apply_overrides({}, getattr(args, "set", []))
    if args.duration is not None:
        overrides["duration_s"] = args.duration
    scenario = load_scenario(args.scenario, overrides)
    em = Emitter(scenario, seed=args.seed, imu_msg=args.imu, sysid=getattr(args, "sysid", 1),
                 compid=getattr(args, "compid", 1))
    meta = {"scenario": scenario.name, "source": scenario.source, "seed": str(em.seed), "imu": em.imu_msg,
            "duration_s": str(scenario.duration_s)}
    quiet = getattr(args, "quiet", False)
    live = not quiet and sys.stderr.isatty()
    t_wall = time.monotonic()
    last = [t_wall]

    def progress(t_us, n):  # a live line on a terminal, once a wall second at most
        now = time.monotonic()
        if live and now - last[0] >= 1.0:
            last[0] = now
            print(f"\rsim {scenario.name}: t {(t_us - START_US) / 1e6:7.1f} s  {n} frames",
                  end="", file=sys.stderr, flush=True)

    to_mcap = args.out.endswith(".mcap")  # the errors drawn go with the truth into an MCAP log
    with open_sink(args.out, meta, sysid=em.sysid, drawn=em.drawn_errors() if to_mcap else None) as sink:
        try:
            n = pump(em.stream(records=to_mcap), sink, None if args.fast else Pacer(), progress)
        finally:
            if live:
                print(file=sys.stderr)
    if not quiet:
        print(f"sim {scenario.name}: {n} frames, {scenario.duration_s:.1f} s of flight to {sink.name} "
              f"in {time.monotonic() - t_wall:.1f} s", file=sys.stderr)
    return 0


def scenarios_command(args) -> int:
    """List the built-in scenarios, one line each."""
    rows = list_scenarios()
    width = max(len(n) for n, _ in rows)
    for name, desc in rows:
        print(f"{name:<{width}}  {desc}")
    return 0


def from_log_command(args) -> int:
    """``navsvc sim --from LOG``: a recorded flight as a live vehicle on ``args.out``."""
    from navsvc.errors import ConfigError
    from navsvc.io.links import MavlinkLink

    from .autopilot import Autopilot, play
    from .fromlog import load_flight

    if args.speed <= 0:
        raise ConfigError(f"--speed {args.speed}: must be above 0")
    if args.imu not in (None, "raw", "highres"):
        raise ConfigError(f"--imu {args.imu}: --from plays raw or highres")
    flight = load_flight(args.from_log, imu=args.imu, sysid=args.sysid, compid=args.compid)
    quiet = getattr(args, "quiet", False)
    t_wall = time.monotonic()
    if args.out.endswith((".mcap", ".tlog")):  # a file: every frame, nobody to answer
        with open_sink(args.out, {"source": flight.source}, sysid=args.sysid) as sink:
            n = pump(((t, f) for t, _name, f in flight.frames), sink, None if args.fast else Pacer())
        name = sink.name
    else:
        ap = Autopilot(flight.params, args.autopilot, args.sysid, args.compid)
        with MavlinkLink(args.out) as link:
            if not quiet:
                print(f"sim --from {flight.source}: {len(flight.frames)} frames, {len(flight.params)} parameters, "
                      f"as {args.autopilot} on {args.out}"
                      + (" (waiting to be asked for the IMU)" if args.autopilot == "ardupilot" else ""),
                      file=sys.stderr)
            n = play(flight, link, ap, speed=args.speed, fast=args.fast, duration_s=args.duration,
                     own_heartbeat=not flight.source.lower().endswith(".tlog"))
        name = args.out
    if not quiet:
        print(f"sim --from {flight.source}: {n} frames to {name} in {time.monotonic() - t_wall:.1f} s",
              file=sys.stderr)
    return 0
