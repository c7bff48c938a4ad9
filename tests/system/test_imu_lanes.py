"""GIVEN/WHEN/THEN on a shared ArduPilot log: a failing IMU among two, as the autopilot's EKF3
lanes meet it (the SITL logs with disturbed gyros that the issue names are not shared: the
fault is put into IMU 0 of a clean log, the other IMU left as logged)."""

import dataclasses
import io

from navsvc.config import format_override
from navsvc.io.dataflash import open_dataflash
from navsvc.service import Pipeline, StatusLine, load_config
from navsvc.types import EventKind, ImuSample
from sharedlog import LOG, EventLog, needs_log

pytestmark = needs_log


def _replay(extra=(), fault_from_s=None, bias=0.05):
    log = open_dataflash(LOG)
    sets = [format_override(f"filter.{k}", v) for k, v in log.filter_settings().items()] + list(extra)
    logger = EventLog()
    pipe = Pipeline(load_config(None, sets + ["output.log_raw=false", "output.log_decoded=false"]), logger=logger)
    t0 = log.report.start_us
    for s in log.samples(lanes=True):
        if fault_from_s is not None and isinstance(s, ImuSample) and s.sensor_id == 0 \
                and s.time_us - t0 > fault_from_s * 1e6:
            g = s.gyro_b  # a gyro that drifts off by 3 deg/s on two axes
            s = dataclasses.replace(s, gyro_b=(g[0] + bias, g[1], g[2] + bias))
        pipe.on_sample(s)
    return pipe, logger.events


def test_a_drifting_gyro_on_imu_0_hands_the_lead_to_imu_1():
    # GIVEN the log's two IMUs, IMU 0's gyros off by 0.05 rad/s from 40 s
    # WHEN replayed with a lane per IMU (the default), with one lane, and without the fault
    lanes, events = _replay(fault_from_s=40.0)
    one, _ = _replay(["filter.lanes.count=1"], fault_from_s=40.0)
    clean, _ = _replay()
    got, alone, ok = (p.summary() for p in (lanes, one, clean))
    # THEN IMU 1 leads once, and says so; the solution is within centimetres of the one without
    # the fault (measured: 0.025 m against 0.017 m, the seconds IMU 0 led while drifting), with
    # no reset
    assert got["imu"] == {"lead": 1, "lanes": [0, 1], "switches": 1}
    switch = [e for e in events if e.kind == EventKind.IMU_SWITCH]
    assert len(switch) == 1 and "IMU 1 leads: IMU 0 disagrees with the GPS" in switch[0].text
    assert got["vs_truth"]["horiz_rms_m"] < ok["vs_truth"]["horiz_rms_m"] + 0.015
    assert lanes.nav.resets == 0
    # AND with IMU 0 alone it is metres off, with resets (measured: 3.8 m RMS, 17 m at worst)
    assert alone["vs_truth"]["horiz_rms_m"] > 10 * got["vs_truth"]["horiz_rms_m"]
    assert one.nav.resets >= 1
    # AND without the fault IMU 0 leads throughout
    assert ok["imu"] == {"lead": 0, "lanes": [0, 1], "switches": 0}
    # AND the status line says which IMU leads
    out = io.StringIO()
    StatusLine(lanes, True, stream=out).tick(force=True)
    assert "imu 1 of 2" in out.getvalue()
