"""A played flight as a live vehicle on a fake wall clock: the vehicle answers and obeys what it
is asked (:class:`sitl.autopilot.Autopilot`), and a router beside it may ask it for its own
rates, as MAVProxy does (REQUEST_DATA_STREAM(ALL, 4 Hz) every 15 s). For the live loop's tests
(``navsvc.service.run(in_link=..., clock=wall, sleep=wall.sleep)``): no sleeping, no sockets.
"""

from __future__ import annotations

from collections import deque

from pymavlink.dialects.v20 import common as mavlink2

from linkfaults import Recorder, Wall  # noqa: F401  (the same fake clock and output recorder)


class PlayedLink:
    """The vehicle's link: ``flight`` (a :class:`sitl.fromlog.LogFlight`) played by ``autopilot``.

    ``router_every_s``: a router's REQUEST_DATA_STREAM(ALL, ``router_hz``) to the vehicle this
    often (wall time from the flight's start; None: no router), the first ``router_first_s``
    after the start (default: ``router_every_s``).
    """

    datagrams = True

    def __init__(self, flight, autopilot, wall: Wall, *, router_every_s: float | None = None,
                 router_hz: int = 4, router_first_s: float | None = None, name: str = "udp"):
        self.name = name
        self._frames = flight.frames
        self._i = 0
        self._ap = autopilot
        self._wall = wall
        self._replies: deque[bytes] = deque()
        self._start: float | None = None  # wall time of the flight's first frame
        self._t0 = flight.frames[0][0]
        self._hb_next = 0.0
        self._router_every = router_every_s
        self._router_first = router_every_s if router_first_s is None else router_first_s
        self._router_next: float | None = None
        self._router = mavlink2.MAVLink(None, srcSystem=255, srcComponent=230)
        self._router_hz = router_hz
        self.router_requests = 0

    def _due(self) -> float | None:
        """Wall time of the next flight frame (None: not started, or the flight is over)."""
        if self._start is None or self._i >= len(self._frames):
            return None
        return self._start + (self._frames[self._i][0] - self._t0) / 1e6

    def recv(self, timeout_s: float = 0.0) -> list[bytes]:
        wall, ap = self._wall, self._ap
        if self._start is None and (ap.kind != "ardupilot" or ap.imu_asked):
            self._start = wall.now
            if self._router_every is not None:
                self._router_next = wall.now + self._router_first
        out = list(self._replies)
        self._replies.clear()
        due = self._due()
        if not out:
            nxt = min(x for x in (due, self._hb_next, self._router_next, wall.now + timeout_s) if x is not None)
            wall.now = max(wall.now, nxt)
        if wall.now >= self._hb_next:
            self._hb_next = wall.now + 1.0
            out.append(ap.heartbeat())
        if self._router_next is not None and wall.now >= self._router_next:
            self._router_next += self._router_every
            self.router_requests += 1
            ap.handle(mavlink2.MAVLink_request_data_stream_message(
                ap.sysid, ap.compid, mavlink2.MAV_DATA_STREAM_ALL, self._router_hz, 1).pack(self._router))
        while self._start is not None and self._i < len(self._frames) and len(out) < 64:
            t, name, frame = self._frames[self._i]
            if self._start + (t - self._t0) / 1e6 > wall.now:
                break
            self._i += 1
            if ap.wants(name, t):
                out.append(frame)
        return out

    def send(self, data: bytes) -> None:
        self._replies.extend(self._ap.handle(data))

    @property
    def eof(self) -> bool:
        return self._start is not None and self._i >= len(self._frames)

    def close(self) -> None:
        pass
