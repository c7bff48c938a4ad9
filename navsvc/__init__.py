"""navsvc: a GNSS/INS navigation service.

A strapdown INS corrected by an error-state Kalman filter fed with GPS
position and velocity (the cascade INS/DGPS integration of R. Stancic,
"Integracija sistema inercijalne navigacije i GPS-a"), with prediction mode
when GPS is missing and adaptive measurement noise.

Conventions (written once, used everywhere)
-------------------------------------------
Frames
    ``n``  navigation frame: local North-East-Down (NED) at the vehicle.
    ``b``  body frame: Forward-Right-Down (FRD).
    ``e``  Earth-centred Earth-fixed (ECEF), WGS-84.
    Local positions ``pos_n`` are NED metres about the origin (the first good
    GPS fix, or a configured one).
Rotations
    ``mat_nb`` is the direction cosine matrix taking body vectors to the
    navigation frame: ``vec_n = mat_nb @ vec_b``. ``quat_nb`` is the same
    rotation as a unit quaternion ``(w, x, y, z)``, scalar first.
    Euler angles are ``(roll, pitch, yaw)`` in radians, ZYX order.
Units
    SI and radians inside: metres, metres per second, m/s^2, rad, rad/s,
    seconds, gauss for magnetic field. A name carries its unit only where
    it is not SI (``lat_dege7``, ``alt_mm``, ``eph_cm``); wire and log formats
    are converted at the edge, in ``navsvc.io``, and nowhere else: MAVLink
    frames (a link's, a tlog's, an MCAP's raw frames) in ``navsvc.io.codec``,
    each log format in its reader (``dataflash``, ``ulog``, ``comma``,
    ``rtklib``; ``tlogref`` reads a tlog's autopilot solution and SIMSTATE
    into references and truth with pymavlink).
Time
    Integer microseconds ``time_us`` on one service timeline. The
    navigation core never reads the wall clock: a live run and its replay
    compute the same numbers.
Layering
    The navigation core (``earth``, ``rotation``, ``types``, ``config``,
    ``strapdown``, ``error_models``, ``kalman``, ``filter``, ``navigator``, ``aiding``, ``truth`` ...)
    imports no pymavlink, mcap, socket or clock, nor ``navsvc.io`` or the
    service. ``navsvc.io`` holds everything that touches the outside world and
    imports nothing of ``navsvc.analysis`` (comparisons, metrics, the report),
    which sits above both. tests/test_layering.py holds all three.

The embedding API
-----------------
The names in ``__all__`` are navsvc's public Python API::

    from navsvc import Navigator, FilterConfig, ImuSample, GnssFix

    nav = Navigator(FilterConfig.from_mapping({"gps": {"latency_s": 0.1}}))
    sol = nav.add_imu(ImuSample(time_us, gyro_b, accel_b))   # NavSolution, or None while aligning
    report = nav.add_gnss(GnssFix(time_us, 3, lat_rad, lon_rad, alt_m, (vn, ve), vd))  # FixReport

They follow semantic versioning from 0.2.0, the first version with them:
within a major version (and, while it is 0, a minor one) a name in
``__all__`` is neither removed nor renamed, a method keeps its signature, a
sample's fields keep their names, order and units, and new fields come last
with defaults; a release that breaks one of these raises the major (while 0,
the minor) number and says what broke in the README. Everything
else (modules, private names, the MCAP topics' extra fields) may change in
any release. They are imported on first use, so ``import navsvc`` stays
cheap (no numba compilation until a Navigator is made).
"""

__version__ = "0.2.0"

from . import jitcache as _jitcache  # noqa: E402  (before any kernel loads: see its docstring)

_jitcache.refresh()

# public name -> module that defines it (imported lazily by __getattr__)
_PUBLIC = {
    "Navigator": "navigator", "FilterConfig": "filter",
    "ImuSample": "types", "GnssFix": "types", "TruthSample": "types", "ReferenceSample": "types",
    "NavSolution": "types", "NavMode": "types", "FixReport": "types", "FixOutcome": "types",
    "FilterStatus": "types", "NavEvent": "types", "EventKind": "types", "FixType": "types",
    "NavsvcError": "errors", "ConfigError": "errors", "InputError": "errors",
}
__all__ = sorted(_PUBLIC) + ["__version__"]


def __getattr__(name: str):
    module = _PUBLIC.get(name)
    if module is None:
        raise AttributeError(f"module 'navsvc' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value  # the next access skips this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_PUBLIC))
