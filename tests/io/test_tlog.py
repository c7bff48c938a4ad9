"""Reading and writing .tlog files."""

import random
import struct

import pytest

from navsvc.errors import InputError
from navsvc.io.codec import Decoder
from navsvc.io.tlog import TlogReader, TlogWriter, read_tlog

from mavref import gps_raw_int, mav, raw_imu

T0 = 1_700_000_000_000_000


def frames(n, seed=50):
    rng = random.Random(seed)
    m = mav()
    out = []
    for k in range(n):
        msg = raw_imu(rng, 1_000_000 + 2500 * k) if k % 5 else gps_raw_int(rng, 1_000_000 + 2500 * k)
        out.append(msg.pack(m) if k % 7 else msg.pack(m, force_mavlink1=True))
    return out


def write(path, fs):
    with TlogWriter(path) as w:
        for k, f in enumerate(fs):
            w.write(T0 + 2500 * k, f)


def test_round_trip(tmp_path):
    fs = frames(100)
    write(tmp_path / "a.tlog", fs)
    got = list(read_tlog(tmp_path / "a.tlog"))
    assert [f for _, f in got] == fs
    assert [t for t, _ in got] == [T0 + 2500 * k for k in range(100)]
    raw = (tmp_path / "a.tlog").read_bytes()
    assert struct.unpack(">Q", raw[:8])[0] == T0  # big-endian microseconds


def test_truncated_tail_is_tolerated(tmp_path):
    fs = frames(20)
    write(tmp_path / "a.tlog", fs)
    p = tmp_path / "a.tlog"
    p.write_bytes(p.read_bytes()[:-7])
    r = TlogReader(p)
    got = [f for _, f in r]
    assert got == fs[:-1] and r.counts["truncated_tail"] == 1


def test_corrupt_record_is_skipped(tmp_path):
    fs = frames(30)
    write(tmp_path / "a.tlog", fs)
    p = tmp_path / "a.tlog"
    data = bytearray(p.read_bytes())
    off = sum(8 + len(f) for f in fs[:10])
    data[off + 8] = 0x00  # the 11th record's magic byte is lost
    p.write_bytes(bytes(data))
    r = TlogReader(p)
    got = [f for _, f in r]
    assert got[:10] == fs[:10] and got[-19:] == fs[11:] and r.counts["resync"] >= 1


def test_tlog_frames_through_the_decoder(tmp_path):
    fs = frames(50)
    write(tmp_path / "a.tlog", fs)
    dec = Decoder()
    out = [d for t, f in read_tlog(tmp_path / "a.tlog") for d in dec.feed(f, "tlog", t)]
    assert len(out) == 50 and dec.rejected() == {}


def test_missing_file_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="cannot read tlog"):
        TlogReader(tmp_path / "nope.tlog")


def test_pymavlink_mavlogdump_reads_what_we_write(tmp_path):
    # a real tool on the other side: pymavlink's mavlogdump.py reads our .tlog
    import os
    import shutil
    import subprocess
    import sys

    script = shutil.which("mavlogdump.py")
    if script is None:
        pytest.skip("pymavlink's mavlogdump.py is not on PATH")
    fs = frames(30)
    write(tmp_path / "a.tlog", fs)
    env = dict(os.environ, MAVLINK20="1")
    out = subprocess.run([sys.executable, script, "--types", "RAW_IMU,GPS_RAW_INT", str(tmp_path / "a.tlog")],
                         capture_output=True, text=True, timeout=60, env=env).stdout.splitlines()
    assert len(out) == 30
    assert sum("GPS_RAW_INT" in line for line in out) == 6  # every fifth frame
