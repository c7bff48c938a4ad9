"""``navsvc report``: figures and summary from a synthetic log with known errors."""

import json
import math

import numpy as np
import pytest

from navsvc.cli import main
from navsvc.earth import ned_to_lla
from navsvc.rotation import euler_to_quat, quat_mul
from navsvc.io.mcaplog import McapLogger
from navsvc.analysis.report import cep, outages, report, rms
from navsvc.types import (EventKind, FixOutcome, FixReport, GnssFix, NavEvent, NavMode, NavSolution,
                          TruthSample)
from navsvc.bench.real import data_folder

ORIGIN = (0.78, 0.26, 100.0)
R, SPEED = 200.0, 20.0
OUTAGE = (10.0, 13.0)  # s: no GPS, prediction mode
OFFSET = (1.0, -2.0, 0.5)  # m: the solution's error outside the outage
DRIFT = 0.8  # m/s: north error growth during the outage
SIGMA = (1.0, 1.0, 2.0)
ATT_ERR = (0.01, -0.02, 0.03)  # rad: roll, pitch, yaw of the solution's attitude error


def truth_at(t):
    w = SPEED / R
    pos = (R * math.sin(w * t), R * (1 - math.cos(w * t)), 0.0)
    vel = (SPEED * math.cos(w * t), SPEED * math.sin(w * t), 0.0)
    return pos, vel


def q_true(t):
    return tuple(euler_to_quat(0.0, 0.0, SPEED / R * t))


def injected_error(t):
    e = list(OFFSET)
    if OUTAGE[0] <= t < OUTAGE[1]:
        e[0] += DRIFT * (t - OUTAGE[0])
    return e


def write_log(path, seconds=30.0):
    """Truth at 20 Hz, solution at 50 Hz = truth + known error, GPS at 5 Hz with an outage."""
    with McapLogger(path, {"navsvc": {"scenario": "synthetic", "seed": "3"}}) as log:
        log.truth_biases(0, (1e-4, 0.0, -1e-4), (0.02, -0.01, 0.0))
        for k in range(int(seconds * 50)):
            t = k / 50
            t_us = round(t * 1e6)
            if k % 5 == 2:  # truth at other times than the solution: it gets interpolated
                tt = t - 0.013
                pos, vel = truth_at(tt)
                lat, lon, alt = ned_to_lla(pos, ORIGIN)
                log.truth(TruthSample(round(tt * 1e6), lat, lon, alt, vel, q_true(tt)))
            in_outage = OUTAGE[0] <= t < OUTAGE[1]
            if k % 10 == 0 and not in_outage:
                pos, vel = truth_at(t)
                lat, lon, alt = ned_to_lla(pos, ORIGIN)
                log.gnss(GnssFix(t_us, 3, lat, lon, alt, vel[:2], None, h_acc_m=0.5, v_acc_m=1.0))
                bad = k in (100, 300)
                log.fix_report(FixReport(t_us, FixOutcome.REJECTED if bad else FixOutcome.ACCEPTED,
                                         "gate" if bad else "", 4.0 if bad else 0.3, 0.2, 1.0,
                                         (5.0 if bad else 0.1, -0.1, 0.05, 0.01, -0.02),
                                         (0.5, 0.5, 1.0, 0.02, 0.02)))
            pos, vel = truth_at(t)
            err = injected_error(t)
            p = tuple(a + b for a, b in zip(pos, err))
            lat, lon, alt = ned_to_lla(p, ORIGIN)
            mode = NavMode.ALIGNING if t < 1.0 else NavMode.PREDICTION if in_outage else NavMode.AIDED
            q_sol = tuple(quat_mul(q_true(t), euler_to_quat(*ATT_ERR)))
            log.solution(NavSolution(t_us, mode, lat, lon, alt, p, tuple(v + 0.05 for v in vel),
                                     q_sol, SIGMA, (0.1, 0.1, 0.1), (0.01,) * 3,
                                     (5e-5, 0.0, -5e-5), (0.01, 0.0, 0.0), 0))
            if k == int(OUTAGE[0] * 50):
                log.event(NavEvent(t_us, EventKind.PREDICTION, "GPS lost: prediction mode"))
        log.json("/navsvc/summary", round(seconds * 1e6), {"log_failures": 0, "in": 123}, "navsvc.Summary",
                 {"type": "object"})


def expected_errors():
    # what the report should find: the solutions with a position (t >= 1 s) inside the truth's span
    last_truth = 1497 / 50 - 0.013
    ts = [k / 50 for k in range(50, 1500) if k / 50 <= last_truth]
    return ts, np.array([injected_error(t) for t in ts])


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    d = tmp_path_factory.mktemp("report")
    path = d / "synthetic.mcap"
    write_log(path)
    return path


