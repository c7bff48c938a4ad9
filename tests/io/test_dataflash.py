"""The DataFlash importer on the shared ArduPilot SITL logs, checked against pymavlink's DFReader."""

import math
import struct
from pathlib import Path

import numpy as np
import pytest

from navsvc.analysis.compare import compare, track_of
from navsvc.errors import InputError
from navsvc.io.dataflash import DataflashConfig, open_dataflash
from navsvc.rotation import euler_to_quat
from navsvc.types import GnssFix, ImuSample, ReferenceSample, TruthSample
from navsvc.bench.real import data_folder

DATA = data_folder() / "ardupilot-sitl"
LOGS = ["00000001.BIN", "00000004.BIN"]
pytestmark = pytest.mark.skipif(not (DATA / LOGS[0]).exists(), reason=f"shared logs not at {DATA}")

DFReader = pytest.importorskip("pymavlink.DFReader")


def _raw(path, types):
    """Every record of ``types`` as DFReader decodes it: {type: [dict, ...]}."""
    r = DFReader.DFReader_binary(str(path))
    out = {t: [] for t in types}
    while (m := r.recv_match(type=list(types), strict=True)) is not None:
        out[m.get_type()].append(m.to_dict())
    r.close()
    return out


def _split(log):
    """The IMU samples (the chosen instance's), the fixes, the truth, and every sample."""
    s = list(log.samples())
    return ([x for x in s if isinstance(x, ImuSample)],
            [x for x in s if isinstance(x, GnssFix)], [x for x in s if isinstance(x, TruthSample)], s)


def test_the_other_imu_instances_are_given_for_the_lanes(log4, raw4):
    # GIVEN a log of two IMU instances
    s = list(log4.samples(lanes=True))
    assert {x.sensor_id for x in log4.samples() if isinstance(x, ImuSample)} == {0}  # for one navigator
    by_id = {i: [x for x in s if isinstance(x, ImuSample) and x.sensor_id == i] for i in (0, 1)}
    raw1 = [m for m in raw4["IMU"] if m["I"] == 1]
    # THEN both come, each whole, in time order among the rest, each with the compass
    assert len(by_id[1]) == len(raw1) and len(by_id[0]) == len(by_id[1])
    assert [x.gyro_b for x in by_id[1]] == [(m["GyrX"], m["GyrY"], m["GyrZ"]) for m in raw1]
    assert all(x.mag_b is not None for x in by_id[1][10:])
    assert log4.report.used["IMU"] == 2 * len(raw1) and "IMU of other instances" not in log4.report.dropped
    # AND with one lane asked for, the other is dropped and counted
    one = open_dataflash(DATA / "00000004.BIN", DataflashConfig(imu_lanes=1))
    assert {x.sensor_id for x in one.samples(lanes=True) if isinstance(x, ImuSample)} == {0}
    assert one.report.dropped["IMU of other instances"] == len(raw1)


@pytest.fixture(scope="module")
def log4():
    return open_dataflash(DATA / "00000004.BIN")


@pytest.fixture(scope="module")
def raw4():
    return _raw(DATA / "00000004.BIN", ["IMU", "MAG", "GPS", "GPA", "SIM", "XKF1", "ORGN", "POS"])


def test_imu_fields_are_the_raw_values_in_si(log4, raw4):
    imu, _, _, _ = _split(log4)
    raw = [m for m in raw4["IMU"] if m["I"] == 0]
    assert len(imu) == len(raw)
    for s, m in zip(imu[::97], raw[::97]):
        assert s.time_us == m["TimeUS"]
        assert s.gyro_b == (m["GyrX"], m["GyrY"], m["GyrZ"])  # rad/s as logged
        assert s.accel_b == (m["AccX"], m["AccY"], m["AccZ"])  # m/s^2 as logged
        assert s.sensor_id == 0
    # FRD: at rest before take-off the specific force points up, i.e. -z
    assert imu[0].accel_b[2] == pytest.approx(-9.8, abs=0.05)


