"""What a vehicle's parameters and HEARTBEAT tell of its GPS lag and its IMU's delay
(navsvc.io.vehicleparams), and the uncertainty the GNSS source gives a latency it has not learnt
yet."""

import math

import pytest

from navsvc.aiding.gnss import LATENCY_MAX_S
from navsvc.filter import FilterConfig
from navsvc.io import vehicleparams
from navsvc.navigator import Navigator

ARDUPILOT, PX4, GENERIC = 3, 12, 0
# the group delay of ArduPilot's default 20 Hz two-pole accelerometer filter: sqrt(2) / (2 pi f)
ARDUPILOT_IMU_DELAY_S = math.sqrt(2.0) / (2.0 * math.pi * 20.0)


def test_a_vehicle_that_tells_no_lag_gets_its_autopilots_assumption_as_the_first_guess():
    assert vehicleparams.filter_settings({}, autopilot=ARDUPILOT) == {"gps.latency_prior_s": 0.1,
                                                                     "imu.delay_s": ARDUPILOT_IMU_DELAY_S}
    assert vehicleparams.filter_settings({}, autopilot=PX4) == {"gps.latency_prior_s": 0.11}
    assert vehicleparams.filter_settings({}, autopilot=GENERIC) == {}
    assert vehicleparams.filter_settings({}) == {}


def test_a_told_lag_wins_over_the_guess():
    got = vehicleparams.filter_settings({"GPS_DELAY_MS": 150.0}, autopilot=ARDUPILOT)
    assert got == {"gps.latency_s": 0.15, "imu.delay_s": ARDUPILOT_IMU_DELAY_S}
    # a filter told is the filter's
    assert vehicleparams.filter_settings({"INS_ACCEL_FILTER": 10.0}, autopilot=ARDUPILOT)["imu.delay_s"] == \
        pytest.approx(2 * ARDUPILOT_IMU_DELAY_S)
    sitl = vehicleparams.filter_settings({"SIM_GPS_DELAY": 1.0, "SIM_GPS_HZ": 5.0}, autopilot=ARDUPILOT)
    assert sitl["gps.latency_s"] == pytest.approx(0.2 + vehicleparams.SITL_FIX_LATE_S)
    assert "gps.latency_prior_s" not in sitl


@pytest.mark.parametrize("prior", [0.0, 0.1, 0.25])
def test_an_unlearnt_latency_is_used_with_the_spread_of_one_anywhere_on_the_grid(prior):
    nav = Navigator(FilterConfig.from_mapping({"gps": {"latency_prior_s": prior}}))
    src = nav._gnss
    assert src.meas.latency_us == round(prior * 1e6)
    # the RMS of (tau - prior) for tau uniform over [0, LATENCY_MAX_S], by quadrature
    n = 100_000
    rms = math.sqrt(sum(((k + 0.5) / n * LATENCY_MAX_S - prior) ** 2 for k in range(n)) / n)
    assert src.latency_sigma() == pytest.approx(rms, rel=1e-6)
    # told: exact
    told = Navigator(FilterConfig.from_mapping({"gps": {"latency_s": 0.2, "latency_prior_s": prior}}))
    assert told._gnss.meas.latency_us == 200_000 and told._gnss.latency_sigma() == 0.0
