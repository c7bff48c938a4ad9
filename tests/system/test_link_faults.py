"""A live link's faults, GIVEN / WHEN / THEN, through the live loop on a fake wall clock.

Late second paths, stale frames, a stray sender, silences, zero timestamps, and garbage
sharing a datagram with good frames: none of them moves the clock, steals the vehicle, or
leaves the ground station without a heartbeat.
"""

from __future__ import annotations

import math
import random
import socket
import sys
import threading

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from navsvc.errors import ConfigError
from navsvc.io.codec import CodecConfig, Decoder, Encoder
from navsvc.io.links import MavlinkLink
from navsvc.service import load_config, run

from linkfaults import emitter_frames, live_run, positions

EST_POS_HORIZ_ABS = 16


@pytest.fixture(scope="module")
def survey40():
    frames = emitter_frames(40.0)
    clean, rec, _ = live_run([(t / 1e6, f) for t, f in frames])
    return frames, clean, positions(rec)


def test_a_second_path_3_s_late_changes_nothing(survey40):
    # GIVEN a 40 s survey WHEN every frame also arrives a second time, 3 s late
    frames, clean, clean_pos = survey40
    script = sorted([(t / 1e6, f) for t, f in frames] + [(t / 1e6 + 3.0, f) for t, f in frames],
                    key=lambda x: x[0])
    s, rec, _ = live_run(script)
    # THEN 40 s of data, no time jump, no reset, the late copies counted stale, and the very
    # same positions sent at the very same times (none ahead of the data)
    assert abs(s["duration_s"] - clean["duration_s"]) < 0.01 and s["duration_s"] < 41
    assert "clock_reboot" not in s["received"] and "clock_jump" not in s["received"]
    assert "filter:imu: time jump" not in s["rejected"]
    assert s["rejected"]["stale"] + s["rejected"].get("duplicate", 0) >= 8000
    assert [p[1:] for p in positions(rec)] == [p[1:] for p in clean_pos]


def test_two_stale_frames_are_dropped(survey40):
    # GIVEN the survey WHEN, at 20 s, two IMU frames of 3 s before arrive
    frames, clean, clean_pos = survey40
    imu = [(t, f) for t, f in frames if f[7] == 27]
    old = [f for t, f in imu if 17_000_000 <= t < 17_010_000][:2]
    script = [(t / 1e6, f) for t, f in frames]
    at = next(i for i, (w, _) in enumerate(script) if w >= 20.0)
    script[at:at] = [(20.0, old[0]), (20.0, old[1])]
    s, rec, _ = live_run(script)
    # THEN both are counted stale and nothing else changes
    assert s["rejected"]["stale"] == 2 and "clock_reboot" not in s["received"]
    assert [p[1:] for p in positions(rec)] == [p[1:] for p in clean_pos]


def test_a_frame_from_another_system_before_the_vehicles_first_does_not_take_over(survey40):
    # GIVEN one RAW_IMU from sysid 2 before anything from the vehicle (sysid 1)
    frames, clean, clean_pos = survey40
    first_imu = next(f for _, f in frames if f[7] == 27)
    stray = bytearray(first_imu)
    other = Encoder(CodecConfig(own_sysid=2, own_compid=1))
    spec_fields = Decoder().feed(first_imu)[0].fields()
    stray = other.pack("RAW_IMU", tuple(spec_fields[k] for k in (
        "time_usec", "xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro", "xmag", "ymag", "zmag", "id",
        "temperature")), 0)
    s, rec, _ = live_run([(0.0, stray)] + [(t / 1e6, f) for t, f in frames])
    # THEN the vehicle, an autopilot by its HEARTBEAT, takes over at its first frame, the
    # ground station is told, and the run navigates as the clean one does
    texts = [m.text for _, m in rec.messages() if m.get_type() == "STATUSTEXT"]
    assert any("sysid 2 not an autopilot, switched to 1" in t for t in texts), texts
    assert s["received"].get("vehicle_switch") == 1
    assert len(positions(rec)) > 0.9 * len(clean_pos)


