"""The shared ArduPilot SITL logs replayed through the Navigator, against the simulator's truth and EKF3.

Filter settings: what the log tells (its declination, its GPS latency, and that
the simulated GPS has no error, so no correlated GNSS error states: see
``DataflashLog.filter_settings``) plus one choice for these logs: the IMU is logged
at 25 Hz, sampled rather than integrated, so a copter's attitude changes between
samples are integrated with errors that behave like a wandering gyro bias; with
the default ``imu.gyro_bias_sigma`` (2e-4 rad/s) the filter's own sigma during a
GPS outage is too small for the error it makes (on 00000001.BIN, 30 s outages
ending at 150 s and 170 s: 27 m against a 3-sigma of 26 m, 32 m against 23 m);
with 5e-4 rad/s every 30 s window tried on both logs ends at 0.2-0.6 of it.
"""

import math

import numpy as np
import pytest

from navsvc.bench.table import print_table
from navsvc.analysis.compare import attitude_error, error_series, side_by_side, track_of
from navsvc.config import apply_overrides, format_override
from navsvc.filter import FilterConfig
from navsvc.navigator import Navigator
from navsvc.io.dataflash import open_dataflash
from navsvc.types import EventKind, FixOutcome, GnssFix, ImuSample, NavMode, TruthSample
from navsvc.bench.real import data_folder

DATA = data_folder() / "ardupilot-sitl"
LOGS = ["00000004.BIN", "00000001.BIN"]
pytestmark = pytest.mark.skipif(not (DATA / LOGS[0]).exists(), reason=f"shared logs not at {DATA}")

FOR_25HZ_SAMPLED_IMU = {"imu.gyro_bias_sigma": 5e-4}
OUTAGE_S = {"00000004.BIN": (25.0, 55.0), "00000001.BIN": (80.0, 110.0)}  # mid-flight, 30 s


def _replay(name: str, use_latency: bool = True, outage_s: tuple | None = None) -> dict:
    log = open_dataflash(DATA / name)
    settings = {**log.filter_settings(), **FOR_25HZ_SAMPLED_IMU}
    overrides = [format_override(k, v) for k, v in settings.items() if k != "gps.latency_s" or use_latency]
    if not use_latency:  # neither told nor estimated
        overrides.append("gps.estimate_latency=false")
    cfg = FilterConfig.from_mapping(apply_overrides({}, overrides))
    nav = Navigator(cfg)
    t0 = log.report.start_us
    lo, hi = (t0 + int(s * 1e6) for s in outage_s) if outage_s else (None, None)
    sols, truth, outcomes = [], [], []
    for s in log.samples():
        if isinstance(s, ImuSample):
            sol = nav.add_imu(s)
            if sol is not None and sol.mode in (NavMode.AIDED, NavMode.PREDICTION):
                sols.append(sol)
        elif isinstance(s, GnssFix):
            if lo is not None and lo <= s.time_us < hi:
                continue
            outcomes.append(nav.add_gnss(s).outcome)
        elif isinstance(s, TruthSample):
            truth.append(s)
    ekf = log.references("XKF1")
    att = {who: attitude_error([x.time_us for x in xs], [x.quat_nb for x in xs],
                               [x.time_us for x in truth], [x.quat_nb for x in truth])
           for who, xs in (("navsvc", sols), ("ekf3", ekf))}
    return {"sols": sols, "truth": track_of(truth), "ekf": track_of(ekf), "att": att,
            "outcomes": outcomes, "window_us": (lo, hi), "nav": nav}


@pytest.fixture(scope="module")
def runs():
    cache = {}

    def get(name, use_latency=True, outage=False):
        key = (name, use_latency, outage)
        if key not in cache:
            cache[key] = _replay(name, use_latency, OUTAGE_S[name] if outage else None)
        return cache[key]

    return get


def _figures(r) -> dict:
    return side_by_side(track_of(r["sols"]), {"ekf3": r["ekf"]}, r["truth"])


def _table(name, figs):
    rows = [[name, k, v["n"], v["h_rms_m"], v["h_cep95_m"], v["h_max_m"], v["v_rms_m"], v["v_max_m"]]
            for k, v in figs.items()]
    print()
    print_table(["log", "pair", "n", "h_rms_m", "h_cep95_m", "h_max_m", "v_rms_m", "v_max_m"], rows)