def test_each_imu_sample_carries_the_latest_compass_reading_in_gauss(log4, raw4):
    imu, _, _, _ = _split(log4)
    mag = [m for m in raw4["MAG"] if m["I"] == 0]
    t_mag = np.array([m["TimeUS"] for m in mag])
    for s in imu[5::61]:
        j = np.searchsorted(t_mag, s.time_us, side="right") - 1
        m = mag[j]
        assert s.mag_b == (m["MagX"] / 1000, m["MagY"] / 1000, m["MagZ"] / 1000)  # milligauss in the log
    # a level compass reading plus the logged declination gives the simulator's heading at rest
    s, truth = imu[0], next(x for x in log4.samples() if isinstance(x, TruthSample))
    heading = math.atan2(-s.mag_b[1], s.mag_b[0]) + log4.declination_rad
    yaw_truth = math.atan2(2 * (truth.quat_nb[0] * truth.quat_nb[3] + truth.quat_nb[1] * truth.quat_nb[2]),
                           1 - 2 * (truth.quat_nb[2] ** 2 + truth.quat_nb[3] ** 2))
    assert abs(math.remainder(heading - yaw_truth, math.tau)) < math.radians(3)


def test_parameters_are_read_from_parm(log4):
    assert log4.params["SIM_GPS_DELAY"] == 1.0 and log4.params["SIM_GPS_HZ"] == 5.0
    assert log4.declination_rad == pytest.approx(0.2076, abs=1e-4)
    # SITL delays its GPS by SIM_GPS_DELAY samples at SIM_GPS_HZ (the 200 ms the data README
    # measured), and its fixes come 3.3 ms later still (vehicleparams.SITL_FIX_LATE_S)
    assert log4.gps_latency_s == pytest.approx(0.2033)
    # SIM_GPS_NOISE 0 and no glitch: the simulated GPS has no error but its lag
    assert log4.gps_error_free
    # and its IMU is logged at 25 Hz: sampled, so the gyro bias may wander faster
    assert log4.imu_rate_hz == pytest.approx(25.0, rel=0.01)
    assert log4.filter_settings() == {"align.mag_declination_rad": log4.declination_rad, "gps.latency_s": 0.2033,
                                      "gps.pos_gm_h_m": 0.0, "gps.pos_gm_v_m": 0.0,
                                      "gps.receiver_accuracy": False, "gps.pos_sigma_m": 0.01,
                                      "gps.alt_sigma_m": 0.01, "gps.vel_sigma_m_s": 0.03,
                                      "gps.pos_floor_m": 0.01, "gps.rtk_floor_m": 0.01,
                                      "gps.time_sigma_s": 0.0035,
                                      "imu.gyro_bias_sigma": 5e-4, "vehicle": "multirotor",
                                      # its IMU logged after the 20 Hz accelerometer filter (INS_ACCEL_FILTER)
                                      "imu.delay_s": pytest.approx(0.011254, abs=1e-6),
                                      # and SITL's world is ArduPilot's 6378100 m sphere
                                      "gps.world_radius_m": 6378100.0}


def test_gnss_fields_are_converted_from_the_raw_values(log4, raw4):
    _, gnss, _, _ = _split(log4)
    raw, gpa = raw4["GPS"], raw4["GPA"]
    assert len(gnss) == len(raw) == len(gpa)
    for s, m, a in list(zip(gnss, raw, gpa))[::23]:
        assert s.time_us == m["TimeUS"] == a["TimeUS"]
        assert s.fix_type == m["Status"]
        assert s.lat_rad == math.radians(m["Lat"]) and s.lon_rad == math.radians(m["Lng"])
        assert s.alt_m == m["Alt"]
        crs = math.radians(m["GCrs"])
        assert s.vel_ne == pytest.approx((m["Spd"] * math.cos(crs), m["Spd"] * math.sin(crs)), abs=1e-12)
        assert s.vel_d == m["VZ"]
        assert (s.h_acc_m, s.v_acc_m, s.vel_acc_m_s) == (a["HAcc"], a["VAcc"], a["SAcc"])
        assert s.satellites == m["NSats"]
        assert s.yaw_rad is None  # YAcc 0: no receiver heading
    moving = [s for s in gnss if math.hypot(*s.vel_ne) > 5.0]
    assert moving, "the mission flies at up to 10 m/s"


