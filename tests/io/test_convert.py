"""navsvc convert: a DataFlash log to MCAP, read back."""

import math

import jsonschema
import pytest

from navsvc.cli import main
from navsvc.io.dataflash import DataflashConfig, open_dataflash
from navsvc.io.mcapread import LogReader
from navsvc.bench.real import data_folder

DATA = data_folder() / "ardupilot-sitl"
pytestmark = pytest.mark.skipif(not (DATA / "00000004.BIN").exists(), reason=f"shared logs not at {DATA}")


@pytest.fixture(scope="module")
def converted(tmp_path_factory):
    out = tmp_path_factory.mktemp("conv") / "f4.mcap"
    assert main(["convert", str(DATA / "00000004.BIN"), "-o", str(out)]) == 0
    return out, open_dataflash(DATA / "00000004.BIN")


def test_every_sample_and_reference_is_on_its_topic(converted):
    out, log = converted
    r = LogReader(out)
    assert r.complete
    topics = r.topics()
    used = log.report.used
    assert topics["/imu"] == used["IMU"] and topics["/gnss"] == topics["/gnss/fix"] == used["GPS"]
    assert topics["/truth"] == used["SIM"] and 0 < topics["/truth/fix"] <= used["SIM"]  # the logger paces the map
    assert topics["/reference/XKF1"] == topics["/reference/XKF1/fix"] == used["XKF1"]
    assert topics["/reference/POS"] == topics["/reference/POS/fix"] == used["POS"]
    assert topics["/log"] == 1


def test_references_read_back_equal_the_import_and_match_their_schemas(converted):
    out, log = converted
    r = LogReader(out)
    schemas = r.schemas()
    first = log.references("XKF1")[100]
    got = [(t, m) for _, t, m in r.messages(["/reference/XKF1"])][100]
    assert got[0] == first.time_us
    assert got[1]["lat_rad"] == first.lat_rad and got[1]["vel_n"] == list(first.vel_n)
    jsonschema.validate(got[1], schemas["/reference/XKF1"][2])
    fix = [m for _, _, m in r.messages(["/reference/XKF1/fix"])][100]
    jsonschema.validate(fix, schemas["/reference/XKF1/fix"][2])
    assert fix["latitude"] == pytest.approx(math.degrees(first.lat_rad), abs=1e-12)
    assert schemas["/reference/XKF1/fix"][1] == "foxglove.LocationFix"


def test_messages_are_in_time_order_and_the_report_is_kept(converted):
    out, log = converted
    r = LogReader(out)
    times = [t for _, t, _ in r.messages()]
    assert times == sorted(times)
    assert r.metadata["import"]["truncated_bytes"] == "26"
    assert r.metadata["navsvc"]["command"] == "convert"
    (text,) = [m for _, _, m in r.messages(["/log"])]
    assert "IMU 0 of [0, 1]" in text["message"]


def test_wrong_inputs_and_outputs_are_one_clear_line(tmp_path, capsys):
    assert main(["convert", str(tmp_path / "x.csv"), "-o", str(tmp_path / "o.mcap")]) == 2
    assert main(["convert", str(DATA / "00000004.BIN"), "-o", str(tmp_path / "o.txt")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "convert reads" in err[0] and "writes MCAP" in err[1]


def _tlog_from_dataflash(path, out):
    """A tlog as a ground station would have recorded the flight of ``path`` (IMU 0, GPS, POS, SIM)."""
    from pymavlink import DFReader
    from pymavlink.dialects.v20 import ardupilotmega as mav2

    from navsvc.io.tlog import TlogWriter

    epoch = 1_700_000_000_000_000
    mav = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    r = DFReader.DFReader_binary(str(path))
    with TlogWriter(out) as w:
        while (m := r.recv_match(type=["IMU", "GPS", "POS", "SIM"], strict=True)) is not None:
            kind = m.get_type()
            if kind == "IMU" and m.I == 0:
                msg = mav2.MAVLink_raw_imu_message(
                    m.TimeUS, *(round(a / 9.80665 * 1000) for a in (m.AccX, m.AccY, m.AccZ)),
                    *(round(g * 1000) for g in (m.GyrX, m.GyrY, m.GyrZ)), 0, 0, 0, 0, 0)
            elif kind == "GPS":
                msg = mav2.MAVLink_gps_raw_int_message(
                    m.TimeUS, m.Status, round(m.Lat * 1e7), round(m.Lng * 1e7), round(m.Alt * 1000), 121, 200,
                    round(m.Spd * 100), round(m.GCrs * 100) % 36000, m.NSats, 0, 300, 300, 40, 0, 0)
            elif kind == "POS":
                msg = mav2.MAVLink_global_position_int_message(
                    m.TimeUS // 1000, round(m.Lat * 1e7), round(m.Lng * 1e7), round(m.Alt * 1000), 0, 0, 0, 0, 0)
            elif kind == "SIM":
                msg = mav2.MAVLink_sim_state_message(
                    m.Q1, m.Q2, m.Q3, m.Q4, 0, 0, 0, 0, 0, 0, 0, 0, 0, m.Lat, m.Lng, m.Alt, 0, 0, 0, 0, 0,
                    lat_int=round(m.Lat * 1e7), lon_int=round(m.Lng * 1e7))
            else:
                continue
            w.write(epoch + m.TimeUS + 500, msg.pack(mav))
    r.close()
    return out


def test_a_tlog_converts_with_its_sensors_references_and_truth(tmp_path, capsys):
    tlog = _tlog_from_dataflash(DATA / "00000004.BIN", tmp_path / "f4.tlog")
    out = tmp_path / "f4t.mcap"
    assert main(["convert", str(tlog), "-o", str(out)]) == 0
    assert "codec:" in capsys.readouterr().out
    log = open_dataflash(DATA / "00000004.BIN", DataflashConfig(imu_lanes=1))  # the tlog has IMU 0 alone
    topics = LogReader(out).topics()
    assert topics["/imu"] == log.report.used["IMU"]
    assert topics["/gnss"] == log.report.used["GPS"]
    assert topics["/reference/GLOBAL_POSITION_INT"] == log.report.used["POS"]
    assert topics["/truth"] == log.report.used["SIM"]
    # the codec keeps the autopilot's boot clock: the same instants as the DataFlash log
    imu_bin = [s for s in log.samples() if type(s).__name__ == "ImuSample"]
    imu_mcap = [(t, m) for _, t, m in LogReader(out).messages(["/imu"])]
    assert [t for t, _ in imu_mcap[:50]] == [s.time_us for s in imu_bin[:50]]
    for (_, m), s in list(zip(imu_mcap, imu_bin))[::200]:
        assert m["accel_b"] == pytest.approx(s.accel_b, abs=0.006)  # 1 mG steps
        assert m["gyro_b"] == pytest.approx(s.gyro_b, abs=0.0006)  # 1 mrad/s steps


def test_importer_settings_choose_the_instances_and_bad_ones_name_the_field(tmp_path, capsys):
    out = tmp_path / "imu1.mcap"
    assert main(["convert", str(DATA / "00000004.BIN"), "-o", str(out), "--set", "imu_instance=1", "--set",
                 "imu_lanes=1"]) == 0
    assert "IMU 1 of [0, 1]" in capsys.readouterr().out
    assert {m["sensor_id"] for _, _, m in LogReader(out).messages(["/imu"])} == {1}
    assert main(["convert", str(DATA / "00000004.BIN"), "-o", str(out), "--set", "imu_instnce=1"]) == 2
    assert "imu_instnce" in capsys.readouterr().err
