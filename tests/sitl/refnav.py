"""A reference WGS-84 NED strapdown for the emitter's tests, written independently of sitl.

Plain floats (fast per sample). The emitter's samples are instantaneous values:
body rates are taken as linear over each interval (a third-order rotation vector
with its coning term); the specific
force, rotated to NED, is integrated with the third-order Adams-Moulton rule
(a trapezoid would lose the centripetal force's rotation during long turns,
about 1.5 m in the 10-minute survey at 200 Hz); gravity, Coriolis and position
by Heun's method.
"""

from __future__ import annotations

import math

from navsvc import earth
from navsvc.rotation import quat_product


def _qrot(rx, ry, rz):
    a = math.sqrt(rx * rx + ry * ry + rz * rz)
    if a < 1e-12:
        return (1.0, 0.5 * rx, 0.5 * ry, 0.5 * rz)
    s = math.sin(0.5 * a) / a
    return (math.cos(0.5 * a), s * rx, s * ry, s * rz)


def _dcm(q):
    w, x, y, z = q
    return ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))


def _deriv(lat, alt, v):
    """(lat', lon', alt', v_n' less the specific force) of the NED mechanisation."""
    r_n, r_e = earth.radii(lat)
    vn, ve, vd = v
    wie = earth.RATE
    sl, cl = math.sin(lat), math.cos(lat)
    # 2 w_ie + w_en
    ox = 2 * wie * cl + ve / (r_e + alt)
    oy = -vn / (r_n + alt)
    oz = -2 * wie * sl - ve * math.tan(lat) / (r_e + alt)
    g = earth.gravity(lat, alt)
    an = -(oy * vd - oz * ve)
    ae = -(oz * vn - ox * vd)
    ad = -(ox * ve - oy * vn) + g
    return vn / (r_n + alt), ve / ((r_e + alt) * cl), -vd, (an, ae, ad)


def integrate(imu, lat, lon, alt, vel_n, quat_nb):
    """Integrate ImuSamples from the state at the first sample's time.

    Returns a list of (time_us, lat, lon, alt, vel_n, quat_nb), one per sample.
    """
    q = tuple(quat_nb)
    v = tuple(vel_n)
    out = [(imu[0].time_us, lat, lon, alt, v, q)]
    prev = imu[0]
    f_hist = []  # specific force in NED at the previous two samples
    for s in imu[1:]:
        dt = (s.time_us - prev.time_us) * 1e-6
        # rotation vector of a rate varying linearly over the step, to third order
        (ax, ay, az), (bx, by, bz) = prev.gyro_b, s.gyro_b
        k = dt * dt / 12.0
        w = (0.5 * (ax + bx) * dt + k * (ay * bz - az * by), 0.5 * (ay + by) * dt + k * (az * bx - ax * bz),
             0.5 * (az + bz) * dt + k * (ax * by - ay * bx))
        r_n, r_e = earth.radii(lat)
        w_in = (earth.RATE * math.cos(lat) + v[1] / (r_e + alt), -v[0] / (r_n + alt),
                -earth.RATE * math.sin(lat) - v[1] * math.tan(lat) / (r_e + alt))
        c0 = _dcm(q)
        q1 = quat_product(quat_product(_qrot(*(-x * dt for x in w_in)), q), _qrot(*w))
        n = math.sqrt(sum(x * x for x in q1))
        q1 = tuple(x / n for x in q1)
        c1 = _dcm(q1)
        f0 = tuple(sum(c0[i][j] * prev.accel_b[j] for j in range(3)) for i in range(3))
        f1 = tuple(sum(c1[i][j] * s.accel_b[j] for j in range(3)) for i in range(3))
        if f_hist:
            fm = f_hist[-1]
            dv_f = tuple((5 * c + 8 * b - a) * dt / 12 for a, b, c in zip(fm, f0, f1))
        else:
            dv_f = tuple(0.5 * (b + c) * dt for b, c in zip(f0, f1))
        f_hist = [f0]
        d1 = _deriv(lat, alt, v)
        lat_p, alt_p = lat + d1[0] * dt, alt + d1[2] * dt  # longitude does not feed back
        v_p = tuple(a + b * dt + c for a, b, c in zip(v, d1[3], dv_f))
        d2 = _deriv(lat_p, alt_p, v_p)
        lat += 0.5 * (d1[0] + d2[0]) * dt
        lon += 0.5 * (d1[1] + d2[1]) * dt
        alt += 0.5 * (d1[2] + d2[2]) * dt
        v = tuple(a + 0.5 * (b + c) * dt + f for a, b, c, f in zip(v, d1[3], d2[3], dv_f))
        q = q1
        out.append((s.time_us, lat, lon, alt, v, q))
        prev = s
    return out
