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
    it is not SI (``lat_dege7``, ``alt_mm``, ``eph_cm``); wire formats are
    converted in ``navsvc.io.codec`` and nowhere else.
Time
    Integer microseconds ``time_us`` on one service timeline. The
    navigation core never reads the wall clock: a live run and its replay
    compute the same numbers.
Layering
    The navigation core (``earth``, ``rotation``, ``types``, ``config``,
    ``strapdown``, ``error_models``, ``kalman``, ``filter``) imports no
    pymavlink, mcap, socket or clock. ``navsvc.io`` holds everything that
    touches the outside world.
"""

__version__ = "0.1.0"
