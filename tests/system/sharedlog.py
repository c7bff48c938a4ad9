"""For tests on the shared ArduPilot log 00000004.BIN: where it is, and a logger that keeps
only the events a Pipeline logs."""


import pytest
from navsvc.bench.real import data_folder

LOG = data_folder() / "ardupilot-sitl" / "00000004.BIN"
needs_log = pytest.mark.skipif(not LOG.exists(), reason=f"shared logs not at {LOG}")


class EventLog:
    """A stand-in for the McapLogger: the events kept, every other topic dropped."""

    path = "memory"
    failures = 0

    def __init__(self):
        self.events = []

    def event(self, ev):
        self.events.append(ev)

    def __getattr__(self, name):
        return lambda *a, **k: None
