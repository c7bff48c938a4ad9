"""Every DataFlash log a user brings: a message type whose every record is dropped.

GIVEN the shortest shared ArduPilot log with every IMU record's GyrX overwritten by NaN (the
field found through the log's own FMT), WHEN it is imported and replayed, THEN the IMU records
are counted as dropped and replay exits 1 with one line: no IndexError from an empty table.
"""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from navsvc.bench.fuzz import _dataflash_records
from navsvc.bench.real import data_folder
from navsvc.cli import main
from navsvc.io.dataflash import _DTYPE, open_dataflash

BIN = data_folder() / "ardupilot-sitl" / "00000003.BIN"
needs_log = pytest.mark.skipif(not BIN.exists(), reason=f"shared log not at {BIN}")


def _nan_field(data: bytearray, message: bytes, field: str) -> int:
    """Overwrite ``field`` (a float) of every ``message`` record with NaN, by the log's FMT; the count."""
    recs = _dataflash_records(data)
    for off, _ln, typ in recs:
        if typ == 0x80 and data[off + 5:off + 9].rstrip(b"\0") == message:
            msg_type = data[off + 3]
            fmt = data[off + 9:off + 25].rstrip(b"\0").decode()
            cols = data[off + 25:off + 89].rstrip(b"\0").decode().split(",")
            break
    k = cols.index(field)
    assert fmt[k] == "f"
    pos = 3 + sum(np.dtype(_DTYPE[c]).itemsize for c in fmt[:k])
    n = 0
    for off, _ln, typ in recs:
        if typ == msg_type:
            data[off + pos:off + pos + 4] = struct.pack("<f", math.nan)
            n += 1
    return n


@needs_log
def test_every_imu_record_dropped_is_counted_and_replay_says_so(tmp_path, capsys):
    data = bytearray(BIN.read_bytes())
    n = _nan_field(data, b"IMU", "GyrX")
    bad = tmp_path / "nan.BIN"
    bad.write_bytes(bytes(data))
    log = open_dataflash(bad)
    assert log.report.dropped["IMU not finite"] == n > 100 and log.report.used.get("IMU", 0) == 0
    assert main(["replay", str(bad), "-o", str(tmp_path / "r.mcap"), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no IMU samples in it" in err


@needs_log
def test_a_flipped_time_is_dropped_and_counted(tmp_path, capsys):
    # GIVEN one IMU record whose TimeUS has its top bit flipped (TimeUS is the first field)
    data = bytearray(BIN.read_bytes())
    recs = _dataflash_records(data)
    fmt = next(off for off, _l, t in recs if t == 0x80 and data[off + 5:off + 9].rstrip(b"\0") == b"IMU")
    imu = [off for off, _l, t in recs if t == data[fmt + 3]]
    data[imu[50] + 3 + 7] ^= 0x80
    bad = tmp_path / "flip.BIN"
    bad.write_bytes(bytes(data))
    # WHEN it is imported and replayed THEN that record is counted, and the replay writes its log
    log = open_dataflash(bad)
    assert log.report.dropped["IMU with a time far from the log's (damage)"] == 1
    assert main(["replay", str(bad), "-o", str(tmp_path / "r.mcap"), "--quiet"]) == 0
    assert capsys.readouterr().err == ""