def test_a_vehicle_that_falls_silent_is_replaced_by_one_that_carries_on():
    # GIVEN sysid 1 sending 10 s, then silent, while sysid 2 sends throughout
    frames = emitter_frames(30.0)
    other = Encoder(CodecConfig(own_sysid=2, own_compid=1))
    dec = Decoder()
    script = []
    for t, f in frames:
        if t < 10_000_000:
            script.append((t / 1e6, f))
        d = dec.feed(f)
        if d:
            m = d[0].message()
            if m is not None and m.get_type() in ("RAW_IMU", "HEARTBEAT", "GPS_RAW_INT"):
                vals = tuple(getattr(m, n) for n in m.ordered_fieldnames)
                script.append((t / 1e6, other.pack(m.get_type(), vals, t)))
    s, rec, _ = live_run(script)
    # THEN sysid 2 takes over once it has carried on alone, and the change is told
    texts = [m.text for _, m in rec.messages() if m.get_type() == "STATUSTEXT"]
    assert any("second vehicle: sysid 2" in t for t in texts)
    assert any("sysid 1 silent, switched to 2" in t for t in texts), texts
    assert max(p[1] for p in positions(rec)) > 25_000  # still navigating on sysid 2


@pytest.mark.parametrize("gap_s", [10.0, 60.0])
def test_a_silence_keeps_the_heartbeat_and_the_first_output_after_it_is_fresh(gap_s):
    # GIVEN a survey whose vehicle goes silent from 20 s for gap_s (its clock running on)
    frames = emitter_frames(40.0 + gap_s)
    lo, hi = 20_000_000, 20_000_000 + int(gap_s * 1e6)
    s, rec, _ = live_run([(t / 1e6, f) for t, f in frames if not lo <= t < hi])
    msgs = rec.messages()
    during = [(w, m) for w, m in msgs if 20.0 + 1.0 < w < 20.0 + gap_s]
    # THEN HEARTBEAT goes on at 1 Hz of wall time, ESTIMATOR_STATUS says there is no position,
    # and "no data" is said at most once per 5 s
    hb = [m for _, m in during if m.get_type() == "HEARTBEAT"]
    assert abs(len(hb) - (gap_s - 1.0)) <= 2, len(hb)
    est = [m for _, m in during if m.get_type() == "ESTIMATOR_STATUS"]
    assert est and all(not m.flags & EST_POS_HORIZ_ABS for m in est)
    texts = [(w, m.text) for w, m in during if m.get_type() == "STATUSTEXT"]
    assert texts and all("no data from the vehicle" in t for _, t in texts)
    assert len(texts) <= gap_s / 5 + 1
    assert all(b[0] - a[0] >= 4.9 for a, b in zip(texts, texts[1:])), texts
    # AND the first position after the gap is not the pre-gap one: it comes after a fix
    pos = positions(rec)
    before = [p for p in pos if p[1] < 20_000]
    after = [p for p in pos if p[1] > 20_000]
    gps_after = min(t for t, f in frames if f[7] == 24 and t >= hi)
    assert after[0][1] * 1000 >= gps_after - 1000
    moved = math.dist(before[-1][2:4], after[0][2:4])
    assert moved > 0.5 * gap_s, moved  # the survey drives on at several m/s


def test_a_zero_time_frame_is_dropped_and_counted():
    # GIVEN a decoder WHEN an all-zero RAW_IMU with time_usec = 0 arrives after real ones
    enc = Encoder(CodecConfig(own_sysid=1, own_compid=1))
    dec = Decoder()
    for k in range(3):
        dec.feed(enc.pack("RAW_IMU", (1_000_000 + 5000 * k, 0, 0, -1000, 0, 0, 0, 0, 0, 0, 0, 0), 0))
    out = dec.feed(enc.pack("RAW_IMU", (0,) * 12, 0))
    # THEN it carries no sample, and is counted
    assert out == [] and dec.counts["no_timestamp"] == 1
    assert dec.rejected()["no_timestamp"] == 1


@pytest.mark.parametrize("value", ["nan", "inf", "1e308"])
def test_a_lever_arm_that_makes_no_sense_is_refused_naming_the_field(value):
    # GIVEN a lever arm of NaN, infinity or 1e308 WHEN the configuration is loaded THEN refused
    with pytest.raises(ConfigError, match=r"filter\.gps\.lever_arm_b"):
        load_config(overrides=[f"filter.gps.lever_arm_b=[{value}, 0, 0]"])


def test_cross_field_checks_run_wherever_a_config_is_loaded():
    with pytest.raises(ConfigError, match="downweight_prob"):
        load_config(overrides=["filter.gate.downweight_prob=0.9999", "filter.gate.gate_prob=0.99"])
    with pytest.raises(ConfigError, match="signing_key"):
        load_config(overrides=["codec.signing_key=abc"])


