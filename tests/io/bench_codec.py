"""Decode cost per message: navsvc's codec (frames -> typed samples) vs pymavlink.

Not a test (timings do not belong in tests): run ``python tests/io/bench_codec.py [REPS]``.
CPU time (process_time), best of REPS, runs interleaved so both sides see the same load.
"""
import random, sys, time
from pathlib import Path
sys.path.insert(0, str(Path(__file__).parent))
from mavref import mav, raw_imu, gps_raw_int, highres_imu, scaled_imu, sim_state
from pymavlink.dialects.v20 import common as mavlink2
from navsvc.io.codec import Decoder

def frames(kind, n=10000):
    rng = random.Random(1); m = mav(); out = []
    for k in range(n):
        t = 1_000_000 + 2500*k
        if kind == 'RAW_IMU': msg = raw_imu(rng, t); msg.id = 0
        elif kind == 'SCALED_IMU': msg = scaled_imu(rng, t // 1000 + k)
        elif kind == 'HIGHRES_IMU': msg = highres_imu(rng, t); msg.id = 0
        elif kind == 'SIM_STATE': msg = sim_state(rng)
        else: msg = gps_raw_int(rng, t); msg.lat = msg.lon = msg.alt = 0
        out.append(msg.pack(m))
    return out

def cost(fn, n, reps):
    best = 1e9
    for _ in range(reps):
        t0 = time.process_time(); fn(); best = min(best, (time.process_time() - t0) / n * 1e6)
    return best

reps = int(sys.argv[1]) if len(sys.argv) > 1 else 15
for kind in ['RAW_IMU', 'SCALED_IMU', 'HIGHRES_IMU', 'GPS_RAW_INT', 'SIM_STATE']:
    fs = frames(kind); blob = b''.join(fs)
    chunks = [blob[i:i+4096] for i in range(0, len(blob), 4096)]
    def ours(src):
        def run():
            d = Decoder(); n = 0
            for f in src: n += len(d.feed(f))
            assert n == len(fs) or kind in ('SCALED_IMU', 'SIM_STATE'), n
        return run
    def pym(src):
        def run():
            p = mavlink2.MAVLink(None); p.robust_parsing = True
            for f in src: p.parse_buffer(f)
        return run
    from navsvc.types import ImuSample
    def pym_typed(src):
        # what the codec would cost on pymavlink: parse, then the same conversion to ImuSample
        def run():
            p = mavlink2.MAVLink(None); p.robust_parsing = True
            for f in src:
                for m in p.parse_buffer(f) or ():
                    if kind in ('RAW_IMU', 'SCALED_IMU', 'HIGHRES_IMU'):
                        ImuSample(m.time_usec if kind != 'SCALED_IMU' else m.time_boot_ms * 1000,
                                  (m.xgyro * 1e-3, m.ygyro * 1e-3, m.zgyro * 1e-3),
                                  (m.xacc * 9.80665e-3, m.yacc * 9.80665e-3, m.zacc * 9.80665e-3),
                                  (m.xmag * 1e-3, m.ymag * 1e-3, m.zmag * 1e-3), 0)
        return run
    r = {}
    for _ in range(3):  # interleave so both see the same machine load
        for name, fn in [('navsvc/datagram', ours(fs)), ('pymavlink/datagram', pym(fs)),
                         ('navsvc/4KiB', ours(chunks)), ('pymavlink/4KiB', pym(chunks)), ('pymavlink+ImuSample/datagram', pym_typed(fs))]:
            r[name] = min(r.get(name, 1e9), cost(fn, len(fs), reps // 3 or 1))
    print(kind.ljust(12), '  '.join(f'{k} {v:.2f}' for k, v in r.items()), ' us/msg',
          f" speedup x{r['pymavlink/datagram'] / r['navsvc/datagram']:.1f}")