def test_truth_fields_and_attitude_convention(log4, raw4):
    _, _, truth, _ = _split(log4)
    raw = raw4["SIM"]
    assert len(truth) == len(raw)
    for s, m in list(zip(truth, raw))[::41]:
        assert s.time_us == m["TimeUS"]
        assert (s.lat_rad, s.lon_rad, s.alt_m) == (math.radians(m["Lat"]), math.radians(m["Lng"]), m["Alt"])
        q = np.array([m["Q1"], m["Q2"], m["Q3"], m["Q4"]])
        np.testing.assert_allclose(s.quat_nb, q / np.linalg.norm(q), atol=1e-12)
        # the logged quaternion is body->NED: the same rotation as the logged Euler angles
        qe = euler_to_quat(*np.radians([m["Roll"], m["Pitch"], m["Yaw"]]))
        assert abs(abs(np.dot(qe, s.quat_nb)) - 1.0) < 1e-6


def test_truth_velocity_differenced_from_sim_agrees_with_ekf3(log4):
    _, _, truth, _ = _split(log4)
    ekf = log4.references("XKF1")
    t_e = np.array([r.time_us for r in ekf])
    v_e = np.array([r.vel_n for r in ekf])
    t_t = np.array([s.time_us for s in truth])
    v_t = np.array([s.vel_n for s in truth])
    v_ei = np.stack([np.interp(t_t, t_e + 70_000, v_e[:, k]) for k in range(3)], axis=1)
    rms = np.sqrt(np.mean(np.sum((v_t - v_ei)[:, :2] ** 2, axis=1)))
    assert np.abs(v_t[:, :2]).max() > 8.0
    assert rms < 0.2, rms  # a sign or unit slip would be metres per second


def test_xkf1_reference_fields(log4, raw4):
    ekf = log4.references("XKF1")
    raw = [m for m in raw4["XKF1"] if m["C"] == 0]
    orgn = [m for m in raw4["ORGN"] if m["Type"] == 0][-1]
    assert len(ekf) == len(raw)
    for r, m in list(zip(ekf, raw))[::37]:
        assert r.source == "XKF1" and r.time_us == m["TimeUS"]
        assert r.vel_n == (m["VN"], m["VE"], m["VD"])
        assert r.alt_m == pytest.approx(orgn["Alt"] - m["PD"], abs=1e-9)
        qe = euler_to_quat(*np.radians([m["Roll"], m["Pitch"], m["Yaw"]]))
        np.testing.assert_allclose(r.quat_nb, qe, atol=1e-12)
    # XKF1's NE offsets about ORGN map back onto the autopilot's own lat/lon (POS) to a centimetre
    r = compare(track_of(ekf), track_of(log4.references("POS")))
    assert r["n"] == len(ekf) - 1 and r["h_rms_m"] < 0.02 and r["v_rms_m"] < 0.02


def test_pos_reference_fields(log4, raw4):
    pos = log4.references("POS")
    assert len(pos) == len(raw4["POS"])
    for r, m in list(zip(pos, raw4["POS"]))[::53]:
        assert (r.time_us, r.lat_rad, r.lon_rad, r.alt_m) == (
            m["TimeUS"], math.radians(m["Lat"]), math.radians(m["Lng"]), m["Alt"])
        assert r.vel_n is None and r.quat_nb is None


@pytest.mark.parametrize("name", LOGS)
def test_both_logs_counts_order_and_summary(name):
    log = open_dataflash(DATA / name)
    imu, gnss, truth, s = _split(log)
    t = [x.time_us for x in s]
    assert t == sorted(t)
    raw = DFReader.DFReader_binary(str(DATA / name))
    count = {n: raw.counts[raw.name_to_id[n]] for n in ("IMU", "GPS", "SIM", "XKF1", "POS")}
    raw.close()
    rep = log.report
    assert len(imu) == count["IMU"] // 2 and rep.instances["IMU"] == (0, 1) and rep.chosen["IMU"] == 0
    assert len(gnss) == count["GPS"] and len(truth) == count["SIM"]
    n_xkf1 = len(log.references("XKF1"))
    assert n_xkf1 + rep.dropped["XKF1 of other instances"] == count["XKF1"] and rep.instances["XKF1"] == (0, 1)
    assert abs(2 * n_xkf1 - count["XKF1"]) <= 1  # two cores at the same rate
    assert len(log.references("POS")) == count["POS"]
    assert rep.used["IMU"] == 2 * len(imu) and "IMU of other instances" not in rep.dropped
    assert rep.missing == ("SIM2",)
    assert "BARO" in rep.skipped and "XKQ" in rep.skipped and "IMU" not in rep.skipped
    assert rep.origin == pytest.approx((math.radians(-35.3632621), math.radians(149.1652374), 584.09))
    assert rep.start_us == t[0] and rep.end_us == t[-1]
    text = rep.summary()
    assert "IMU 0 of [0, 1]" in text and "SIM2" in text and "UTC" in text
    # the mission spans 78 s / 196 s; the IMU at 25 Hz per instance
    rate = (len(imu) - 1) / ((imu[-1].time_us - imu[0].time_us) * 1e-6)
    assert rate == pytest.approx(25.0, rel=0.02)