def test_garbage_and_good_frames_in_one_datagram_over_udp():
    # GIVEN a service listening on loopback UDP
    timed = emitter_frames(3.0)
    frames = [f for _, f in timed]
    link = MavlinkLink("udpin:127.0.0.1:0")
    port = link.local_port
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rng = random.Random(7)
    # WHEN every datagram holds garbage, a good frame and the first half of another frame
    sent = 0
    for i, f in enumerate(frames):
        junk = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 40))).replace(b"\xfd", b"\x00")
        half = frames[(i + 1) % len(frames)][:9]
        tx.sendto(junk + f + half, ("127.0.0.1", port))
        sent += 1
    tx.close()
    result = {}

    def go():
        # (no wait for the vehicle's parameters: held samples would move no time on before the
        # 2.9 s of wall time that end a run that never saw its data start)
        result["s"] = run(load_config(overrides=["codec.read_params=false"]), in_link=link, out_links=[], log=None,
                          quiet=True, fast=True, duration_s=2.9)

    th = threading.Thread(target=go)
    th.start()
    th.join(20)
    assert not th.is_alive()
    s = result["s"]
    # THEN every good frame up to the end is taken (a tail never joins the next datagram), and
    # the halves left at a datagram's end are counted as truncated
    taken = s["received"]["RAW_IMU"] + s["received"]["SIM_STATE"]
    assert taken == sum(1 for t, f in timed if f[7] in (27, 108) and t <= s["duration_s"] * 1e6 + 1000)
    assert s["rejected"]["truncated"] > 0


def test_an_interleaved_spoofer_gets_at_most_one_text_per_kind_per_5_s():
    # GIVEN a survey WHEN every GPS fix is followed by a spoofed one 550 m north, same system
    frames = emitter_frames(40.0)
    enc = Encoder(CodecConfig(own_sysid=1, own_compid=1))
    dec = Decoder()
    script = []
    for t, f in frames:
        script.append((t / 1e6, f))
        out = dec.feed(f)
        if f[7] == 24 and out:
            m = out[0].message()
            vals = [getattr(m, n) for n in m.ordered_fieldnames]
            vals[0] += 1000  # just after the real fix: not stale
            vals[1] += 50_000  # 0.005 deg of latitude
            script.append((t / 1e6, enc.pack("GPS_RAW_INT", tuple(vals), t)))
    # (no wait for the vehicle's parameters: the samples held meanwhile would come in a burst, and
    # the texts are spaced by the data's time, not the wall's)
    s, rec, _ = live_run(script, ["codec.read_params=false"])
    texts = [(w, " ".join(m.text.split(" ")[:3])) for w, m in rec.messages() if m.get_type() == "STATUSTEXT"]
    # THEN texts of one kind are at least 5 s apart, and the rest are counted
    by_kind: dict = {}
    for w, kind in texts:
        by_kind.setdefault(kind, []).append(w)
    for kind, ws in by_kind.items():
        assert all(b - a >= 4.9 for a, b in zip(ws, ws[1:])), (kind, ws)
    assert s["statustext_suppressed"] > 100 and len(texts) < 25


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="socket drop counts are Linux's")
def test_datagrams_the_socket_dropped_are_counted():
    # GIVEN a UDP link with a small buffer WHEN 20,000 datagrams arrive before it reads
    link = MavlinkLink("udpin:127.0.0.1:0", rcvbuf_bytes=1 << 16)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for _ in range(20_000):
        tx.sendto(bytes(52), ("127.0.0.1", link.local_port))
    got = 0
    while True:
        chunks = link.recv(0.05)
        if not chunks:
            break
        got += len(chunks)
    tx.sendto(bytes(52), ("127.0.0.1", link.local_port))  # the next datagram carries the count
    got += len(link.recv(0.5))
    tx.close()
    # THEN what was read and what the kernel dropped add up to what was sent
    assert link.socket_drops() > 0 and got + link.socket_drops() == 20_001
    assert link.counts["socket_drops"] == link.socket_drops()
    link.close()


