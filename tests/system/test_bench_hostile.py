"""navsvc bench hostile's parts that need no navsvc run: GIVEN issue 27's probes WHEN their
sending loop plays a short stream into a fake socket THEN the genuine frames go at their times
with the probe's mixed in (a flood between them, a burst at its time, nothing in the quiet
window), and the verdicts read the issue's targets."""

import math
import threading

from navsvc.bench.hostile import Probe, _frames, _send, probes, restamped, verdict
from navsvc.io.codec import Decoder


class _Tx:
    def __init__(self):
        self.sent = []

    def sendto(self, data, to):
        self.sent.append(data)


def test_the_probes_are_the_issues_items():
    frames = _frames(35.0)
    items = {p.name: p.item for p in probes(frames)}
    assert items["flood_other"] == "1" and items["flood_own"] == "2" and items["boot_burst"] == "3"
    assert [k for k, v in items.items() if v == "4"] == ["early_0.1", "early_0.3", "early_0.5"]
    assert items["control"] == "6" and items["silence_60"] == "8" and items["mavproxy_fwd"] == "7"


def test_an_early_stamp_is_the_same_frame_later():
    f = next(f for t, f in _frames(0.1) if f[7] == 27)
    a, b = (Decoder().feed(x)[0].fields() for x in (f, restamped(f, 300_000)))
    assert b.pop("time_usec") - a.pop("time_usec") == 300_000 and a == b


def test_the_sending_loop_mixes_the_probe_in():
    frames = [(t, f) for t, f in _frames(0.6) if t <= 600_000]
    burst = [b"B"] * 3
    probe = Probe("x", "1", stream_s=0.6, at={0.1: burst}, floods=[(0.2, 0.3, [b"F"])], quiet=(0.4, 0.5))
    tx = _Tx()
    sent = _send(tx, None, frames, probe, threading.Event())
    quiet = sum(0.4 <= t / 1e6 < 0.5 for t, _ in frames)
    assert sent["genuine"] == len(frames) - quiet > 0
    assert tx.sent.count(b"B") == 3 and tx.sent.count(b"F") == sent["extra"] - 3 >= 64
    genuine = [f for f in tx.sent if f not in (b"B", b"F")]
    assert genuine == [f for t, f in frames if not 0.4 <= t / 1e6 < 0.5]


def test_the_verdicts_are_the_targets():
    clean = {"h_rms_m": 1.0}
    row = {"item": "1", "data_s": 45.0, "stream_s": 45.0, "resets": 0, "reboots": 0, "max_gap_s": 0.2, "exit": 0,
           "h_rms_m": 1.9}
    assert verdict(row, clean) == "met"
    assert verdict({**row, "resets": 1}, clean) == "NOT MET"
    assert verdict({**row, "max_gap_s": 1.2}, clean) == "NOT MET"
    assert verdict({**row, "item": "7"}, clean) == "NOT MET"  # through a router: 1.1x
    assert verdict({"item": "8", "after_silence_max_sigmas": 3.5, "after_silence_n": 4}, None) == "NOT MET"
    assert verdict({"item": "10", "lost_s": 0.05}, None) == "met"
    assert verdict({"item": "7", "ratio": 1.05, "resets": 0}, None) == "met"
    assert verdict({"item": "8", "after_silence_max_sigmas": math.nan, "after_silence_n": 0}, None) == "met"
