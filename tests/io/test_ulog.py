"""The PX4 ULog importer: the shared SITL log, PX4's older field names, damage, and convert."""

import math
import types
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pyulog", reason="reading ULog needs pyulog (a base dependency)")

from navsvc.cli import main  # noqa: E402
from navsvc.earth import lla_to_ned_array  # noqa: E402
from navsvc.errors import InputError  # noqa: E402
from navsvc.io.mcapread import LogReader  # noqa: E402
from navsvc.io.ulog import UlogConfig, _Importer, open_ulog, px4_reproject  # noqa: E402
from navsvc.types import GnssFix, ImuSample  # noqa: E402
from navsvc.bench.real import data_folder  # noqa: E402

LOG = data_folder() / "px4-sitl" / "sample_px4_events.ulg"
needs_log = pytest.mark.skipif(not LOG.exists(), reason=f"shared data not found at {LOG}")


@pytest.fixture(scope="module")
def log():
    return open_ulog(LOG)


@needs_log
def test_the_sitl_log_gives_imu_gnss_and_ekf2_in_si_units(log):
    s = list(log.samples())
    imu = [x for x in s if isinstance(x, ImuSample)]
    gnss = [x for x in s if isinstance(x, GnssFix)]
    assert len(imu) == log.report.used["sensor_combined"] == 7783
    assert len(gnss) == log.report.used["vehicle_gps_position"] == 583
    assert [x.time_us for x in s] == sorted(x.time_us for x in s)
    assert imu[0].accel_b[2] == pytest.approx(-9.81, abs=0.1)  # FRD specific force at rest
    assert log.imu_rate_hz == pytest.approx(250.0)
    assert sum(x.mag_b is not None for x in imu) > 0.9 * len(imu)
    fix = gnss[-1]
    assert math.degrees(fix.lat_rad) == pytest.approx(47.3977, abs=1e-3) and fix.alt_m == pytest.approx(488, abs=3)
    assert fix.fix_type == 3 and fix.h_acc_m == pytest.approx(0.3, abs=0.05) and fix.vel_ne is not None
    ekf = log.references("EKF2")
    assert len(ekf) == log.report.used["vehicle_local_position"] > 200
    assert ekf[0].quat_nb is not None and ekf[0].vel_n is not None
    assert log.references("GPOS")
    assert "vehicle_global_position_groundtruth" in log.report.missing


@needs_log
def test_the_logs_parameters_give_latency_and_declination(log):
    s = log.filter_settings()
    assert s["gps.latency_s"] == pytest.approx(0.110)  # EKF2_GPS_DELAY 110 ms
    assert math.degrees(s["align.mag_declination_rad"]) == pytest.approx(3.323, abs=1e-3)
    assert "gps.lever_arm_b" not in s  # EKF2_GPS_POS_* are 0 in this log
    assert s["vehicle"] == "multirotor"  # vehicle_status.system_type 2, a quadrotor


@needs_log
def test_ekf2_local_position_maps_onto_its_global_position(log):
    # vehicle_local_position through PX4's projection lands where vehicle_global_position says
    gpos = {r.time_us: r for r in log.references("GPOS")}
    pairs = [(r, gpos[r.time_us]) for r in log.references("EKF2") if r.time_us in gpos]
    assert len(pairs) > 50
    a = np.array([[r.lat_rad, r.lon_rad, r.alt_m] for r, _ in pairs])
    b = np.array([[g.lat_rad, g.lon_rad, g.alt_m] for _, g in pairs])
    d = lla_to_ned_array(a[:, 0], a[:, 1], a[:, 2], tuple(b[0])) - lla_to_ned_array(b[:, 0], b[:, 1], b[:, 2], tuple(b[0]))
    assert np.abs(d[:, :2]).max() < 0.02


def test_px4_reprojection_agrees_with_wgs84_locally():
    lat, lon = px4_reproject(47.0, 8.0, np.array([100.0, 0.0, -300.0]), np.array([0.0, 200.0, 50.0]))
    ned = lla_to_ned_array(lat, lon, np.zeros(3), (math.radians(47.0), math.radians(8.0), 0.0))
    # PX4's sphere against WGS-84: within 0.5 % of the offset
    assert ned[:, 0] == pytest.approx([100.0, 0.0, -300.0], rel=5e-3, abs=0.5)
    assert ned[:, 1] == pytest.approx([0.0, 200.0, 50.0], rel=5e-3, abs=0.5)


def _fake_ulog(topics: dict, params=None):
    """A stand-in for pyulog's ULog with the attributes the importer reads."""
    data = [types.SimpleNamespace(name=n, multi_id=i, data={k: np.asarray(v) for k, v in d.items()})
            for (n, i), d in topics.items()]
    return types.SimpleNamespace(data_list=data, initial_parameters=params or {}, changed_parameters=[],
                                 dropouts=[], logged_messages=[])