def test_metrics_by_hand():
    assert rms(np.array([3.0, -4.0])) == pytest.approx(math.sqrt(12.5))
    assert cep(np.arange(101.0), 0.5) == 50.0 and cep(np.arange(101.0), 0.95) == 95.0
    t = np.array([0, 200_000, 400_000, 2_400_000, 2_600_000]) + 1_000_000
    assert outages(t, 0, 2_600_000) == [(0, 1_000_000), (1_400_000, 3_400_000)]


def test_report_writes_every_file_with_the_known_errors(synthetic, tmp_path):
    out = tmp_path / "rep"
    s = report(synthetic, out)
    for name in ("trajectory", "position_error", "velocity_error", "attitude_error", "biases", "innovations",
                 "mode"):
        png = out / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000, name
    assert json.loads((out / "summary.json").read_text()) == s

    ts, e = expected_errors()
    v = s["vs_truth"]
    assert v["epochs"] == len(ts)
    np.testing.assert_allclose(v["rms_pos_ned_m"], np.sqrt((e ** 2).mean(axis=0)), atol=0.01)
    horiz = np.hypot(e[:, 0], e[:, 1])
    assert v["cep50_m"] == pytest.approx(np.quantile(horiz, 0.5), abs=0.01)
    assert v["cep95_m"] == pytest.approx(np.quantile(horiz, 0.95), abs=0.01)
    assert v["max_horizontal_m"] == pytest.approx(horiz.max(), abs=0.01)
    np.testing.assert_allclose(v["rms_vel_ned_m_s"], [0.05, 0.05, 0.05], atol=1e-3)
    np.testing.assert_allclose(v["rms_attitude_deg"], np.degrees(np.abs(ATT_ERR)), atol=0.01)

    assert [(round(g["start_s"], 2), round(g["end_s"], 2)) for g in s["gps_outages"]] == [(9.8, 13.0)]
    (end,) = v["outage_end"]  # the error just before GPS came back: offset + 3 s of drift
    assert end["horizontal_error_m"] == pytest.approx(math.hypot(1.0 + DRIFT * 2.98, -2.0), abs=0.02)

    assert s["mode_time_s"]["PREDICTION"] == pytest.approx(3.0, abs=0.03)
    assert s["mode_time_s"]["ALIGNING"] == pytest.approx(1.0, abs=0.03)
    assert s["rejections"] == 2 and s["fixes"] == 135
    assert s["complete"] and s["metadata"]["scenario"] == "synthetic"
    assert s["service_summary"] == {"log_failures": 0, "in": 123}
    md = (out / "summary.md").read_text()
    assert "CEP50" in md and "truncated" not in md


def test_truncated_log_still_gives_a_report(synthetic, tmp_path):
    data = synthetic.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    assert main(["report", str(cut), "-o", str(tmp_path / "rep")]) == 0
    s = json.loads((tmp_path / "rep" / "summary.json").read_text())
    assert s["truncated"] and "truncated" in (tmp_path / "rep" / "summary.md").read_text()
    assert 5.0 < s["duration_s"] < 29.0 and s["vs_truth"]["epochs"] > 100


def test_log_without_truth_reports_estimates_only(tmp_path):
    path = tmp_path / "notruth.mcap"
    with McapLogger(path) as log:
        for k in range(200):
            log.solution(NavSolution(k * 20_000, NavMode.AIDED, 0.78, 0.26 + 1e-8 * k, 100.0, (0.0, 0.2 * k, 0.0),
                                     (0.0, 10.0, 0.0), (1.0, 0.0, 0.0, 0.0), SIGMA, (0.1,) * 3, (0.01,) * 3,
                                     (0.0,) * 3, (0.0,) * 3, None))
    s = report(path, tmp_path / "rep")
    assert s["vs_truth"] is None and "position_error.png" not in s["figures"]
    assert "trajectory.png" in s["figures"] and "biases.png" in s["figures"]
    assert "No truth" in (tmp_path / "rep" / "summary.md").read_text()


@pytest.mark.parametrize("kind", ["empty", "raw only", "zero bytes"])
def test_logs_with_nothing_to_plot_still_report(tmp_path, kind):
    path = tmp_path / "x.mcap"
    if kind == "zero bytes":
        path.write_bytes(b"")
    else:
        with McapLogger(path) as log:
            for k in range(100 if kind == "raw only" else 0):
                log.raw(k * 10_000, b"\xfd\x00")
    s = report(path, tmp_path / "rep")
    assert s["vs_truth"] is None and s["fixes"] == 0 and "trajectory.png" in s["figures"]
    assert s["duration_s"] == (0.99 if kind == "raw only" else 0.0)
    assert s["truncated"] == (kind == "zero bytes")


