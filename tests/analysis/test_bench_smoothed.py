"""bench real's smoothed columns (navsvc.bench.smoothed.scores): exact on made-up tracks, and on
an ArduPilot SITL log streamed as bench real streams it, with a smoother on its pipeline."""

import numpy as np
import pytest

from navsvc import earth
from navsvc.analysis.compare import Track
from navsvc.bench import real
from navsvc.bench.real import SETTLE_S
from navsvc.bench.smoothed import scores
from navsvc.smoother import SmoothedRun
from navsvc.types import NavMode

ORIGIN = (0.8, 0.2, 100.0)
S = 1_000_000


def _lla(t_s, north_err):
    """A track flying east at 5 m/s with ``north_err`` m added north."""
    return np.array([earth.ned_to_lla((n, 5.0 * t, 0.0), ORIGIN) for t, n in zip(t_s, north_err)])


def _smoothed(t_us, lla, sigma_n):
    n = len(t_us)
    z3 = np.zeros((n, 3))
    sig = np.stack([sigma_n, sigma_n, sigma_n], 1)
    return SmoothedRun(t_us, lla, z3, np.tile([1.0, 0, 0, 0], (n, 1)), sig, z3, z3, sig, z3, z3, z3,
                       np.full(n, int(NavMode.AIDED), np.int8), np.arange(n) == 0)


def test_scores_are_the_errors_made_up():
    # GIVEN a 10 Hz reference, a 20 Hz real-time run 1 m off north in an outage (40-60 s) and
    # 0.1 m elsewhere, and a smoothed run 0.2 m off there (1-sigma 0.05 m) and 0.05 m elsewhere
    t_ref = np.arange(0, 1000) * 100_000
    ref = Track(t_ref, _lla(t_ref * 1e-6, np.zeros(len(t_ref))))
    ds = real.Dataset("made-up", "copter", [], [], ref, "truth")
    t = np.arange(0, 2000) * 50_000
    ts = t * 1e-6
    out = (ts >= 40) & (ts < 60)
    run = real.Run(t, _lla(ts, np.where(out, 1.0, 0.1)), np.full((len(t), 2), 0.5), np.ones(len(t), bool), [], 0,
                   0, {}, 0.0)
    sm = _smoothed(t, _lla(ts, np.where(out, 0.2, 0.05)), np.where(out, 0.05, 0.1))
    # WHEN scored with that outage window
    got = scores(ds, run, [(40 * S, 60 * S)], sm, SETTLE_S)
    # THEN the RMS are the offsets, and the epochs outside 3 sigma are the outage's
    assert got["outage_rms_m"] == pytest.approx(1.0, abs=1e-6)
    assert got["smoothed_outage_rms_m"] == pytest.approx(0.2, abs=1e-6)
    assert got["smoothed_h_rms_aided_m"] == pytest.approx(0.05, abs=1e-6)
    settled = (t_ref >= 10 * S) & (t_ref < t[-1])
    in_out = settled & (t_ref >= 40 * S) & (t_ref < 60 * S)
    assert got["smoothed_in_3sigma_frac"] == pytest.approx(1 - in_out.sum() / settled.sum(), abs=1e-9)
    # AND a pass without windows has no outage figures
    assert scores(ds, run, [], sm, SETTLE_S)["outage_rms_m"] is None
    # AND without a smoothed run (bench real without --smooth) the real-time outage RMS alone
    assert scores(ds, run, [(40 * S, 60 * S)], None, SETTLE_S) == {**dict.fromkeys(got), "outage_rms_m": got["outage_rms_m"]}


LOG = real.data_folder() / "ardupilot-sitl" / "00000004.BIN"


@pytest.mark.skipif(not LOG.exists(), reason=f"shared data not found at {LOG}")
def test_ardupilot_log_streamed_as_bench_real_does():
    # GIVEN bench real's stream of 00000004.BIN with its outage, smoothed (bench real --smooth)
    entry = next(e for e in real.registry() if e.name == "ardupilot-00000004")
    ds = entry.load(LOG)
    windows_us = [(ds.start_us + int(a * S), ds.start_us + int(b * S)) for a, b in real.outage_windows(ds.duration_s)]
    run = real.stream(ds, windows_us, smooth=True)
    row = real.score(ds, run, windows_us)
    got = {k: row[k] for k in ("outage_rms_m", "smoothed_outage_rms_m", "smoothed_h_rms_aided_m",
                               "smoothed_in_3sigma_frac", "smoothed_lag_ms", "smoothed_lag_sigma_ms")}
    assert got == scores(ds, run, windows_us, run.smoothed, SETTLE_S)
    # THEN through the outage the smoothed solution is at least four times better (measured:
    # 0.039 m against 1.77 m), where aided within centimetres, and inside its own 3 sigma at 90 %
    # of the epochs (measured 0.954)
    assert got["outage_rms_m"] > 0.5
    assert got["smoothed_outage_rms_m"] < 0.25 * got["outage_rms_m"]
    assert 0.0 < got["smoothed_h_rms_aided_m"] < 0.1
    assert got["smoothed_in_3sigma_frac"] >= 0.9
    # AND the fixes' latency fitted to the pass (reported, not used: gps.refit_latency) is the 192 ms
    # by which they lag the IMU (203.3 ms against the simulator's truth, less the IMU's 11.3 ms
    # filter delay; measured 193.8, sigma 4.6); the smoother takes the 203.3 the filter was told,
    # on SITL's sphere (the INS's own once it learns it, the fixes' world before), and is no worse
    # than the real time where aided (measured 0.93 against 1.48 cm)
    assert abs(got["smoothed_lag_ms"] - 192.0) < got["smoothed_lag_sigma_ms"]
    assert not run.smoothed.lag.used
    assert run.smoothed.world is not None and run.smoothed.world.radius_m == 6378100.0
    assert got["smoothed_h_rms_aided_m"] <= row["h_rms_aided_m"]


def test_a_navigator_made_anew_for_the_vehicle_is_recorded_too():
    # GIVEN a pipeline smoothed from the start, whose navigator a live client then makes anew
    # with what it measured of the vehicle (bench real's blind rows, before the first sample)
    from navsvc import service
    from navsvc.smoothing import Smoothing

    pipe = service.Pipeline(service.load_config(None, []))
    smoothing = Smoothing(pipe)
    first = pipe.nav
    pipe.new_navigator(service.load_config(None, ["filter.imu.gyro_noise=0.001"]).filter)
    # THEN the new one is the one recorded, and smoothing its (empty) run gives nothing, not an error
    assert pipe.nav is not first and pipe.nav.recorder is not None
    assert len(smoothing.run()) == 0