@pytest.mark.parametrize("name", LOGS)
def test_navsvc_against_truth_is_within_1_5x_ekf3(runs, name):
    r = runs(name)
    figs = _figures(r)
    _table(name, figs)
    nav, ekf = figs["navsvc-truth"], figs["ekf3-truth"]
    # EKF3 as the data README measured it: the XKF1 reference is imported right
    assert 0.3 < ekf["h_rms_m"] < 0.6
    assert nav["n"] > 0.9 * (r["truth"].time_us[-1] - r["truth"].time_us[0]) * 25e-6  # the whole flight at 25 Hz
    assert nav["h_rms_m"] <= 1.5 * ekf["h_rms_m"]
    assert nav["v_rms_m"] < 0.5
    assert r["outcomes"].count(FixOutcome.REJECTED) == 0 and r["nav"].resets == 0
    # position cannot tell a consistently wrong body frame; the attitude can
    att = r["att"]
    print(f"attitude vs truth, RMS / max: navsvc {math.degrees(att['navsvc']['att_rms_rad']):.2f} / "
          f"{math.degrees(att['navsvc']['att_max_rad']):.2f} deg, EKF3 {math.degrees(att['ekf3']['att_rms_rad']):.2f}"
          f" / {math.degrees(att['ekf3']['att_max_rad']):.2f} deg")
    assert att["navsvc"]["n"] > 0.9 * len(r["truth"]) and att["navsvc"]["att_rms_rad"] < math.radians(3.0)


@pytest.mark.parametrize("name", LOGS)
def test_ignoring_the_gps_latency_costs_speed_times_lag(runs, name):
    with_lag = _figures(runs(name))["navsvc-truth"]
    without = _figures(runs(name, use_latency=False))["navsvc-truth"]
    _table(name + " no latency", {"navsvc-truth": without})
    # 200 ms at up to 10 m/s: the solution follows the late GPS, about a metre behind on average
    assert without["h_rms_m"] > 1.0 > 3 * with_lag["h_rms_m"]


@pytest.mark.parametrize("name", LOGS)
def test_a_30_s_gps_outage_ends_inside_the_filters_3_sigma(runs, name):
    r = runs(name, outage=True)
    lo, hi = r["window_us"]
    last = [s for s in r["sols"] if s.time_us < hi][-1]
    t, err = error_series(track_of([last]), r["truth"])
    e_h = math.hypot(err[0][0], err[0][1])
    three_sigma = 3 * math.hypot(last.pos_sigma_m[0], last.pos_sigma_m[1])
    print(f"\n{name} outage {OUTAGE_S[name]} s: horizontal error at its end {e_h:.1f} m, "
          f"3-sigma {three_sigma:.1f} m, {last.time_since_fix_us / 1e6:.1f} s since the last fix")
    assert last.mode == NavMode.PREDICTION and last.time_since_fix_us > 29.5e6
    assert 1.0 < e_h <= three_sigma  # it drifted (the outage was real), and knew by how much
    # back on GPS: the first fixes are fused, and 5 s later the error is back under a metre
    after = [s for s in r["sols"] if hi + 5_000_000 <= s.time_us < hi + 6_000_000]
    _, err_after = error_series(track_of(after), r["truth"])
    assert np.hypot(err_after[:, 0], err_after[:, 1]).max() < 1.0
    assert r["nav"].resets == 0


@pytest.mark.parametrize("slip", ["gyro in deg/s", "accel in g"])
def test_a_unit_slip_in_the_import_fails_the_target(monkeypatch, slip):
    # the thresholds above are not loose: the same replay with one import unit wrong misses them
    import dataclasses

    from navsvc.io import dataflash

    fix = {"gyro in deg/s": lambda s: dataclasses.replace(s, gyro_b=tuple(math.degrees(g) for g in s.gyro_b)),
           "accel in g": lambda s: dataclasses.replace(s, accel_b=tuple(a / 9.80665 for a in s.accel_b))}[slip]
    right = dataflash.DataflashLog.samples

    def slipped(self):
        return (fix(s) if isinstance(s, ImuSample) else s for s in right(self))

    monkeypatch.setattr(dataflash.DataflashLog, "samples", slipped)
    r = _replay("00000004.BIN")
    figs = _figures(r)
    # A wrong IMU shows as a large error, or (the INS reset to GPS whenever its velocity has
    # been rejected for 2 s) as rejected fixes and resets, which the target above forbids:
    # measured, gyro in deg/s 13.0 m RMS; accel in g 0.49 m with 348 fixes rejected and 34 resets
    missed = figs["navsvc-truth"]["h_rms_m"] > 1.5 * figs["ekf3-truth"]["h_rms_m"]
    suspect = any(e.kind == EventKind.INS_SUSPECT for e in r["nav"].drain_events())
    assert missed or (r["outcomes"].count(FixOutcome.REJECTED) > 50 and r["nav"].resets > 5 and suspect)