@pytest.mark.parametrize("name, why", [("x.mcap", "not an MCAP file"), ("x.tlog", "nothing in it to navigate"),
                                       ("x.BIN", "not a DataFlash log"), ("x.ulg", "not a PX4 ULog")])
def test_report_of_a_junk_file_is_one_clear_line(tmp_path, capsys, name, why):
    bad = tmp_path / name
    bad.write_bytes(b"\x00" * 100)
    # a file of the kind asked for with nothing usable in it fails at run time: exit 1
    assert main(["report", str(bad), "-o", str(tmp_path / "rep")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and why in err, err


def test_references_are_drawn_and_compared_and_index_html_holds_everything(tmp_path):
    # GIVEN a log with truth, navsvc's solution 1 m north of it and an autopilot EKF 2 m east of it
    from navsvc.io.convert import log_reference
    from navsvc.types import ReferenceSample
    path = tmp_path / "refs.mcap"
    with McapLogger(path) as log:
        for k in range(500):
            t = k / 50
            pos, vel = truth_at(t)
            lat, lon, alt = ned_to_lla(pos, ORIGIN)
            log.truth(TruthSample(round(t * 1e6), lat, lon, alt, vel, q_true(t)))
            p = (pos[0] + 1.0, pos[1], pos[2])
            slat, slon, salt = ned_to_lla(p, ORIGIN)
            log.solution(NavSolution(round(t * 1e6), NavMode.AIDED, slat, slon, salt, p, vel, q_true(t), SIGMA,
                                     (0.1,) * 3, (0.01,) * 3, (0.0,) * 3, (0.0,) * 3, 0))
            if k % 5 == 0:
                rlat, rlon, ralt = ned_to_lla((pos[0], pos[1] + 2.0, pos[2]), ORIGIN)
                log_reference(log, ReferenceSample(round(t * 1e6), "XKF1", rlat, rlon, ralt, vel,
                                                   tuple(quat_mul(q_true(t), euler_to_quat(0.0, 0.0, 0.05)))))
            if k % 5 == 0:
                log.filter_inside(round(t * 1e6), {
                    "gyro_bias_b": [0.0, 0.0, 0.0], "accel_bias_b": [0.0, 0.0, 0.0],
                    "p_diag": {f"{s}_bias_{a}": 1e-6 for s in ("gyro", "accel") for a in "xyz"}})
    out = tmp_path / "rep"
    s = report(path, out)
    # THEN the comparison has the EKF against truth and against navsvc, by the shared comparison
    c = s["comparison"]
    assert c["XKF1-truth"]["h_rms_m"] == pytest.approx(2.0, abs=0.05)
    assert c["navsvc-XKF1"]["h_rms_m"] == pytest.approx(math.sqrt(5.0), abs=0.05)
    assert {"position_vs_reference.png", "attitude_vs_reference.png", "position_error.png"} <= set(s["figures"])
    # and index.html is one file with every table and figure inside it
    page = (out / "index.html").read_text()
    assert page.count("data:image/png;base64,") == len(s["figures"])
    assert "XKF1-truth" in page and "<table>" in page and "Side by side" in (out / "summary.md").read_text()
    from navsvc.analysis.report import load
    assert len(load(path).filt) == 100  # the bias sigma band's data


DATAFLASH = data_folder() / "ardupilot-sitl" / "00000003.BIN"


@pytest.mark.skipif(not DATAFLASH.exists(), reason=f"shared data not found at {DATAFLASH}")
def test_a_flight_log_is_replayed_on_the_fly(tmp_path):
    s = report(DATAFLASH, tmp_path / "rep")
    assert s["replayed_from"] == str(DATAFLASH) and (tmp_path / "rep" / "replay.mcap").exists()
    assert "XKF1-truth" in s["comparison"] and "position_vs_reference.png" in s["figures"]


@pytest.mark.skipif(not DATAFLASH.exists(), reason=f"shared data not found at {DATAFLASH}")
def test_a_flight_log_replayed_with_smooth_gets_the_smoothed_figure(tmp_path):
    s = report(DATAFLASH, tmp_path / "rep", smooth=True)
    assert "smoothed.png" in s["figures"] and "smoothed-truth" in s["comparison"]
    png = tmp_path / "rep" / "smoothed.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_no_smoothed_figure_without_a_smoothed_solution(synthetic, tmp_path):
    assert "smoothed.png" not in report(synthetic, tmp_path / "rep")["figures"]