def test_gps_week_and_ms_give_the_date_of_the_flight(log4, raw4):
    m = raw4["GPS"][-1]
    gps_us = m["GWk"] * 604_800_000_000 + m["GMS"] * 1000
    assert abs(log4.report.gps_epoch_us + m["TimeUS"] - gps_us) < 1000
    assert "2021-09-07" in log4.report.summary()


def test_other_instances_are_chosen_by_config():
    log = open_dataflash(DATA / "00000004.BIN", DataflashConfig(imu_instance=1, ekf_core=1))
    imu, _, _, _ = _split(log)
    assert imu and all(s.sensor_id == 1 for s in imu)
    assert log.report.chosen == {"IMU": 1, "MAG": 0, "GPS": 0, "GPA": 0, "XKF1": 1, "XKF4": 1}
    raw = _raw(DATA / "00000004.BIN", ["XKF1"])["XKF1"]
    core1 = [m for m in raw if m["C"] == 1]
    assert [r.vel_n for r in log.references("XKF1")] == [(m["VN"], m["VE"], m["VD"]) for m in core1]


def test_an_absent_instance_is_reported_not_invented():
    log = open_dataflash(DATA / "00000004.BIN", DataflashConfig(imu_instance=3))
    imu, gnss, _, _ = _split(log)
    assert not imu and gnss
    assert any("IMU: instance 3 not in the log" in n for n in log.report.notes)


def test_the_truncated_tail_of_a_real_log_is_measured(log4):
    # 00000004.BIN ends 26 bytes into a record
    assert log4.report.truncated_bytes == 26


