"""References and truth from a tlog: field units, timeline, and a round trip from a DataFlash log."""

import math
import random
import struct

import numpy as np
import pytest

from navsvc.analysis.compare import compare, track_of
from navsvc.earth import lla_to_ned_array
from navsvc.errors import InputError
from navsvc.io.tlogref import references_from_tlog, tlog_messages
from navsvc.bench.real import data_folder

mav2 = pytest.importorskip("pymavlink.dialects.v20.ardupilotmega")
DATA = data_folder() / "ardupilot-sitl"
EPOCH_US = 1_700_000_000_000_000  # the ground station's clock when the autopilot booted


def _write(path, frames, garbage=b""):
    mav = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    with open(path, "wb") as f:
        for ts, msg in frames:
            f.write(struct.pack(">Q", ts) + msg.pack(mav) + garbage)
    return path


def _sim_state(lat_e7, lon_e7, alt, vel, q=(1.0, 0.0, 0.0, 0.0)):
    return mav2.MAVLink_sim_state_message(*q, 0.0, 0.0, 0.0, 0, 0, 0, 0, 0, 0, lat_e7 * 1e-7, lon_e7 * 1e-7, alt,
                                          0.0, 0.0, *vel, lat_int=lat_e7, lon_int=lon_e7)


def test_field_units_and_the_timeline(tmp_path):
    frames = [
        (EPOCH_US + 5_000_300, mav2.MAVLink_global_position_int_message(5000, -353632621, 1491652374, 584090, 0,
                                                                        150, -250, 30, 0)),
        (EPOCH_US + 5_050_000, mav2.MAVLink_gps_global_origin_message(-353632621, 1491652374, 584090)),
        (EPOCH_US + 5_100_100, mav2.MAVLink_local_position_ned_message(5100, 100.0, -50.0, -10.0, 1.0, 2.0, -0.5)),
        (EPOCH_US + 5_150_200, _sim_state(-353632000, 1491652000, 600.5, (3.0, -4.0, 0.25), (0.6, 0.8, 0.0, 0.0))),
    ]
    got = references_from_tlog(_write(tmp_path / "t.tlog", frames))
    gpi, lpn = got.references
    assert (gpi.source, gpi.time_us) == ("GLOBAL_POSITION_INT", 5_000_000)  # time_boot_ms, not receive time
    assert gpi.lat_rad == pytest.approx(math.radians(-35.3632621), abs=1e-12)
    assert gpi.lon_rad == pytest.approx(math.radians(149.1652374), abs=1e-12)
    assert gpi.alt_m == pytest.approx(584.09) and gpi.vel_n == pytest.approx((1.5, -2.5, 0.3))
    assert (lpn.source, lpn.time_us) == ("LOCAL_POSITION_NED", 5_100_000)
    assert lpn.alt_m == pytest.approx(594.09) and lpn.vel_n == pytest.approx((1.0, 2.0, -0.5))
    ne = lla_to_ned_array([lpn.lat_rad], [lpn.lon_rad], [lpn.alt_m], (gpi.lat_rad, gpi.lon_rad, gpi.alt_m))[0]
    np.testing.assert_allclose(ne[:2], (100.0, -50.0), rtol=4e-3)  # ArduPilot's sphere vs WGS-84
    (truth,) = got.truth
    assert truth.time_us == 5_150_200 - 200  # receive time less the median receive delay (300, 100 us)
    assert truth.lat_rad == pytest.approx(math.radians(-35.3632), abs=1e-12)
    assert truth.alt_m == pytest.approx(600.5) and truth.vel_n == pytest.approx((3.0, -4.0, 0.25))
    assert truth.quat_nb == pytest.approx((0.6, 0.8, 0.0, 0.0))
    assert got.used == {"GLOBAL_POSITION_INT": 1, "LOCAL_POSITION_NED": 1, "SIM_STATE": 1}


def test_simstate_gives_horizontal_truth_only(tmp_path):
    frames = [(EPOCH_US + k * 100_000, mav2.MAVLink_simstate_message(0.0, 0.0, math.pi / 2, 0, 0, 0, 0, 0, 0,
                                                                     -353632621, 1491652374 + 10 * k))
              for k in range(20)]
    frames.insert(0, (EPOCH_US, mav2.MAVLink_global_position_int_message(0, -353632621, 1491652374, 0, 0, 0, 0, 0, 0)))
    got = references_from_tlog(_write(tmp_path / "s.tlog", frames))
    assert len(got.truth) == 20 and math.isnan(got.truth[5].alt_m)
    # 1e-6 deg of longitude per 100 ms at 35.36 S: about 0.908 m/s east
    assert got.truth[10].vel_n[1] == pytest.approx(1e-6 / 0.1 * 111_319.5 * math.cos(math.radians(35.3632621)),
                                                  rel=0.01)
    assert got.truth[10].vel_n[0] == pytest.approx(0.0, abs=1e-6)
    assert got.truth[0].quat_nb == pytest.approx((math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)))
    assert any("SIMSTATE" in n for n in got.notes)


