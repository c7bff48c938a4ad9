"""navsvc convert: a DataFlash log to MCAP, read back."""

import math
from pathlib import Path

import jsonschema
import pytest

from navsvc.cli import main
from navsvc.io.dataflash import open_dataflash
from navsvc.io.mcapread import LogReader

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "ardupilot-sitl"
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
    assert topics["/truth"] == topics["/truth/fix"] == used["SIM"]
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
