"""navsvc run over loopback UDP against a vehicle that says hostile things (issue 27): GIVEN a
played flight WHEN the vehicle's parameters hold values no configuration takes THEN the run goes
on with the others, the refusals counted and logged."""

import math
import threading

from navsvc.io.links import MavlinkLink
from navsvc.io.mcapread import LogReader
from navsvc.service import load_config, run
from sitl.autopilot import Autopilot, play

from test_live_vehicle import flight


def test_hostile_parameter_values_are_refused_one_by_one_and_the_run_goes_on(tmp_path):
    params = {"GPS_DELAY_MS": 200.0, "COMPASS_DEC": math.nan, "GPS_POS1_X": 1e30, "GPS_POS1_Y": 0.0,
              "GPS_POS1_Z": 0.0}
    source = MavlinkLink("udpin:127.0.0.1:0")
    port = source.local_port
    ap = Autopilot(params, "ardupilot")
    done = threading.Event()
    vehicle = MavlinkLink(f"udpout:127.0.0.1:{port}")
    played = flight()
    th = threading.Thread(target=lambda: play(played, vehicle, ap, speed=8.0, stop=done.is_set), daemon=True)
    th.start()
    try:
        summary = run(load_config(None, ["codec.request_imu_hz=200"]), source=f"udpin:127.0.0.1:{port}",
                      in_link=source, log=str(tmp_path / "live.mcap"), duration_s=8, quiet=True,
                      explicit=set())
    finally:
        done.set()
        th.join(5)
        vehicle.close()
    assert summary["vehicle_param_refused"] == 2
    assert summary["mode_time_s"].get("AIDED", 0) > 10
    records = [m for _, _, m in LogReader(tmp_path / "live.mcap").messages(["/navsvc/vehicle"])]
    assert {k: v for k, v in records[0]["applied"].items() if k != "filter.imu.delay_s"} == {"filter.gps.latency_s": 0.2}
    assert set(records[0]["refused"]) == {"filter.align.mag_declination_rad", "filter.gps.lever_arm_b"}
    why = records[0]["refused"]
    assert why["filter.align.mag_declination_rad"].endswith("= nan: must be finite")
    assert "out of range" in why["filter.gps.lever_arm_b"]


class _Out:
    """An output link that keeps the wall time of every LOCAL_POSITION_NED sent."""

    def __init__(self):
        import time
        self._clock = time.monotonic
        self.positions: list[float] = []

    def send(self, data: bytes) -> None:
        if data[0] == 0xFD and data[7] == 32:  # LOCAL_POSITION_NED
            self.positions.append(self._clock())

    def recv(self, timeout_s: float = 0.0) -> list[bytes]:
        return []

    def close(self) -> None:
        pass


def test_floods_bursts_and_an_early_stamp_over_udp_move_neither_vehicle_nor_clock():
    # GIVEN the survey played at real time into navsvc over loopback UDP
    import socket
    import time

    from linkfaults import emitter_frames
    from navsvc.bench.hostile import restamped
    from test_live_fuzz import _resign

    frames = emitter_frames(14.0)
    imu = [f for _, f in frames if f[7] == 27]
    boot = [f for t, f in frames if t < 300_000]
    early = restamped(next(f for t, f in frames if f[7] == 27 and t >= 9_000_000), 300_000)
    source = MavlinkLink("udpin:127.0.0.1:0")
    port = source.local_port
    done = threading.Event()

    def vehicle():
        # WHEN, besides, 5,000 RAW_IMU of sysid 7 (no HEARTBEAT) come at 4 s as fast as they go,
        # the first 0.3 s again at 6 s and at 7 s, and one frame 0.3 s early at 9 s
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        t0 = time.monotonic()
        extra = {4.0: [_resign(imu[i % len(imu)], 7) for i in range(5_000)], 6.0: boot, 7.0: boot, 9.0: [early]}
        for t, f in frames:
            if done.is_set():
                break
            wait = t0 + t / 1e6 - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            tx.sendto(f, ("127.0.0.1", port))
            for at in [a for a in extra if t / 1e6 >= a]:
                for g in extra.pop(at):
                    tx.sendto(g, ("127.0.0.1", port))
        tx.close()

    th = threading.Thread(target=vehicle, daemon=True)
    out = _Out()
    th.start()
    try:
        s = run(load_config(None, ["codec.read_params=false"]), source=f"udpin:127.0.0.1:{port}", in_link=source,
                out_links=[out], log=None, duration_s=12, quiet=True)
    finally:
        done.set()
        th.join(20)
    # THEN the vehicle is kept, the clock neither reboots nor jumps, nothing resets, the data time is
    # the stream's, and positions never stop for a second (what the socket dropped is counted).
    # (A flood holds the genuine frames up while it is read: 20,000 datagrams at once stopped the
    # positions 0.93 s here, some 21,000 datagrams a second; faster floods overflow the socket,
    # and the genuine frames go with the rest, counted socket_drops.)
    assert s["received"].get("vehicle_switch", 0) == 0
    assert "clock_reboot" not in s["received"] and "clock_jump" not in s["received"]
    assert "reset" not in s["fixes"] and s["duration_s"] <= 12.05
    # (beyond its budget, codec.flood_rate_hz, a sender's frames are dropped unread: flood)
    r = s["rejected"]
    assert r.get("other_vehicle", 0) + r.get("flood", 0) + r.get("link:socket_drops", 0) == 5_000
    gaps = [b - a for a, b in zip(out.positions, out.positions[1:])]
    assert len(out.positions) > 400 and max(gaps) < 1.0, max(gaps)