def test_positions_that_are_not_yet_positions_are_counted_not_placed(tmp_path):
    frames = [(EPOCH_US, mav2.MAVLink_local_position_ned_message(0, 1.0, 2.0, 3.0, 0, 0, 0)),
              (EPOCH_US + 10, mav2.MAVLink_global_position_int_message(0, 0, 0, 0, 0, 0, 0, 0, 0))]
    got = references_from_tlog(_write(tmp_path / "n.tlog", frames))
    assert not got.references
    assert any("1 LOCAL_POSITION_NED before any GPS_GLOBAL_ORIGIN" in n for n in got.notes)
    assert any("1 GLOBAL_POSITION_INT at 0, 0" in n for n in got.notes)


def test_garbage_between_frames_is_skipped(tmp_path):
    frames = [(EPOCH_US + k * 1000,
               mav2.MAVLink_global_position_int_message(k, -353632621, 1491652374, 0, 0, 0, 0, 0, 0))
              for k in range(50)]
    p = _write(tmp_path / "g.tlog", frames, garbage=b"\xfd\x09\x00junk")
    assert [m.time_boot_ms for _, m in tlog_messages(p)] == list(range(50))


def test_a_missing_file_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="cannot read tlog"):
        references_from_tlog(tmp_path / "absent.tlog")


@pytest.mark.skipif(not (DATA / "00000004.BIN").exists(), reason=f"shared logs not at {DATA}")
def test_round_trip_of_a_dataflash_logs_references_through_a_tlog(tmp_path):
    from pymavlink import DFReader

    from navsvc.io.dataflash import open_dataflash

    r = DFReader.DFReader_binary(str(DATA / "00000004.BIN"))
    rng = random.Random(4)
    frames, origin_sent = [], False
    while (m := r.recv_match(type=["ORGN", "XKF1", "POS", "SIM"], strict=True)) is not None:
        ts = EPOCH_US + m.TimeUS + rng.randrange(0, 3000)  # the link's delay, 0-3 ms
        boot_ms = m.TimeUS // 1000
        kind = m.get_type()
        if kind == "ORGN" and m.Type == 0 and not origin_sent:
            frames.append((ts, mav2.MAVLink_gps_global_origin_message(round(m.Lat * 1e7), round(m.Lng * 1e7),
                                                                      round(m.Alt * 1000))))
            origin_sent = True
        elif kind == "XKF1" and m.C == 0:
            frames.append((ts, mav2.MAVLink_local_position_ned_message(boot_ms, m.PN, m.PE, m.PD, m.VN, m.VE, m.VD)))
        elif kind == "POS":
            frames.append((ts, mav2.MAVLink_global_position_int_message(boot_ms, round(m.Lat * 1e7), round(m.Lng * 1e7),
                                                                        round(m.Alt * 1000), 0, 0, 0, 0, 0)))
        elif kind == "SIM":
            frames.append((ts, _sim_state(round(m.Lat * 1e7), round(m.Lng * 1e7), m.Alt, (0.0, 0.0, 0.0),
                                          (m.Q1, m.Q2, m.Q3, m.Q4))))
    r.close()
    got = references_from_tlog(_write(tmp_path / "rt.tlog", frames))
    log = open_dataflash(DATA / "00000004.BIN")
    truth_bin = track_of(s for s in log.samples() if type(s).__name__ == "TruthSample")
    lpn = track_of(x for x in got.references if x.source == "LOCAL_POSITION_NED")
    # time_boot_ms keeps whole milliseconds: up to 1 ms early at up to 10 m/s
    assert compare(lpn, track_of(log.references("XKF1")))["h_max_m"] < 0.011
    gpi = track_of(x for x in got.references if x.source == "GLOBAL_POSITION_INT")
    assert compare(gpi, track_of(log.references("POS")))["h_max_m"] < 0.011
    # truth is placed by receive time: within the 0-3 ms delay spread at up to 10 m/s
    res = compare(track_of(got.truth), truth_bin)
    assert res["n"] >= len(truth_bin) - 1 and res["h_max_m"] < 0.035  # the last may fall past the end
