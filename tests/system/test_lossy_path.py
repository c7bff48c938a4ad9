"""A path that loses the vehicle's frames (issue 27: a router that cannot keep up, as MAVProxy
forwarding a 200 Hz IMU on a busy computer lost half of it over loopback UDP), on a fake clock:
GIVEN the survey's frames through the live loop WHEN the path loses some of its RAW_IMU THEN
navsvc counts what was lost on the way from the IMU's own sample times (the vehicle sends as
asked) and says the path loses them, not that the vehicle sends less; a vehicle whose rate
was pulled down (it sends less) is not counted lost."""

import pytest

from navsvc.io.vehicle import own_rate_hz

from linkfaults import emitter_frames, live_run

SECONDS = 20.0


@pytest.fixture(scope="module")
def frames():
    return emitter_frames(SECONDS)


def _texts(rec):
    return [m.text for _, m in rec.messages() if m.get_type() == "STATUSTEXT"]


def test_imu_frames_lost_on_the_way_are_counted_and_the_path_named(frames):
    # every third RAW_IMU lost on the path
    imu = 0
    script = []
    for t, f in frames:
        if f[7] == 27:
            imu += 1
            if imu % 3 == 0:
                continue
        script.append((t / 1e6, f))
    s, rec, _ = live_run(script)
    lost = imu // 3
    # THEN about what was lost (the first second, before a rate is known, is not counted)
    assert 0.85 * lost <= s["imu_lost_upstream"] <= lost, (s["imu_lost_upstream"], lost)
    said = [t for t in _texts(rec) if t.startswith("RAW_IMU ")]
    assert said and said[0].endswith("asked 200: 34% lost on the way"), said
    assert "reset" not in s["fixes"]


def test_a_clean_path_loses_nothing(frames):
    s, rec, _ = live_run([(t / 1e6, f) for t, f in frames])
    assert "imu_lost_upstream" not in s
    assert not any("lost on the way" in t for t in _texts(rec))


def test_the_senders_rate_from_its_own_times():
    assert own_rate_hz([5000] * 10) == 200.0
    # frames lost (steps of 2 and 3 periods) and a jitter of 4 %: still the sender's 200 Hz
    assert own_rate_hz([5000, 10000, 4800, 15000, 5200, 10000, 5000]) == 200.0
    # a vehicle pulled down to 4 Hz sends at 4 Hz
    assert own_rate_hz([250_000, 250_000, 500_000]) == 4.0
    assert own_rate_hz([5000]) == 0.0
