"""The smoother's checkpoints on disk: the same backward pass as in memory, nothing left behind."""

import numpy as np
import pytest

from navsvc.errors import LogError
from navsvc.io.checkpoints import DiskCheckpoints
from navsvc.smoother import MemoryCheckpoints, Recorder, backward


def _record(store, epochs=23, n=4):
    rng = np.random.default_rng(7)
    rec = Recorder(n, store, nominal_size=2, chunk_epochs=5)
    P = np.eye(n)
    for k in range(epochs):
        phi = np.eye(n) + 0.1 * rng.normal(size=(n, n))
        P = phi @ P @ phi.T + 0.01 * np.eye(n)
        rec.predicted(k, phi, np.zeros(n), P)
        rec.fed_back(rng.normal(size=2))
        if k == 11:
            rec.split()
        P = 0.5 * P + 0.5 * np.eye(n) * 0.1
        rec.settled(k, rng.normal(size=2), rng.normal(size=n), P, 2)
    rec.finish()
    return rec


def test_disk_store_gives_what_the_memory_store_gives_and_cleans_up(tmp_path):
    mem = MemoryCheckpoints()
    _record(mem)
    with DiskCheckpoints(tmp_path) as disk:
        _record(disk)
        disk.flush()
        assert len(list(disk.path.iterdir())) == 5  # 23 epochs in chunks of 5
        assert disk.bytes_written == sum(f.stat().st_size for f in disk.path.iterdir())
        got = [(s.time_us, s.d, s.P, s.start) for _c, _i, s in backward(disk)]
        assert not any(disk.path.iterdir())  # each file goes once read
        path = disk.path
    want = [(s.time_us, s.d, s.P, s.start) for _c, _i, s in backward(mem)]
    assert [g[0] for g in got] == [w[0] for w in want] == list(range(22, -1, -1))
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g[1], w[1])
        np.testing.assert_array_equal(g[2], w[2])
        assert g[3] == w[3]
    assert not path.exists()


def test_a_write_that_fails_is_a_one_line_error(tmp_path):
    # GIVEN a store whose directory went away while the run was recorded (a disk taken away)
    with DiskCheckpoints(tmp_path) as disk:
        disk.path.rmdir()
        # WHEN its chunks are written and read back THEN the failure is one LogError naming the file
        with pytest.raises(LogError, match="cannot write the smoother's checkpoints to .*000000.bin"):
            _record(disk)
            list(backward(disk))


def test_a_store_where_none_can_be_made_is_a_one_line_error(tmp_path):
    with pytest.raises(LogError, match="checkpoint directory"):
        DiskCheckpoints(tmp_path / "no" / "such")
