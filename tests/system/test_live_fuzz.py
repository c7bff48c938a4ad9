"""The live loop under a storm of bad datagrams: nothing raises, and the navigation is the clean run's.

GIVEN a 60 s survey's frames, one per datagram, with more than 100,000 datagrams in all
mixed in, seeded, of every kind a link delivers wrongly -- noise, flipped bits, cut frames,
duplicates, stale copies of valid frames (3 s late and older, alone or inside noise), copies
from another system -- WHEN they go through the live loop (receive times on a fake clock,
each datagram parsed alone), THEN nothing raises, every kind is counted, and the positions
sent are exactly those of the clean run.
"""

from __future__ import annotations

import random

from fastcrc.crc16 import mcrf4xx

from navsvc.io.codec import SPECS

from linkfaults import emitter_frames, live_run, positions

DATAGRAMS = 100_000


def _resign(frame: bytes, sysid: int) -> bytes:
    """``frame`` (MAVLink 2, unsigned) sent by ``sysid``, its CRC made good."""
    f = bytearray(frame)
    f[5] = sysid
    spec = SPECS[f[7] | f[8] << 8 | f[9] << 16]
    crc = mcrf4xx(spec.crc_extra, mcrf4xx(bytes(f[1:-2])))
    f[-2:] = crc.to_bytes(2, "little")
    return bytes(f)


def _noise(rng: random.Random, n: int) -> bytes:
    return bytes(rng.getrandbits(8) for _ in range(n))


def _storm(frames: list[tuple[int, bytes]], seed: int) -> list[tuple[float, bytes]]:
    rng = random.Random(seed)
    per = -(-DATAGRAMS // len(frames))  # bad datagrams after each valid one
    out: list[tuple[float, bytes]] = []
    times = [t for t, _ in frames]
    for i, (t, f) in enumerate(frames):
        w = t / 1e6
        out.append((w, f))
        for _ in range(per):
            kind = rng.randrange(8)
            if kind == 0:  # noise
                d = _noise(rng, rng.randrange(1, 300))
            elif kind == 1:  # one bit flipped
                b = bytearray(f)
                k = rng.randrange(len(b))
                b[k] ^= 1 << rng.randrange(8)
                d = bytes(b)
            elif kind == 2:  # cut short
                d = f[:rng.randrange(1, len(f))]
            elif kind == 3:  # the same frame again
                d = f
            elif kind in (4, 5):  # a stale copy: 3 s late, or from any time before
                j = i - 1
                if kind == 4:
                    while j > 0 and times[j] > t - 3_000_000:
                        j -= 1
                else:
                    j = rng.randrange(i) if i else 0
                d = frames[max(j, 0)][1]
                if kind == 5 and rng.random() < 0.5:  # inside noise
                    d = _noise(rng, rng.randrange(1, 40)) + d + _noise(rng, rng.randrange(1, 40))
            elif kind == 6:  # from another system
                d = _resign(f, 2)
            else:  # noise that starts like a frame
                d = b"\xfd" + _noise(rng, rng.randrange(1, 60))
            out.append((w, d))
    return out


def test_100k_bad_datagrams_leave_the_navigation_as_it_was():
    frames = emitter_frames(60.0, seed=11)
    clean, rec_clean, _ = live_run([(t / 1e6, f) for t, f in frames])
    storm = _storm(frames, seed=12)
    assert len(storm) - len(frames) >= DATAGRAMS
    s, rec, _ = live_run(storm)
    rej = s["rejected"]
    for reason in ("garbage", "bad_crc", "truncated", "duplicate", "stale", "other_vehicle"):
        assert rej.get(reason, 0) > 100, (reason, rej)
    assert "clock_reboot" not in s["received"] and "clock_jump" not in s["received"]
    ref = positions(rec_clean)
    assert len(ref) > 2000
    assert [p[1:] for p in positions(rec)] == [p[1:] for p in ref]