def test_older_px4_field_names_and_vehicle_imu_instances():
    n = 5
    t = np.arange(n) * 4000 + 1_000_000
    imu = {"timestamp": t, "timestamp_sample": t - 100, "delta_angle_dt": np.full(n, 4000),
           "delta_velocity_dt": np.full(n, 4000)}
    for i, (g, a) in enumerate(zip((0.01, 0.0, 0.0), (0.0, 0.0, -9.8))):
        imu[f"delta_angle[{i}]"] = np.full(n, g * 0.004)
        imu[f"delta_velocity[{i}]"] = np.full(n, a * 0.004)
    other = {k: v.copy() for k, v in imu.items()}
    gps = {"timestamp": t[[0, 3]], "lat": np.array([473977420, 473977421]), "lon": np.array([85455940, 85455940]),
           "alt": np.array([488000, 488010]), "fix_type": np.array([3, 3]), "eph": np.array([0.5, 0.5]),
           "epv": np.array([0.8, 0.8]), "vel_n_m_s": np.array([1.0, 1.0]), "vel_e_m_s": np.array([0.0, 0.0]),
           "vel_d_m_s": np.array([0.0, 0.0]), "vel_ned_valid": np.array([1, 1]), "s_variance_m_s": np.array([0.2, 0.2])}
    fake = _fake_ulog({("vehicle_imu", 0): imu, ("vehicle_imu", 1): other, ("vehicle_gps_position", 0): gps},
                      {"EKF2_GPS_DELAY": 200.0, "EKF2_GPS_POS_X": 0.3, "EKF2_IMU_POS_X": 0.1})
    log = _Importer(Path("fake.ulg"), fake, UlogConfig(imu_instance=1)).run()
    s = list(log.samples())
    imu_s = [x for x in s if isinstance(x, ImuSample)]
    fixes = [x for x in s if isinstance(x, GnssFix)]
    assert len(imu_s) == 5 and imu_s[0].sensor_id == 1 and imu_s[0].time_us == 999_900  # timestamp_sample
    assert imu_s[0].gyro_b[0] == pytest.approx(0.01) and imu_s[0].accel_b[2] == pytest.approx(-9.8)
    assert log.report.dropped == {"vehicle_imu of other instances": 5}
    assert math.degrees(fixes[0].lat_rad) == pytest.approx(47.397742) and fixes[1].alt_m == pytest.approx(488.01)
    assert fixes[0].vel_ne == (1.0, 0.0) and fixes[0].vel_acc_m_s == 0.2
    st = log.filter_settings()
    assert st["gps.latency_s"] == 0.2 and st["gps.lever_arm_b"] == pytest.approx([0.2, 0.0, 0.0])
    assert "imu.gyro_bias_sigma" not in st  # 250 Hz: an integrated signal


def test_bad_values_are_counted_and_a_missing_field_is_one_note():
    t = np.arange(4) * 4000
    sc = {"timestamp": t, **{f"gyro_rad[{i}]": np.zeros(4) for i in range(3)},
          **{f"accelerometer_m_s2[{i}]": np.array([0.0, np.nan, 0.0, 0.0]) for i in range(3)}}
    gps = {"timestamp": t, "latitude_deg": np.full(4, 47.0), "longitude_deg": np.full(4, 8.0)}  # no altitude
    log = _Importer(Path("f.ulg"), _fake_ulog({("sensor_combined", 0): sc, ("sensor_gps", 0): gps}),
                    UlogConfig()).run()
    assert log.report.dropped["sensor_combined not finite"] == 1
    assert log.report.used["sensor_combined"] == 3
    assert any("sensor_gps: no field altitude_msl_m" in n for n in log.report.notes)


def test_not_a_ulog_and_no_vehicle_topics_are_one_line_errors(tmp_path):
    junk = tmp_path / "x.ulg"
    junk.write_bytes(b"\x00" * 100)
    with pytest.raises(InputError, match="not a PX4 ULog"):
        open_ulog(junk)
    with pytest.raises(InputError, match="no such file"):
        open_ulog(tmp_path / "none.ulg")
    with pytest.raises(InputError, match="not a vehicle log"):
        _Importer(Path("e.ulg"), _fake_ulog({("cpuload", 0): {"timestamp": np.arange(3)}}), UlogConfig()).run()


@needs_log
def test_a_damaged_log_imports_what_is_readable(tmp_path):
    data = bytearray(LOG.read_bytes())
    data[len(data) // 3: len(data) // 3 + 5000] = b"\x55" * 5000
    bad = tmp_path / "bad.ulg"
    bad.write_bytes(bytes(data))
    log = open_ulog(bad)
    assert 7000 < log.report.used["sensor_combined"] < 7783
    assert any("damaged" in n for n in log.report.notes)


@needs_log
def test_convert_writes_every_topic_and_the_samples(tmp_path, log):
    out = tmp_path / "px4.mcap"
    assert main(["convert", str(LOG), "-o", str(out)]) == 0
    r = LogReader(out)
    topics = r.topics()
    assert topics["/imu"] == 7783 and topics["/reference/EKF2/fix"] == len(log.references("EKF2"))
    for d in log.ulog.data_list:
        name = f"/px4/{d.name}" + (f"/{d.multi_id}" if d.multi_id else "")
        assert topics[name] == len(d.data["timestamp"]), name
    assert topics["/px4/log"] == len(log.ulog.logged_messages)
    first = next(m for _, _, m in r.messages(["/px4/sensor_combined"]))
    assert len(first["gyro_rad"]) == 3 and first["accelerometer_m_s2"][2] == pytest.approx(-9.82, abs=0.05)
    times = [t for _, t, _ in r.messages()]
    assert times == sorted(times)