def test_a_live_run_through_faults_replays_to_the_same_solution(tmp_path):
    # GIVEN a live run whose link brought a 3 s late second path, a stray sender and a reboot
    # of the vehicle (its clock starting again at 0.5 s after a 2 s silence)
    frames = emitter_frames(30.0)
    script = [(t / 1e6, f) for t, f in frames if t < 15_000_000]
    script += [(t / 1e6 + 3.0, f) for t, f in frames if 5_000_000 <= t < 15_000_000]
    enc = Encoder(CodecConfig(own_sysid=1, own_compid=1))
    dec = Decoder()
    for t, f in frames:
        d = dec.feed(f)
        if t >= 15_000_000 and d and d[0].message() is not None and f[7] == 27:
            m = d[0].message()
            vals = [getattr(m, n) for n in m.ordered_fieldnames]
            vals[0] = vals[0] - 15_000_000 + 500_000  # time_usec since the new boot
            script.append((t / 1e6 + 2.0, enc.pack("RAW_IMU", tuple(vals), t)))
    script.sort(key=lambda x: x[0])
    live, _, _ = live_run(script, log=str(tmp_path / "live.mcap"))
    assert live["received"].get("clock_reboot") == 1 and live["rejected"]["stale"] > 1000
    # WHEN its log is replayed THEN the solution is the run's, to the byte
    from navsvc.io.mcapread import LogReader
    from navsvc.replay import replay
    replay(tmp_path / "live.mcap", output=tmp_path / "re.mcap", quiet=True)
    a = [m for _, _, m in LogReader(tmp_path / "live.mcap").records(["/navsvc/solution"])]
    b = [m for _, _, m in LogReader(tmp_path / "re.mcap").records(["/navsvc/solution"])]
    assert len(a) > 500 and a == b


def test_a_live_runs_magnetic_model_date_is_the_days_and_its_replay_uses_it(tmp_path):
    # GIVEN a live run on a link (the magnetic model needs the date: the wall clock's day)
    frames = emitter_frames(20.0)
    s1, rec1, _ = live_run([(t / 1e6, f) for t, f in frames], log=str(tmp_path / "live.mcap"))
    s2, rec2, _ = live_run([(t / 1e6, f) for t, f in frames])
    # THEN two runs the same day send the same positions (the date is the day's, not the second's)
    assert positions(rec1) and [p[1:] for p in positions(rec1)] == [p[1:] for p in positions(rec2)]
    texts = [m.text for _, m in rec1.messages() if m.get_type() == "STATUSTEXT"]
    assert any("(WMM)" in t for t in texts)
    # AND the log records the date, so that its replay uses the same model
    from navsvc.io.mcapread import LogReader
    assert LogReader(tmp_path / "live.mcap").metadata["navsvc"]["date"].count("-") == 2


def test_between_outputs_the_loop_naps_and_no_output_comes_later():
    # GIVEN a 20 s survey (100 Hz IMU, LOCAL_POSITION_NED at 50 Hz) on the live loop
    script = [(t / 1e6, f) for t, f in emitter_frames(20.0)]
    # WHEN it runs waking for every frame, and with the default naps between outputs
    eager, eager_rec, _ = live_run(script, ["codec.coalesce_margin_ms=0"])
    napping, rec, _ = live_run(script)
    # THEN it napped, between almost every pair of outputs, and the same positions went out at
    # the same wall times: the frame that makes an output was read as it came
    assert "naps" not in eager
    n_pos = len(positions(rec))
    assert napping["naps"]["count"] >= 0.8 * n_pos
    assert positions(rec) == positions(eager_rec)
    assert napping["messages_in"] == eager["messages_in"] and napping["rejected"] == eager["rejected"]


def test_before_any_sample_the_heartbeat_goes_out_from_the_first_second():
    # GIVEN an autopilot that sends its HEARTBEAT and nothing else (no IMU streamed)
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    hb = [(0.5 + i, mavlink2.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3).pack(mav)) for i in range(6)]
    # WHEN navsvc runs on its link for those 6 s
    s, rec, _ = live_run(hb)
    sent = [(t, m) for t, m in rec.messages()]
    beats = [t for t, m in sent if m.get_type() == "HEARTBEAT"]
    # THEN a HEARTBEAT goes out within the first second and once a second after it (a ground
    # station sees the component), each with an ESTIMATOR_STATUS that claims no solution, and
    # the missing IMU is said
    assert beats[0] < 1.0 and len(beats) >= 5 and all(0.9 <= b - a <= 1.1 for a, b in zip(beats, beats[1:]))
    status = [m for _, m in sent if m.get_type() == "ESTIMATOR_STATUS"]
    assert len(status) >= len(beats) - 1
    assert all(m.flags == 0 and math.isnan(m.pos_horiz_accuracy) for m in status)
    assert any(m.get_type() == "STATUSTEXT" and "no IMU data" in m.text for _, m in sent)
    assert s["samples"] == 0
