"""The kernels' plain Python (what a first run navigates on while numba compiles) computes what
the compiled kernels compute: the same source, and the same results, on the golden replay and
on damaged MAVLink bytes (where numpy's uint8 and numba's int64 would part ways); and the swap
is undone everywhere it was made."""

import random
import sys
from pathlib import Path

import numpy as np
import pytest

from navsvc import jitswap
from navsvc.io import framing, imurun
from navsvc.io.codec import CodecConfig, Encoder

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "golden"))
from test_golden_replay import EXPECTED, INPUT, KEEP_EVERY, expected_text, solution_lines  # noqa: E402


@pytest.fixture
def python_kernels():
    swap = jitswap.use_python()
    try:
        yield swap
    finally:
        swap.restore()


def test_the_golden_replay_on_plain_python_gives_the_committed_solution(tmp_path, python_kernels):
    # GIVEN every kernel swapped for its Python function WHEN the golden log is replayed
    from navsvc.replay import replay
    assert not hasattr(framing.frame_at, "py_func") and not hasattr(imurun.imu_run, "py_func")
    out = tmp_path / "golden.mcap"
    replay(INPUT, output=out, quiet=True)
    got = solution_lines(out)
    # THEN every solution is the compiled path's, digit for digit (test_golden_replay holds that one)
    want_head, *want = EXPECTED.read_text().splitlines()
    for i, (g, w) in enumerate(zip(got[::KEEP_EVERY], want)):
        assert g == w, f"solution {i * KEEP_EVERY} differs:\n got  {g}\n want {w}"
    assert expected_text(got).splitlines()[0] == want_head


def _frames(rng: random.Random) -> list[bytes]:
    """Whole frames (MAVLink 2 and 1, IMU messages and a 251-byte payload), then damaged copies."""
    enc = Encoder(CodecConfig(own_sysid=1, own_compid=1))
    whole = [enc.pack_fields("RAW_IMU", 0, time_usec=123456 + k, xacc=k, zacc=-1000, xgyro=-k, xmag=3)
             for k in range(4)]
    whole += [enc.pack_fields("HIGHRES_IMU", 0, time_usec=99 + k, xacc=0.1 * k, zacc=-9.8, xgyro=0.01,
                              fields_updated=0x1FF) for k in range(4)]
    whole += [enc.pack_fields("SCALED_IMU2", 0, time_boot_ms=4_000_000_000, xacc=1000, zacc=-1000)]
    whole += [enc.pack_fields("FILE_TRANSFER_PROTOCOL", 0, target_network=0, target_system=1,
                              target_component=1, payload=[255] * 251)]
    whole += [bytes([0xFE, 9, 7, 1, 1, 0]) + bytes(9) + b"\x00\x00"]  # a MAVLink 1 HEARTBEAT (bad CRC)
    out = list(whole)
    for _ in range(300):
        b = bytearray(rng.choice(whole))
        for _ in range(rng.randint(1, 6)):
            b[rng.randrange(len(b))] = rng.choice((0, 255, rng.randrange(256)))
        out.append(bytes(b[:rng.randint(3, len(b))] if rng.random() < 0.2 else b))
    return out


def _plain(v):
    """numpy and numba scalars as Python's (compared by repr: NaN equals NaN)."""
    if isinstance(v, tuple):
        return tuple(_plain(x) for x in v)
    return float(v) if isinstance(v, (float, np.floating)) else int(v)


def _kernel_answers(frames: list[bytes]) -> list[tuple]:
    """What the framing and IMU kernels say of each frame (bytes and uint8 arrays, as their callers pass)."""
    fp = np.array([32767.0 ** 2 * 3, 32767.0 ** 2 * 3, 9.80665e-3, 1e-3, 1e-3, 1e4, 1e4])
    out = []
    for f in frames:
        arr = np.frombuffer(f, np.uint8)
        ans = [framing.frame_at(arr, 0, len(f)), framing.header_kernel(arr, 0, len(f)),
               framing.frame_length_kernel(arr, 0, len(f)), framing.header(f, 0, len(f)),
               framing.crc(arr, 1, len(f), np.int64(50))]
        h = framing.header(f, 0, len(f))
        if h[0] == 10 and h[6] in imurun.ROWS and len(f) >= 12:
            ans.append(imurun.imu_one(f, 10, min(h[1], len(f) - 10), imurun.ROWS[h[6]], fp))
        out.append(_plain(tuple(ans)))
    return out


def test_the_framing_and_imu_kernels_agree_with_their_python_on_damaged_frames():
    # GIVEN whole and damaged frames (lengths past 243, bytes of 255, cut short)
    frames = _frames(random.Random(3))
    # WHEN the compiled kernels and then their Python functions read each
    compiled = _kernel_answers(frames)
    swap = jitswap.use_python()
    try:
        python = _kernel_answers(frames)
    finally:
        swap.restore()
    # THEN both say the same of every frame (NaN magnetometers compared as NaN)
    assert len(compiled) == len(frames)
    assert repr(compiled) == repr(python)
    assert any(a[0][0] == framing.GOOD for a in compiled) and any(a[0][0] == framing.BAD_CRC for a in compiled)


def test_restore_puts_every_dispatcher_back_where_the_swap_took_it():
    from numba.core.dispatcher import Dispatcher

    import navsvc.imu_intake
    import navsvc.io.codec
    kernels = jitswap.dispatchers()
    assert len(kernels) >= 30 and all(isinstance(d, Dispatcher) for d in kernels.values())
    held = navsvc.imu_intake.integrate, navsvc.io.codec.frame_at  # kernels imported by name elsewhere
    swap = jitswap.use_python()
    assert navsvc.imu_intake.integrate is held[0].py_func and navsvc.io.codec.frame_at is held[1].py_func
    assert swap.restore() >= len(kernels)
    assert (navsvc.imu_intake.integrate, navsvc.io.codec.frame_at) == held
    assert jitswap.dispatchers() == kernels
    assert swap.restore() == 0  # once
