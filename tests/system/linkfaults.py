"""A scripted link on a fake wall clock, for the live loop's tests (no sleeping).

:class:`Script` delivers datagrams at their wall times: ``recv`` returns those due and, when
none is, moves the clock on by the wait it was given, as a real socket would have waited.
:class:`Recorder` keeps what the service sent with the wall time it was sent at.
"""

from __future__ import annotations

from collections import deque

from pymavlink.dialects.v20 import common as mavlink2

from navsvc.bench.soak import DataClock
from navsvc.service import load_config, run
from sitl.emitter import Emitter
from sitl.scenario import load_scenario


Wall = DataClock  # a monotonic clock in seconds that only the script moves


class Script:
    """Datagrams ``(wall_s, bytes)`` in order, delivered when the wall clock reaches them."""

    datagrams = True

    def __init__(self, script, wall: Wall, name: str = "udp", batch: int = 64):
        self.name = name
        self._q = deque(script)
        self._wall = wall
        self._batch = batch

    def recv(self, timeout_s: float = 0.0) -> list[bytes]:
        q, wall = self._q, self._wall
        if q and q[0][0] > wall.now:
            wall.now = min(q[0][0], wall.now + timeout_s)
        elif not q:
            wall.now += timeout_s
        out = []
        while q and q[0][0] <= wall.now and len(out) < self._batch:
            out.append(q.popleft()[1])
        return out

    def send(self, data: bytes) -> None:
        pass

    @property
    def eof(self) -> bool:
        return not self._q

    def close(self) -> None:
        pass


class Recorder:
    """An output link that keeps ``(wall_s, frame)`` of everything sent."""

    def __init__(self, wall: Wall):
        self._wall = wall
        self.sent: list[tuple[float, bytes]] = []

    def send(self, data: bytes) -> None:
        self.sent.append((self._wall.now, bytes(data)))

    def recv(self, timeout_s: float = 0.0) -> list[bytes]:
        return []  # a ground station that asks for nothing

    def close(self) -> None:
        pass

    def messages(self) -> list[tuple[float, object]]:
        """(wall_s, pymavlink message) of every frame sent."""
        mav = mavlink2.MAVLink(None)
        out = []
        for t, f in self.sent:
            for m in mav.parse_buffer(f) or []:
                out.append((t, m))
        return out


def emitter_frames(duration_s: float, seed: int = 3) -> list[tuple[int, bytes]]:
    """The survey's frames (time_us, frame); the source's time starts at 1 ms."""
    return list(Emitter(load_scenario("survey", {"duration_s": duration_s}), seed=seed).frames())


def live_run(script, overrides=(), log=None) -> tuple[dict, Recorder, Wall]:
    """``script`` through the live loop (``navsvc.service.run`` on a link), on a fake clock."""
    wall = Wall()
    rec = Recorder(wall)
    # the emitter answers no parameter requests: the link's faults are tested, not that wait
    overrides = ["codec.read_params=false", *overrides]
    summary = run(load_config(overrides=list(overrides)), in_link=Script(script, wall), out_links=[rec],
                  log=log, quiet=True, fast=True, clock=wall, sleep=wall.sleep)
    return summary, rec, wall


def positions(rec: Recorder) -> list[tuple[float, int, float, float, float]]:
    """(wall_s, time_boot_ms, x, y, z) of every LOCAL_POSITION_NED sent."""
    return [(t, m.time_boot_ms, m.x, m.y, m.z) for t, m in rec.messages() if m.get_type() == "LOCAL_POSITION_NED"]
