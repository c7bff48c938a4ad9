"""GIVEN/WHEN/THEN on a shared ArduPilot log: the GPS latency not told (a vehicle whose
parameters were not read), estimated online (the log's simulated GPS lags 200 ms)."""

import pytest

from navsvc.config import format_override
from navsvc.io.dataflash import open_dataflash
from navsvc.service import Pipeline, load_config
from sharedlog import LOG, EventLog, needs_log

pytestmark = needs_log


def _replay(extra=()):
    log = open_dataflash(LOG)
    settings = {k: v for k, v in log.filter_settings().items() if k != "gps.latency_s"}
    sets = [format_override(f"filter.{k}", v) for k, v in settings.items()] + list(extra)
    events = EventLog()
    pipe = Pipeline(load_config(None, sets + ["output.log_raw=false", "output.log_decoded=false"]), logger=events)
    for s in log.samples(lanes=True):
        pipe.on_sample(s)
    pipe.texts = [e.text for e in events.events]
    return pipe


def test_an_untold_gps_latency_is_estimated_and_used():
    # GIVEN the log without its GPS_DELAY parameters: the filter is not told the 200 ms lag
    # WHEN it is replayed with the online estimate (the default) and without
    est, blind = _replay(), _replay(["filter.gps.estimate_latency=false"])
    # THEN the estimate is the lag to 30 ms, used, said, and the solution is as good as told
    # (measured: 206 ms estimated, 200 ms used; 0.16 m RMS, against 0.14 m told and 1.5 m blind)
    inside = est.nav.inside()
    assert inside["gps_latency_estimate_s"] == pytest.approx(0.2, abs=0.03)
    assert est.nav.gps_latency_estimated_s == pytest.approx(0.2, abs=0.03)
    assert any(t.startswith("GPS latency estimated: ") for t in est.texts)
    assert not any("latency" in t for t in blind.texts)
    got, alone = est.summary()["vs_truth"]["horiz_rms_m"], blind.summary()["vs_truth"]["horiz_rms_m"]
    assert got < 0.3 and alone > 1.0