def test_a_log_cut_mid_record_keeps_every_whole_record(tmp_path):
    data = (DATA / "00000004.BIN").read_bytes()
    cut = tmp_path / "cut.BIN"
    cut.write_bytes(data[: len(data) // 2 + 7])
    log = open_dataflash(cut)
    full = open_dataflash(DATA / "00000004.BIN")
    n_cut = len(list(log.samples()))
    assert 0.4 * len(list(full.samples())) < n_cut < 0.6 * len(list(full.samples()))
    assert 0 < log.report.truncated_bytes < 256
    a = list(log.samples())
    # the last truth sample's velocity is differenced one-sided at the cut: compare up to it
    last_truth = max(i for i, x in enumerate(a) if isinstance(x, TruthSample))
    assert a[:last_truth] == list(full.samples())[:last_truth]


def _without(path, drop, out):
    """A copy of a DataFlash log without the records of the ``drop`` types."""
    r = DFReader.DFReader_binary(str(path))
    data = Path(path).read_bytes()
    recs = []
    for f in r.formats.values():
        if f.name in drop:
            continue
        recs += [(int(o), f.len) for o in r.offsets[f.type] if o + f.len <= len(data)]
    r.close()
    out.write_bytes(b"".join(data[o:o + n] for o, n in sorted(recs)))
    return out


def test_missing_types_are_named_and_what_depends_on_them_said(tmp_path):
    p = _without(DATA / "00000004.BIN", {"GPA", "SIM", "ORGN"}, tmp_path / "less.BIN")
    log = open_dataflash(p)
    imu, gnss, truth, _ = _split(log)
    rep = log.report
    assert imu and gnss and not truth
    assert all(g.h_acc_m is None and g.vel_acc_m_s is None for g in gnss)
    assert not log.references("XKF1") and log.references("POS")
    assert {"GPA", "SIM", "ORGN"} <= set(rep.missing)
    notes = " ".join(rep.notes)
    assert "no GPA" in notes and "no EKF origin" in notes
    assert rep.dropped["XKF1 without an origin"] == 785


def test_files_that_are_not_usable_logs_raise_input_error(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        open_dataflash(tmp_path / "absent.BIN")
    junk = tmp_path / "junk.BIN"
    junk.write_bytes(bytes(range(256)) * 40)
    with pytest.raises(InputError):
        open_dataflash(junk)
    no_nav = _without(DATA / "00000004.BIN", {"IMU", "GPS"}, tmp_path / "nonav.BIN")
    with pytest.raises(InputError, match="no IMU or GPS"):
        open_dataflash(no_nav)


def test_references_are_time_ordered_and_typed(log4):
    refs = log4.references()
    assert all(isinstance(r, ReferenceSample) for r in refs)
    assert [r.time_us for r in refs] == sorted(r.time_us for r in refs)
    assert {r.source for r in refs} == {"XKF1", "POS"}


def test_damage_inside_a_log_is_skipped_measured_and_quiet(tmp_path, capfd):
    data = (DATA / "00000004.BIN").read_bytes()
    mid = len(data) // 2
    bad = tmp_path / "damaged.BIN"
    bad.write_bytes(data[:mid] + bytes(range(7, 107)) + data[mid:])
    log = open_dataflash(bad)
    full = open_dataflash(DATA / "00000004.BIN")
    assert log.report.garbage_bytes >= 100
    assert any("frame no record" in n for n in log.report.notes)
    # at most the one record the damage split is lost
    assert len(full.references()) - 1 <= len(log.references()) <= len(full.references())
    assert abs(len(list(log.samples())) - len(list(full.samples()))) <= 1
    assert capfd.readouterr().err == ""


def _with_second_gps(path, out, dlat_deg=1e-4):
    """A copy of a log where every GPS and GPA record is followed by an instance-1 twin,
    its latitude moved by ``dlat_deg``."""
    r = DFReader.DFReader_binary(str(path))
    data = bytearray(Path(path).read_bytes())
    gps, gpa = r.formats[r.name_to_id["GPS"]], r.formats[r.name_to_id["GPA"]]
    twins = {}
    def at(fmt, col):  # byte offset of a field in a record
        return 3 + struct.calcsize("<" + "".join(DFReader.FORMAT_TO_STRUCT[c][0] for c in fmt.format[:fmt.colhash[col]]))

    lat_at = at(gps, "Lat")
    for fmt in (gps, gpa):
        inst_at = at(fmt, "I")
        for o in r.offsets[fmt.type]:
            rec = bytearray(data[o:o + fmt.len])
            rec[inst_at] = 1
            if fmt is gps:
                lat = struct.unpack_from("<i", rec, lat_at)[0]
                struct.pack_into("<i", rec, lat_at, lat + round(dlat_deg * 1e7))
            twins[o + fmt.len] = bytes(rec)
    r.close()
    pieces, last = [], 0
    for at in sorted(twins):
        pieces += [bytes(data[last:at]), twins[at]]
        last = at
    pieces.append(bytes(data[last:]))
    out.write_bytes(b"".join(pieces))
    return out


def test_several_gps_instances_are_told_apart_and_each_gets_its_own_accuracies(tmp_path):
    p = _with_second_gps(DATA / "00000004.BIN", tmp_path / "twogps.BIN")
    first = open_dataflash(p)
    second = open_dataflash(p, DataflashConfig(gps_instance=1))
    assert first.report.instances["GPS"] == (0, 1) == second.report.instances["GPS"]
    _, g0, _, _ = _split(first)
    _, g1, _, _ = _split(second)
    assert len(g0) == len(g1) == 392
    assert all(f.sensor_id == 0 for f in g0) and all(f.sensor_id == 1 for f in g1)
    dlat = np.array([b.lat_rad - a.lat_rad for a, b in zip(g0, g1)])
    np.testing.assert_allclose(dlat, math.radians(1e-4), atol=1e-12)
    assert all(f.h_acc_m == 0.3 for f in g1)
    assert first.report.dropped["GPS of other instances"] == 392


def test_an_ekf2_log_gives_its_nkf1_reference(tmp_path):
    # the same log with its XKF1 format renamed NKF1: EKF2 logs the same fields under that name
    r = DFReader.DFReader_binary(str(DATA / "00000004.BIN"))
    fmt_off = [o for o in r.offsets[0x80]]
    r.close()
    data = bytearray((DATA / "00000004.BIN").read_bytes())
    renamed = 0
    for o in fmt_off:
        if data[o + 5:o + 9] == b"XKF1":  # FMT body: Type, Length, Name[4], ...
            data[o + 5:o + 9] = b"NKF1"
            renamed += 1
    assert renamed == 1
    p = tmp_path / "ekf2.BIN"
    p.write_bytes(bytes(data))
    log = open_dataflash(p)
    full = open_dataflash(DATA / "00000004.BIN")
    assert not log.references("XKF1")
    assert [(x.time_us, x.lat_rad, x.vel_n) for x in log.references("NKF1")] == [
        (x.time_us, x.lat_rad, x.vel_n) for x in full.references("XKF1")]
    assert log.report.chosen["NKF1"] == 0 and "XKF1/NKF1" not in log.report.missing


def test_the_summary_says_what_was_cut_and_missing(tmp_path):
    p = _without(DATA / "00000004.BIN", {"XKF1", "SIM"}, tmp_path / "noekf.BIN")
    text = open_dataflash(p).report.summary()
    assert "missing: SIM, SIM2, XKF1/NKF1" in text
    assert "the last 26 bytes are a record cut short" in open_dataflash(DATA / "00000004.BIN").report.summary()


@pytest.mark.parametrize("firmware,kind", [(b"ArduCopter", "multirotor"), (b"ArduRover ", "car"),
                                           (b"ArduPlane ", "plane"), (b"ArduSub   ", None)])
def test_the_vehicle_kind_is_the_firmware_the_log_names(tmp_path, firmware, kind):
    # the shared log's first MSG ("ArduCopter V4.1.0-dev ...") with another firmware's name
    data = (DATA / "00000004.BIN").read_bytes()
    assert data.count(b"ArduCopter V") == 1
    p = tmp_path / "other.BIN"
    p.write_bytes(data.replace(b"ArduCopter", firmware))
    log = open_dataflash(p)
    assert log.vehicle == kind and log.filter_settings().get("vehicle") == kind


def test_ekf3s_test_ratios_give_its_nis_per_dof(tmp_path):
    # GIVEN the log with every XKF4 record's roots set: SV 0.10, SP 0.20, SH 0 (never tested)
    r = DFReader.DFReader_binary(str(DATA / "00000004.BIN"))
    fmt = next(f for f in r.formats.values() if f.name == "XKF4")
    offsets = list(r.offsets[fmt.type])
    r.close()
    assert fmt.format.startswith("QBccc")  # TimeUS, C, then the int16 centi-roots SV, SP, SH
    data = bytearray((DATA / "00000004.BIN").read_bytes())
    for o in offsets:
        data[o + 12:o + 18] = struct.pack("<hhh", 10, 20, 0)
    p = tmp_path / "ratios.BIN"
    p.write_bytes(bytes(data))
    nis = open_dataflash(p).ekf_nis
    # THEN each root stands for its 0.01 step's mean square, times the 5-sigma gate squared
    vel, pos = (0.10 ** 2 + 0.01 * 0.10 + 1e-4 / 3) * 25, (0.20 ** 2 + 0.01 * 0.20 + 1e-4 / 3) * 25
    assert nis == pytest.approx({"vel": vel, "pos_ne": pos, "all": (3 * vel + 2 * pos) / 5})
    # AND a log without the records has none, and does not call them missing
    bare = open_dataflash(_without(DATA / "00000004.BIN", {"XKF4"}, tmp_path / "noxkf4.BIN"))
    assert bare.ekf_nis is None and "XKF4" not in bare.report.missing


def test_ekf3s_nis_on_the_shared_log_is_its_innovations_over_its_noise(log4):
    # EKF3 takes the GPS velocity at EK3_VELNE_M_NSE (0.3 m/s) at least, so its NIS is at most
    # about its velocity innovations' mean square (XKF3) over that squared: its P makes it less,
    # the logged roots' 0.01 steps a little more where the ratios are small (1.3x on 00000001)
    raw = _raw(DATA / "00000004.BIN", ["XKF3"])["XKF3"]
    iv = np.array([[m["IVN"], m["IVE"], m["IVD"]] for m in raw if m["C"] == 0])
    bound = float(np.mean(iv ** 2)) / log4.params["EK3_VELNE_M_NSE"] ** 2
    assert 0.3 * bound < log4.ekf_nis["vel"] < 1.5 * bound
