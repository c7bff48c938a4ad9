"""``navsvc bench real``: the rows it writes, the frames it sends, the outage windows it chooses."""

import dataclasses
import json
import math

import numpy as np
import pytest

from navsvc.bench import real
from navsvc.cli import main
from navsvc.analysis.compare import track_of
from navsvc.io.dataflash import open_dataflash
from navsvc.types import FixType, GnssFix, ImuSample


def test_quick_rows_have_the_keys_with_finite_values(tmp_path, monkeypatch, capsys):
    data = real.data_folder()
    if not (data / "comma2k19" / "segment").exists():
        pytest.skip(f"shared data not at {data}")
    monkeypatch.setenv("NAVSVC_DATA", str(data))
    out = tmp_path / "real.json"
    assert main(["bench", "real", "--quick", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "targets (issue 12):" in text and "comma2k19" in text
    result = json.loads(out.read_text())
    rows = result["rows"]
    # told, then blind (a live vehicle that tells nothing), each with all GPS and with the outage
    assert [(r["blind"], r["outage_s"]) for r in rows] == [(False, 0.0), (False, 20.0), (True, 0.0), (True, 20.0)]
    for r in rows:
        assert set(real.KEYS) <= set(r)
        assert r["dataset"] == "comma2k19" and r["vehicle"] == "car"
        assert (r["family"], r["split"]) == ("real", "validation")
        assert r["settings"] == ("blind: defaults" if r["blind"] else "defaults")
        assert r["peer_h_rms_aided_m"] is None  # comma's log has no autopilot estimate
        for k in ("h_rms_aided_m", "resets", "good_fixes_rejected_frac", "nis_mean_per_dof"):
            assert math.isfinite(r[k]), k
        assert r["n_ref"] > 100
        # a blind row is held to its told row; the car's log tells nothing, so the two differ only
        # by the live client's wait for parameters that never come
        assert (r["x_told"] is None) == (not r["blind"])
    assert rows[2]["x_told"] == pytest.approx(rows[2]["h_rms_aided_m"] / rows[0]["h_rms_aided_m"])
    assert {(f["family"], f["split"], f["blind"]) for f in result["families"]} == {
        ("real", "validation", False), ("real", "validation", True)}
    assert {t["target"] for t in result["targets_24"]} >= {"blind within 1.25x of told (aided RMS)",
                                                          "lag learnt within 20 ms of the simulator's (blind)"}
    full, cut = rows[:2]
    assert full["outage_end_median_m"] is None and full["reacquire_max_s"] is None
    for k in ("outage_end_median_m", "outage_end_max_m", "end_inside_3sigma_frac", "reacquire_max_s"):
        assert math.isfinite(cut[k]), k
    (a, b), = cut["windows_s"]  # the one 20 s outage mid-way through the minute
    assert b - a == pytest.approx(20.0) and (a + b) / 2 == pytest.approx(30.0, abs=0.5)


def test_no_data_folder_is_said_not_failed(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("NAVSVC_DATA", str(tmp_path / "absent"))
    out = tmp_path / "real.json"
    assert main(["bench", "real", "--quick", "--json", str(out)]) == 0
    assert "nothing to run" in capsys.readouterr().out
    assert json.loads(out.read_text())["rows"] == []


def test_outage_windows():
    assert real.outage_windows(196.0) == [(60.0, 80.0), (120.0, 140.0)]
    assert real.outage_windows(200.0) == [(60.0, 80.0), (120.0, 140.0)]  # 180-200 leaves no GPS after it
    assert real.outage_windows(60.0) == [(20.0, 40.0)]  # one, mid-way
    (a, b), = real.outage_windows(12.0)
    assert (a, b) == pytest.approx((4.0, 8.0))


def test_frames_carry_the_samples_as_a_vehicle_sends_them():
    from pymavlink.dialects.v20 import common as mav2

    imu = [ImuSample(1_000_000 + 10_000 * i, (0.01, -0.02, 0.03), (0.1, 0.2, -9.8)) for i in range(3)]
    fix = GnssFix(1_010_000, int(FixType.RTK_FIXED), math.radians(40.1), math.radians(-105.2), 1601.4,
                  (3.0, -4.0), 0.1, h_acc_m=0.0099, v_acc_m=0.01, vel_acc_m_s=0.05, satellites=25)
    withheld = GnssFix(1_020_000, 3, 0.7, -1.8, 10.0, None, None)
    ds = real.Dataset("t", "pedestrian", imu, [fix, withheld], track_of([fix]), "x")
    sent = list(real.frames(ds, [(1_015_000, 1_025_000)]))
    assert [k for k, _, _ in sent] == ["hb", "imu", "imu", "gps", "imu"]  # IMU first at equal times
    parser = mav2.MAVLink(None)
    msgs = [parser.parse_char(f) for _, _, f in sent]
    assert all(f[0] == 0xFD for _, _, f in sent)  # MAVLink 2
    hr = msgs[1]
    assert hr.get_type() == "HIGHRES_IMU" and hr.fields_updated == 0x3F and hr.time_usec == 1_000_000
    assert (hr.xgyro, hr.zacc) == pytest.approx((0.01, -9.8))
    g = msgs[3]
    assert g.get_type() == "GPS_RAW_INT" and g.fix_type == 6 and g.satellites_visible == 25
    assert (g.lat, g.lon, g.alt) == (401000000, -1052000000, 1601400)
    assert (g.h_acc, g.v_acc, g.vel_acc, g.eph, g.epv) == (10, 10, 50, 65535, 65535)
    assert g.vel == 500 and g.cog == pytest.approx(36000 - 5313, abs=1)


def test_targets_name_the_rows_that_miss():
    row = dict.fromkeys(real.KEYS)
    good = {**row, "dataset": "a", "outage_s": 20.0, "end_inside_3sigma_frac": 1.0, "reacquire_max_s": 0.2,
            "resets": 0, "nis_mean_per_dof": 1.0, "h_rms_aided_m": 0.3, "peer_h_rms_aided_m": 0.4, "aligned_s": 1.0}
    bad = {**good, "dataset": "b", "resets": 2, "nis_mean_per_dof": 0.1, "aligned_s": 1.0}
    gap = {**good, "dataset": "c", "resets": 1, "resets_after_time_jump": 1}  # a gap in the data, not the fixes
    met = {name: (ok, detail) for name, ok, detail in real.targets([good, bad, gap])}
    assert met["no reset forced by good fixes"] == (False, "b/20s 2")
    assert met["NIS per dof in [0.5, 2]"][0] is False
    assert met[">= 90 % of outage ends inside 3 sigma"][0] is True
    assert met["RTK walk aided RMS <= 0.10 m"][0] is None


def test_smoothed_targets_judge_the_outage_rows():
    # GIVEN two outage rows, one the smoother serves (0.1 of the outage RMS, 95 % inside 3 sigma,
    # aided no worse), one it does not, and an all-GPS row that would miss each target
    row = dict.fromkeys(real.KEYS)
    good = {**row, "dataset": "a", "outage_s": 20.0, "outage_rms_m": 2.0, "smoothed_outage_rms_m": 0.2,
            "smoothed_in_3sigma_frac": 0.95, "h_rms_aided_m": 0.02, "smoothed_h_rms_aided_m": 0.01}
    bad = {**good, "dataset": "b", "smoothed_outage_rms_m": 1.0, "smoothed_in_3sigma_frac": 0.6,
           "smoothed_h_rms_aided_m": 0.03}
    all_gps = {**bad, "dataset": "c", "outage_s": 0.0, "outage_rms_m": None, "smoothed_outage_rms_m": None}
    met = {name: (ok, detail) for name, ok, detail in real.targets_29([good, bad, all_gps])}
    # THEN each target names the outage row that misses, with its figure
    assert met["smoothed outage RMS <= 1/4 of real time's"] == (False, "b/20s 0.5")
    assert met[">= 90 % of smoothed epochs inside their 3 sigma"] == (False, "b/20s 0.6")
    assert met["smoothed aided RMS <= real time's (m over)"] == (False, "b/20s 0.01")
    # AND without --smooth nothing is judged
    plain = {**good, "smoothed_outage_rms_m": None, "smoothed_in_3sigma_frac": None, "smoothed_h_rms_aided_m": None}
    assert all(ok is None for _n, ok, _d in real.targets_29([plain]))


def test_scores_of_a_known_run():
    """A run whose errors are set by hand: 1 m north while GPS is given, 5 m at the outage's end
    with a 1 m sigma (outside 3 sigma), the first fused fix 0.4 s after the outage: the 3 m of the
    four epochs before it are still prediction, not aided."""
    from navsvc.analysis.compare import Track
    from navsvc.earth import ned_to_lla
    from navsvc.types import FixOutcome, FixReport

    origin = (math.radians(40.0), math.radians(-105.0), 1600.0)
    t = np.arange(0, 100_000_001, 100_000, dtype=np.int64)  # 10 Hz for 100 s
    ref = np.array([ned_to_lla((0.5 * k, 0.0, 0.0), origin) for k in range(len(t))])
    window = [(40_000_000, 60_000_000)]
    north = np.where((t >= 40_000_000) & (t < 60_000_000), 5.0, 1.0)
    waiting = (t >= 60_000_000) & (t < 60_400_000)
    north[waiting] = 3.0
    sol = np.array([ned_to_lla((0.5 * k + north[k], 0.0, 0.0), origin) for k in range(len(t))])
    fused = [FixReport(int(x), FixOutcome.ACCEPTED, "fused", 0.1, 0.1, 1.0, (1.0, 0.0, 0.0, 0.0, 0.0, 9.0),
                       (1.0,) * 6) for x in range(0, 100_000_001, 200_000) if not 40_000_000 <= x < 60_400_000]
    rejected = FixReport(95_000_000, FixOutcome.REJECTED, "gate", 2.0, 0.0, 1.0, (2.0, 0.0, 0.0, 0.0, 0.0, 0.0),
                         (1.0,) * 6)
    reports = sorted([*fused, rejected], key=lambda r: r.time_us)
    aided = ~((t >= 40_000_000) & (t < 60_400_000))
    run = real.Run(t, sol, np.ones((len(t), 2)), aided, reports, 0, 0, {}, 0.0)
    ds = real.Dataset("known", "car", [ImuSample(0, (0.0,) * 3, (0.0,) * 3)],
                      [GnssFix(0, 3, *origin, None, None)], Track(t, ref), "by hand")
    row = real.score(ds, run, window)
    assert row["h_rms_aided_m"] == pytest.approx(1.0, abs=1e-3)
    # the first 10 s, the 20 s outage and the prediction before the first fix after it are not scored
    assert row["n_ref"] == len(t) - 100 - 200 - int(waiting.sum())
    assert row["outage_end_max_m"] == pytest.approx(5.0, abs=1e-3)
    assert row["end_inside_3sigma_frac"] == 0.0
    assert row["reacquire_max_s"] == pytest.approx(0.4)
    assert row["good_fixes_rejected_frac"] == pytest.approx(1 / len(reports))
    # nu^2/S over the five innovations GPS_RAW_INT can give: 1/5 per fused fix, 4/5 for the rejected one
    assert row["nis_mean_per_dof"] == pytest.approx((len(fused) * 0.2 + 0.8) / len(reports))
    # AND per row: all of it on the north position (1 per fused fix, 4 for the rejected one)
    assert row["nis_mean_by_row"] == pytest.approx(
        {"pos_n": (len(fused) + 4.0) / len(reports), "pos_e": 0.0, "pos_d": 0.0, "vel_n": 0.0, "vel_e": 0.0})
    assert row["peer_nis_mean_per_dof"] is None  # no peer
    ds_peer = dataclasses.replace(ds, peer_nis={"pos_ne": 0.1, "vel": 0.3, "all": 0.2})
    assert real.score(ds_peer, run, window)["peer_nis_mean_per_dof"] is None  # an outage row
    full = real.score(ds_peer, run, [])
    assert full["peer_nis_mean_per_dof"] == 0.2 and full["peer_nis_by_group"] == {"pos_ne": 0.1, "vel": 0.3}


def test_registry_and_the_ardupilot_entry():
    entries = {e.name: e for e in real.registry()}
    assert {"ardupilot-00000001", "rtklib-walk", "comma2k19", "px4-sitl"} <= set(entries)
    # every shared log, half of each family marked validation (within one where the family is odd)
    assert len([e for e in entries.values() if e.family == "ardupilot"]) == 19
    for family in ("ardupilot", "px4", "real"):
        split = [e.split for e in entries.values() if e.family == family]
        assert abs(split.count("validation") - split.count("development")) <= 1, family
    # the logs every earlier setting was chosen on are development
    assert all(entries[f"ardupilot-{n}"].split == "development" for n in ("00000001", "00000002", "00000004",
                                                                         "00000021", "00000003"))
    px4 = entries["px4-sitl"]
    assert (px4.load is None) == (px4.why_not == "no ULog reader yet")
    e = entries["ardupilot-00000004"]
    path = real.data_folder() / e.path
    if not path.exists():
        pytest.skip(f"shared logs not at {path.parent}")
    ds = e.load(path)
    assert (ds.vehicle, ds.reference_name, ds.peer_name) == ("copter", "SIM truth", "XKF1")
    # EKF3's own NIS goes beside the all-GPS row (it flew with every fix), not the outage rows
    assert ds.peer_nis == pytest.approx(open_dataflash(path).ekf_nis) and set(ds.peer_nis) == {
        "pos_ne", "pos_d", "vel", "all"}
    # what a live run reads from the vehicle's parameters: the SITL GPS's lag, and its lack of noise
    assert ds.settings["filter.gps.latency_s"] == pytest.approx(0.2033)
    assert ds.settings["filter.gps.pos_gm_h_m"] == 0.0
    assert 75 < ds.duration_s < 80


def test_time_fit_finds_a_late_track_and_what_is_left():
    from navsvc.analysis.compare import Track
    from navsvc.earth import ned_to_lla

    origin = (math.radians(40.0), math.radians(-105.0), 1600.0)
    t = np.arange(0, 60_000_001, 100_000, dtype=np.int64)
    ref = Track(t, np.array([ned_to_lla((10.0 * k * 0.1, 3.0 * math.sin(0.05 * k), 0.0), origin)
                             for k in range(len(t))]))
    # GIVEN a track that shows the reference 30 ms late, plus a 0.2 m offset east
    ts = np.arange(0, 60_000_001, 10_000, dtype=np.int64)
    late = (ts - 30_000) * 1e-6
    track = Track(ts, np.array([ned_to_lla((10.0 * x, 3.0 * math.sin(0.5 * x) + 0.2, 0.0), origin) for x in late]))
    epochs = t[(t > 1_000_000) & (t < 59_000_000)]
    shift_ms, rms = real.time_fit(track, ref, epochs)
    # THEN it fits 30 ms earlier, with the offset left (10 m/s x 30 ms = 0.3 m of it was timing)
    assert shift_ms == pytest.approx(-30.0) and rms == pytest.approx(0.2, abs=0.01)
    # and a track with no timing error has no minimum inside the span but at 0
    assert real.time_fit(ref, ref, epochs)[0] == 0.0
