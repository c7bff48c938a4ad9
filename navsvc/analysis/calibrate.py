"""What a recording's sensors do, measured against its reference (``navsvc calibrate``).

From one recording (IMU samples, GNSS fixes, a reference track and, where the log
has it, the reference's attitude) this module measures:

- **IMU noise** of each IMU instance from its stationary spans (1 s windows whose
  specific-force norm varies by less than 0.15 m/s^2 and whose rate norm stays
  under 0.05 rad/s, at least 5 s long): overlapping Allan deviation per axis
  (``allantools.oadev``), the angle / velocity random walk (the median of
  ``adev(tau) sqrt(tau)`` over ``tau <= 1 s``), the bias instability (minimum
  adev / 0.664, and the tau where it is), the gyro bias at rest, and the
  specific-force norm at rest minus gravity.
- **Vibration** in motion: the part of the IMU the reference trajectory does not
  explain. The reference gives the specific force ``|dv_n/dt - g_n|`` (its
  positions through a smoothing spline) and the rotation rate (its attitude's,
  else its course rate); norms are compared, so no attitude is needed. What is
  left, less the white noise measured at rest, is the vibration; its spectrum
  (Welch, per body axis) gives the strongest line above 0.5 Hz.
- **GNSS error** against the reference (:func:`navsvc.analysis.compare.error_series`,
  so only where the reference is dense enough): the delay that fits best (the
  receiver's lag), then per axis the bias, the white part and a first-order
  Gauss-Markov part (sigma, tau) from the error's autocorrelation (and, besides, from its
  increments over the first lags), the velocity
  error, and the reported accuracy over the actual error.
- **Timing**: IMU period, its jitter, repeated and missing samples, the sensor's
  quantisation step; GNSS period and jitter.

Everything is SI and radians in the result (the profile converts to the emitter's
units). The estimator is not involved: this is measurement of data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import earth
from .compare import Track, error_series

G_TOL_M_S2 = 0.15  # stationary: the specific-force norm's std in a 1 s window below this
RATE_TOL_RAD_S = 0.05  # ... and the rate norm below this
MIN_SPAN_S = 5.0
GM_MIN_TAU_S = 1.0  # the shortest bias-instability time constant fitted
INCREMENT_LAGS = 5  # the GNSS error's white part and slow diffusion: from its increments over these lags
REST_SPEED_M_S, MIN_REST_FIXES = 0.1, 20  # the fixes' velocity noise at rest, where there are enough of them
LAG_RANGE_S, LAG_STEP_S, LAG_FINE_S = 0.5, 0.01, 0.001
LINE_MIN_HZ = 0.5
DEG = math.pi / 180.0


@dataclass
class Recording:
    """What calibration reads: one IMU instance's samples, the fixes, the reference."""

    name: str
    vehicle: str
    imu_t_us: np.ndarray  # (n,) int64
    gyro: np.ndarray  # (n, 3) rad/s FRD
    accel: np.ndarray  # (n, 3) m/s^2 FRD
    gnss: list  # GnssFix
    reference: Track  # lla
    reference_name: str
    attitude_t_us: np.ndarray | None = None  # the reference's attitude, where it has one
    quat_nb: np.ndarray | None = None  # (m, 4) scalar first
    vel_n: np.ndarray | None = None  # (m, 3) the simulator's velocity at attitude_t_us, where it has one
    sensor: int = 0
    told_latency: float | None = None  # the GNSS latency the vehicle tells the filter (its parameters), s
    scored: bool = True  # the track is a reference to score against (else only where the vehicle was)
    notes: list[str] = field(default_factory=list)


# -- the reference's kinematics -------------------------------------------------------------

def reference_kinematics(ref: Track, t_us: np.ndarray, noise_m: float = 0.01) -> dict[str, np.ndarray]:
    """NED position (about the reference's first point), velocity and acceleration at ``t_us``
    (inside the reference's span), from quintic smoothing splines of its positions
    (``noise_m``: the reference's own noise, which sets how much the spline may smooth)."""
    from scipy.interpolate import UnivariateSpline

    t = (ref.time_us - ref.time_us[0]) * 1e-6
    lat0, lon0, _ = ref.pos[0]
    r_n, r_e = earth.radii(lat0)
    ned = np.stack([(ref.pos[:, 0] - lat0) * (r_n + ref.pos[:, 2]),
                    (ref.pos[:, 1] - lon0) * (r_e + ref.pos[:, 2]) * math.cos(lat0),
                    -(ref.pos[:, 2] - ref.pos[0, 2])], axis=1)
    tq = (np.asarray(t_us) - ref.time_us[0]) * 1e-6
    out = {"pos": np.empty((len(tq), 3)), "vel": np.empty((len(tq), 3)), "acc": np.empty((len(tq), 3))}
    for k in range(3):
        s = UnivariateSpline(t, ned[:, k], k=5, s=len(t) * noise_m ** 2)
        out["pos"][:, k], out["vel"][:, k], out["acc"][:, k] = s(tq), s(tq, 1), s(tq, 2)
    out["lat"] = lat0 + out["pos"][:, 0] / (r_n + ref.pos[0, 2])
    out["alt"] = ref.pos[0, 2] - out["pos"][:, 2]
    return out


def specific_force_norm(kin: dict[str, np.ndarray]) -> np.ndarray:
    """``|dv_n/dt - g_n|`` of the reference (Coriolis and transport terms, below 1 mm/s^2 here, left out)."""
    g = earth.gravity_array(kin["lat"], kin["alt"])
    f = kin["acc"].copy()
    f[:, 2] -= g
    return np.linalg.norm(f, axis=1)


def rate_norm(rec: Recording, t_us: np.ndarray, kin: dict[str, np.ndarray]) -> np.ndarray:
    """The reference's rotation rate norm at ``t_us``: from its attitude where it has one
    (quaternion differences), else its course rate (a ground vehicle's yaw rate)."""
    if rec.quat_nb is not None and len(rec.quat_nb) > 2:
        q = _continuous(rec.quat_nb)
        dt = np.diff(rec.attitude_t_us) * 1e-6
        dot = np.clip(np.abs(np.sum(q[1:] * q[:-1], axis=1)), 0.0, 1.0)
        w = 2.0 * np.arccos(dot) / dt
        tm = 0.5 * (rec.attitude_t_us[1:] + rec.attitude_t_us[:-1])
        return np.interp(t_us, tm, w)
    v = kin["vel"]
    course = np.unwrap(np.arctan2(v[:, 1], v[:, 0]))
    speed = np.hypot(v[:, 0], v[:, 1])
    rate = np.gradient(course, np.asarray(t_us) * 1e-6)
    return np.where(speed > 0.5, np.abs(rate), 0.0)


def _continuous(q: np.ndarray) -> np.ndarray:
    """Quaternions with the sign of each chosen next to the last (q and -q are one rotation)."""
    out = q.copy()
    flip = np.sum(out[1:] * out[:-1], axis=1) < 0
    sign = np.concatenate([[1.0], np.where(np.cumsum(flip) % 2, -1.0, 1.0)])
    return out * sign[:, None]


# -- IMU ------------------------------------------------------------------------------------

def stationary_spans(t_us: np.ndarray, gyro: np.ndarray, accel: np.ndarray,
                     min_s: float = MIN_SPAN_S) -> list[tuple[int, int]]:
    """Half-open ``[a, b)`` sample index spans at rest (see the module docstring)."""
    if len(t_us) < 4:
        return []
    t = (t_us - t_us[0]) * 1e-6
    win = np.floor(t).astype(np.int64)
    fn, wn = np.linalg.norm(accel, axis=1), np.linalg.norm(gyro, axis=1)
    still = np.zeros(win[-1] + 1, bool)
    for k in np.unique(win):
        m = win == k
        if m.sum() >= 3:
            still[k] = fn[m].std() < G_TOL_M_S2 and wn[m].max() < RATE_TOL_RAD_S
    spans, k = [], 0
    while k < len(still):
        if still[k]:
            j = k
            while j < len(still) and still[j]:
                j += 1
            if j - k >= min_s:
                idx = np.flatnonzero((win >= k) & (win < j))
                spans.append((int(idx[0]), int(idx[-1]) + 1))
            k = j
        else:
            k += 1
    return spans


ALLAN_TERMS = ("white", "bounded", "bias_instability", "tau_min_s", "gm_sigma", "gm_tau_s")


def allan(x: np.ndarray, rate_hz: float) -> dict:
    """Overlapping Allan deviation of a rate signal ``x`` (n,) sampled at ``rate_hz`` and its terms:
    ``adev^2 = 3 Q^2 / tau^2 + N^2 / tau + (0.664 B)^2 + K^2 tau / 3`` fitted with non-negative
    coefficients (IEEE 952's slopes -1, -1/2, 0, +1/2): ``bounded`` Q (quantisation, or an
    oscillation whose integral stays bounded), ``white`` N (unit/sqrt(Hz): angle or velocity random
    walk), ``bias_instability`` B (the flat floor), ``rate_walk`` K; and the tau of the minimum."""
    try:
        import allantools
    except ImportError:
        from ..errors import NavsvcError
        raise NavsvcError("navsvc calibrate needs allantools: pip install 'navsvc[calibrate]'") from None
    from scipy.optimize import nnls

    taus, adev, _, _ = allantools.oadev(np.asarray(x, float), rate=rate_hz, data_type="freq", taus="octave")
    ok = np.isfinite(adev) & (adev > 0)
    taus, adev = taus[ok], adev[ok]
    if not len(taus):
        return {"taus_s": [], "adev": [], "white": math.nan, "bounded": math.nan, "bias_instability": math.nan,
                "rate_walk": math.nan, "tau_min_s": math.nan, "gm_sigma": math.nan, "gm_tau_s": math.nan}
    # relative least squares, each tau weighed by the square root of its number of clusters (the
    # longest taus, of a few clusters, are the least certain)
    basis = np.stack([3.0 / taus ** 2, 1.0 / taus, np.full_like(taus, 0.664 ** 2), taus / 3.0], axis=1)
    w = np.sqrt(len(x) / (taus * rate_hz))
    coef, _ = nnls(basis * (w / adev ** 2)[:, None], w)
    q, n, b, k = np.sqrt(coef)
    gm_sigma, gm_tau = _gauss_markov_fit(taus, adev, w)
    return {"taus_s": taus.tolist(), "adev": adev.tolist(), "white": float(n), "bounded": float(q),
            "bias_instability": float(b), "rate_walk": float(k), "tau_min_s": float(taus[int(np.argmin(adev))]),
            "gm_sigma": gm_sigma, "gm_tau_s": gm_tau}


def gauss_markov_avar(taus: np.ndarray, tau_c: float) -> np.ndarray:
    """Allan variance of a first-order Gauss-Markov process of unit sigma and correlation time
    ``tau_c``: ``(2 T / tau) (1 - (T / 2 tau) (3 - 4 exp(-tau / T) + exp(-2 tau / T)))``; it peaks at
    0.617 sigma at tau = 1.89 T and falls as white noise beyond, so it has no flat floor."""
    r = taus / tau_c
    return (2.0 * tau_c / taus) * (1.0 - (3.0 - 4.0 * np.exp(-r) + np.exp(-2.0 * r)) / (2.0 * r))


def _gauss_markov_fit(taus: np.ndarray, adev: np.ndarray, w: np.ndarray) -> tuple[float, float]:
    """(sigma, tau) of the Gauss-Markov bias whose Allan deviation, with the bounded, white and rate
    walk terms, fits the curve best (a search over tau, the rest non-negative least squares): what
    the emitter draws as its bias instability. The floor coefficient B is no such sigma: an emitted
    Gauss-Markov's fit returns a third of its sigma or less, and its curve's minimum lies at the
    longest tau, not at its time constant."""
    from scipy.optimize import nnls

    if len(taus) < 6:
        return math.nan, math.nan
    best = None
    # a hump inside the curve, two octaves from its end (one there is a drift) and at 1 s or more (one
    # of a few samples is the sensor's own low-pass, not a bias: the walk's IMU at rest fits one at 24 ms)
    lo, hi = max(2.0 * taus[0], GM_MIN_TAU_S), taus[-1] / 4.0
    if lo >= hi:
        return 0.0, math.nan
    for tau_c in np.geomspace(lo, hi, 60):
        basis = np.stack([3.0 / taus ** 2, 1.0 / taus, gauss_markov_avar(taus, tau_c), taus / 3.0], axis=1)
        coef, res = nnls(basis * (w / adev ** 2)[:, None], w)
        if best is None or res < best[0]:
            best = (res, float(tau_c), float(math.sqrt(coef[2])))
    return best[2], best[1]


def imu_timing(t_us: np.ndarray, gyro: np.ndarray, accel: np.ndarray) -> dict:
    """Period, jitter, repeated rows (a sensor that did not update), gaps, quantisation steps."""
    dt = np.diff(t_us).astype(float)
    period = float(np.median(dt)) if len(dt) else math.nan
    regular = dt[(dt > 0.5 * period) & (dt < 1.5 * period)]
    row = np.hstack([gyro, accel])
    rep = np.all(row[1:] == row[:-1], axis=1)
    return {"period_us": period, "rate_hz": 1e6 / period if period else math.nan,
            "jitter_us": float(np.std(regular)) if len(regular) else math.nan,
            "jitter_p99_us": float(np.percentile(np.abs(regular - period), 99)) if len(regular) else math.nan,
            "repeat_frac": float(rep.mean()) if len(rep) else 0.0,
            "gap_frac": float(np.sum(np.maximum(np.rint(dt / period) - 1, 0)) / max(len(dt), 1)) if period else 0.0,
            "gyro_lsb_rad_s": _lsb(gyro), "accel_lsb_m_s2": _lsb(accel)}


def _lsb(x: np.ndarray) -> float:
    """The smallest step between distinct readings, per axis, at most: a quantised sensor's count
    (NaN where the readings look continuous: more distinct values than a tenth of the samples)."""
    steps = []
    for k in range(x.shape[1]):
        u = np.unique(x[:, k])
        if len(u) < 3 or len(u) > 0.1 * len(x):
            return math.nan
        steps.append(float(np.min(np.diff(u))))
    return max(steps)


def moving(rec: Recording, kin: dict[str, np.ndarray]) -> np.ndarray:
    """Where the reference says the vehicle moves (``kin`` over the recording's span): above 0.5 m/s,
    or (a multirotor) airborne, more than 1 m above both its first and its last point (where it took
    off and landed, which may differ in height): a hovering multirotor holds its place by control,
    not at rest."""
    out = np.linalg.norm(kin["vel"], axis=1) > 0.5
    if rec.vehicle == "copter":
        out |= kin["pos"][:, 2] < min(kin["pos"][0, 2], kin["pos"][-1, 2]) - 1.0
    return out


def _rest_spans(rec: Recording, noise_m: float) -> list[tuple[int, int]]:
    """The IMU's stationary spans (:func:`stationary_spans`), cut where the reference moves (a
    hover is still to the IMU's own test: its Allan deviation would be the control's motion)."""
    spans = stationary_spans(rec.imu_t_us, rec.gyro, rec.accel)
    if not rec.scored or len(rec.reference) < 8 or not spans:
        return spans
    t = rec.imu_t_us
    inside = (t >= rec.reference.time_us[0]) & (t <= rec.reference.time_us[-1])
    still = np.ones(len(t), bool)  # beyond the reference's span the IMU's own test stands
    still[inside] = ~moving(rec, reference_kinematics(rec.reference, t[inside], noise_m))
    period_s = float(np.median(np.diff(t))) * 1e-6
    out = []
    for a, b in spans:
        k = a
        while k < b:
            if not still[k]:
                k += 1
                continue
            j = k
            while j < b and still[j]:
                j += 1
            if (j - k) * period_s >= MIN_SPAN_S - 0.5 * period_s:
                out.append((k, j))
            k = j
    return out


def imu_noise(rec: Recording, noise_m: float = 0.01) -> dict:
    """Allan deviation and biases of the recording's IMU over its stationary spans (where its
    reference, if it has one, is at rest too)."""
    timing = imu_timing(rec.imu_t_us, rec.gyro, rec.accel)
    spans = _rest_spans(rec, noise_m)
    out = {"timing": timing, "stationary_s": [round((rec.imu_t_us[b - 1] - rec.imu_t_us[a]) * 1e-6, 1)
                                             for a, b in spans]}
    if not spans:
        out["allan"] = None
        return out
    a, b = max(spans, key=lambda s: s[1] - s[0])  # Allan needs one continuous span: the longest
    rate = timing["rate_hz"]
    res = {"span_s": [round((rec.imu_t_us[a] - rec.imu_t_us[0]) * 1e-6, 1),
                      round((rec.imu_t_us[b - 1] - rec.imu_t_us[0]) * 1e-6, 1)]}
    for name, x in (("gyro", rec.gyro[a:b]), ("accel", rec.accel[a:b])):
        axes = [allan(x[:, k] - x[:, k].mean(), rate) for k in range(3)]
        res[name] = {**{key: [ax[key] for ax in axes] for key in ALLAN_TERMS},
                     "sample_std": x.std(axis=0).tolist(),
                     "curves": [{"taus_s": ax["taus_s"], "adev": ax["adev"]} for ax in axes]}
    res["gyro_bias_rad_s"] = rec.gyro[a:b].mean(axis=0).tolist()
    t_mid = rec.imu_t_us[(a + b) // 2]
    g = earth.gravity(float(np.interp(t_mid, rec.reference.time_us, rec.reference.pos[:, 0])),
                      float(np.interp(t_mid, rec.reference.time_us, rec.reference.pos[:, 2])))
    res["accel_norm_minus_g_m_s2"] = float(np.linalg.norm(rec.accel[a:b].mean(axis=0)) - g)
    out["allan"] = res
    return out


def vibration(rec: Recording, noise: dict, noise_m: float) -> dict:
    """The IMU in motion minus what the reference trajectory implies (see the module docstring)."""
    if not rec.scored or len(rec.reference) < 8:
        return {"moving_s": 0.0}
    t = rec.imu_t_us
    inside = (t >= rec.reference.time_us[0]) & (t <= rec.reference.time_us[-1])
    kin = reference_kinematics(rec.reference, t[inside], noise_m)
    going = moving(rec, kin)  # a hovering multirotor vibrates: airborne counts as moving
    if going.sum() < 50:
        return {"moving_s": 0.0}
    f_ref = specific_force_norm(kin)
    w_ref = rate_norm(rec, t[inside], kin)
    gyro, accel = rec.gyro[inside], rec.accel[inside]
    rate = noise["timing"]["rate_hz"]
    al = noise.get("allan")
    # the white noise per sample at rest: what is left beyond it is vibration
    n_g = np.asarray(al["gyro"]["sample_std"]) if al else np.zeros(3)
    n_a = np.asarray(al["accel"]["sample_std"]) if al else np.zeros(3)
    res_f = np.linalg.norm(accel, axis=1)[going] - f_ref[going]
    # a norm's residual is the projection on the specific force's direction: one axis's worth
    acc_axis = math.sqrt(max(float(np.var(res_f)) - float(np.mean(n_a ** 2)), 0.0))
    w2 = np.sum(gyro[going] ** 2, axis=1) - w_ref[going] ** 2
    gyro_axis = math.sqrt(max(float(np.mean(w2)) - float(np.sum(n_g ** 2)), 0.0) / 3.0)
    # per axis: the IMU less the truth of the reference's motion where it has an attitude (the
    # simulator's), else less its own 1 s mean (the trajectory's part at low frequency)
    lag = None
    if rec.quat_nb is not None:
        lag, truth_b = _truth_imu(rec, t[inside], noise_m)
        parts = {"accel": accel[going] - truth_b["accel"][going], "gyro": gyro[going] - truth_b["gyro"][going]}
    else:
        parts = {}
        k = max(1, int(round(rate)))
        for name, x in (("accel", accel), ("gyro", gyro)):
            xm = x[going]
            count = np.convolve(np.ones(len(xm)), np.ones(k), mode="same")  # fewer at the ends
            parts[name] = xm - np.stack([np.convolve(xm[:, i], np.ones(k), mode="same") / count
                                         for i in range(3)], axis=1)
    # biases in motion where nothing else tells them: the norms' mean residual (the accelerometer's
    # along the specific force), and a ground vehicle's gyro less its course rate (level assumed)
    bias_motion = {"accel_norm_m_s2": float(np.mean(res_f))}
    if rec.quat_nb is None and rec.vehicle in ("car",):
        rate_z = np.gradient(np.unwrap(np.arctan2(kin["vel"][:, 1], kin["vel"][:, 0])), t[inside] * 1e-6)
        bias_motion["gyro_rad_s"] = (gyro[going].mean(axis=0) - [0.0, 0.0, float(np.mean(rate_z[going]))]).tolist()
    # against a truth, the residual is the IMU's error in motion: its Allan deviation
    in_motion = _allan_in_motion(parts, rate) if lag is not None else None
    spectra = {name: _spectrum(hp, rate, n_a if name == "accel" else n_g, name) for name, hp in parts.items()}
    return {"moving_s": round(float(going.sum()) / rate, 1), "accel_rms_per_axis_m_s2": acc_axis,
            "gyro_rms_per_axis_rad_s": gyro_axis, "against": "truth" if lag is not None else "1 s mean",
            "imu_lag_s": lag, "truth_rate_hz": (1e6 / float(np.median(np.diff(rec.attitude_t_us)))
                                                if rec.attitude_t_us is not None else None),
            "allan_in_motion": in_motion, "bias_in_motion": bias_motion, "spectra": spectra}


def _allan_in_motion(parts: dict, rate: float) -> dict:
    """Each sensor's residual against a truth in motion (``parts``: name -> (N, 3)): its Allan
    deviation per axis and its mean (the bias in motion)."""
    in_motion = {"bias": {}}
    for name, x in parts.items():
        axes = [allan(x[:, k] - x[:, k].mean(), rate) for k in range(3)]
        in_motion[name] = {key: [ax[key] for ax in axes] for key in ALLAN_TERMS}
        in_motion["bias"][name] = x.mean(axis=0).tolist()
    return in_motion


def _spectrum(hp: np.ndarray, rate: float, white: np.ndarray, sensor: str) -> dict:
    """The vibration of one sensor's residual in motion ((N, 3), at ``rate``): its strongest line
    above LINE_MIN_HZ (frequency, amplitude per axis) and the floor left beyond the line and the
    white noise at rest (``white``, per axis), the RMS and a thinned PSD."""
    from scipy.signal import welch

    hp = hp - hp.mean(axis=0)
    nper = min(len(hp), int(8 * rate))
    freqs, psd = welch(hp, fs=rate, nperseg=nper, axis=0)
    band = freqs >= LINE_MIN_HZ
    tot = psd[band].sum(axis=1)
    j = int(np.argmax(tot)) if band.any() else 0
    df = freqs[1] - freqs[0] if len(freqs) > 1 else 1.0
    peak_hz = float(freqs[band][j]) if band.any() else math.nan
    near = band & (np.abs(freqs - peak_hz) <= 1.5 * df)
    # a sine of amplitude A carries A^2 / 2 of the one-sided PSD's integral
    amp = np.sqrt(2.0 * psd[near].sum(axis=0) * df)
    floor = np.sqrt(np.maximum(hp.var(axis=0) - 0.5 * amp ** 2 - white ** 2, 0.0))
    band_hz = _floor_band_hz(freqs[band & ~near], tot[~near[band]] if band.any() else tot, rate, sensor)
    return {"peak_hz": peak_hz, "peak_amplitude": amp.tolist(), "floor": floor.tolist(), "band_hz": band_hz,
            "white_bound": _white_bound(freqs, psd, band_hz),
            "rms": hp.std(axis=0).tolist(),
            "psd_hz": freqs[::max(1, len(freqs) // 64)].tolist(),
            "psd": psd[::max(1, len(freqs) // 64)].tolist()}


def _white_bound(freqs: np.ndarray, psd: np.ndarray, band_hz: float) -> float:
    """The most white noise (per root hertz) a residual in motion can hold: the least axis's median
    one-sided PSD ``G`` above twice the floor's band (or the top half of the spectrum, if lower: a
    white floor is its own bound), as ``sqrt(G / 2)`` (white noise of density N has ``G = 2 N^2``).
    The vibration adds to it, so it bounds the sensor's white noise from above."""
    half = 0.5 * freqs[-1]
    top = freqs >= (min(2.0 * band_hz, half) if math.isfinite(band_hz) else half)
    if top.sum() < 4:
        return math.nan
    return math.sqrt(0.5 * float(np.min(np.median(psd[top], axis=0))))


FLOOR_BAND = {"accel": (4, 2), "gyro": (3, 1)}  # the emitter's floor motion: stages, difference (sitl.realistic)


def _floor_band_hz(freqs: np.ndarray, psd: np.ndarray, rate: float, sensor: str) -> float:
    """The band (sitl.noise.BandStream's corner) whose spectrum has the floor's median frequency:
    the frequency below which half the floor's power (``psd`` at ``freqs``, the line left out) lies."""
    from sitl.noise import band_psd

    stages, order = FLOOR_BAND[sensor]

    if len(freqs) < 4 or not np.any(psd > 0):
        return math.nan

    def median_hz(p):
        c = np.cumsum(p)
        return float(freqs[int(np.searchsorted(c, 0.5 * c[-1]))])

    target = median_hz(psd)
    grid = np.geomspace(0.2, 0.5 * rate, 200)
    got = np.array([median_hz(band_psd(freqs, rate, hz, stages, order)) for hz in grid])
    return float(grid[int(np.argmin(np.abs(got - target)))])


IMU_LAG_S = 0.1


def reference_arrays(track: Track, att_t_us=None, quat_nb=None, noise_m: float = 0.01,
                     vel_n=None) -> dict[str, np.ndarray]:
    """A reference track (and the simulator's attitude and velocity, interpolated to its epochs) as
    the arrays a recorded trajectory holds (:func:`sitl.recorded.read_reference`)."""
    from ..rotation import quat_to_euler

    out = {"t_s": (track.time_us - track.time_us[0]) * 1e-6, "lat_deg": np.degrees(track.pos[:, 0]),
           "lon_deg": np.degrees(track.pos[:, 1]), "alt_m": track.pos[:, 2].copy(), "noise_m": np.float64(noise_m)}
    if quat_nb is not None:
        e = np.array([quat_to_euler(np.asarray(q)) for q in quat_nb])
        e[:, 2] = np.unwrap(e[:, 2])
        for k, key in enumerate(("roll_deg", "pitch_deg", "yaw_deg")):
            out[key] = np.degrees(np.interp(track.time_us, att_t_us, e[:, k]))
    if vel_n is not None:
        for k, key in enumerate(("vn_m_s", "ve_m_s", "vd_m_s")):
            out[key] = np.interp(track.time_us, att_t_us, vel_n[:, k])
    return out


def _truth_imu(rec: Recording, t_us: np.ndarray, noise_m: float) -> tuple[float, dict]:
    """(lag s, what an ideal IMU on the reference's motion reads at ``t_us``): the lag, within
    0.1 s, that fits the recording's gyro best (an IMU stamped late by it reads the motion then)."""
    from sitl.recorded import truth_of

    ref = reference_arrays(rec.reference, rec.attitude_t_us, rec.quat_nb, noise_m, rec.vel_n)
    t0 = int(rec.reference.time_us[0])
    lo, hi = rec.reference.time_us[0] + 200_000, rec.reference.time_us[-1] - 200_000
    m = (t_us >= lo) & (t_us <= hi)
    best = None
    gyro = rec.gyro[np.searchsorted(rec.imu_t_us, t_us[m])]
    for shift in np.arange(-IMU_LAG_S, IMU_LAG_S + 1e-9, 0.005):
        err = float(np.mean((gyro - truth_of(ref, t_us[m] - int(round(shift * 1e6)), t0).gyro_b) ** 2))
        if best is None or err < best[1]:
            best = (float(shift), err)
    for shift in best[0] + np.arange(-0.004, 0.0041, LAG_FINE_S):  # to the GNSS lag's resolution
        err = float(np.mean((gyro - truth_of(ref, t_us[m] - int(round(shift * 1e6)), t0).gyro_b) ** 2))
        if err < best[1]:
            best = (float(shift), err)
    lag = best[0]
    tq = np.clip(t_us - int(round(lag * 1e6)), rec.reference.time_us[0], rec.reference.time_us[-1])
    tr = truth_of(ref, tq, t0)
    return round(lag, 3), {"gyro": tr.gyro_b, "accel": tr.accel_b}


# -- GNSS -----------------------------------------------------------------------------------

def _acf_fit(e: np.ndarray, dt: float) -> dict:
    """Bias, white sigma and a Gauss-Markov (sigma, tau) of an error series ``e`` (n,) sampled
    every ``dt``: the autocorrelation at lags k >= 1 is ``A exp(-k dt / tau)``; tau from a log-linear
    fit while it is above 0.3 of the variance, A from lags 1 and 2; white^2 = variance - A. Besides
    (:func:`_increment_fit`), the same parts from the error's increments: ``white_inc``, ``gm_inc``, ``tau_inc_s``."""
    bias = float(np.mean(e))
    x = e - bias
    var = float(np.var(x))
    n = len(x)
    inc = _increment_fit(x, var, dt)
    if n < 10 or var <= 0:
        return {"bias": bias, "sigma": math.sqrt(max(var, 0.0)), "white": math.sqrt(max(var, 0.0)),
                "gm": 0.0, "tau_s": math.nan, **inc}
    lags = np.arange(1, min(n // 4, int(60.0 / dt) + 1))
    acf = np.array([np.mean(x[:-k] * x[k:]) for k in lags])
    pos = acf > 0.3 * var  # the well-measured part of the decay
    run = int(np.argmin(pos)) if not pos.all() else len(pos)  # the first run of positive lags
    if run < 2:
        return {"bias": bias, "sigma": math.sqrt(var), "white": math.sqrt(var), "gm": 0.0, "tau_s": math.nan, **inc}
    slope, _ = np.polyfit(lags[:run] * dt, np.log(acf[:run]), 1)
    a = min(acf[0] ** 2 / acf[1], var)  # the decay's value at lag 0, from lags 1 and 2 (exact for one exponential)
    tau = -1.0 / slope if slope < 0 else math.inf
    return {"bias": bias, "sigma": math.sqrt(var), "white": math.sqrt(max(var - a, 0.0)), "gm": math.sqrt(a),
            "tau_s": float(tau), **inc}


def _increment_fit(x: np.ndarray, var: float, dt: float) -> dict:
    """White sigma and first-order Gauss-Markov (sigma, tau) of ``x`` (its mean taken off, variance
    ``var``, sampled every ``dt``) from its increments over the first
    :data:`INCREMENT_LAGS` lags: ``E[(x[i+k] - x[i])^2] = 2 w^2 + 2 A (1 - exp(-k dt / tau))``, near
    ``2 w^2 + 2 A k dt / tau`` while ``k dt`` is short against tau: a line in ``k`` whose intercept is
    ``2 w^2`` and whose slope gives ``tau = 2 A dt / slope``, ``A = var - w^2``. The increments are what
    the steps from fix to fix carry, and the record's mean does not bias them: over a record not much
    longer than tau, A and tau are both short, their ratio (the steps' diffusion ``2 A / tau``) is kept,
    where the autocorrelation's tau is shortened more (the comma2k19 minute: 5-10 s from its
    autocorrelation, 12-109 s from its increments; a Gauss-Markov of the former steps 1.5-3x further
    every 0.1 s than the car's fixes do)."""
    none = {"white_inc": math.sqrt(max(var, 0.0)), "gm_inc": 0.0, "tau_inc_s": math.nan}
    k = np.arange(1, min(INCREMENT_LAGS, len(x) // 4) + 1)
    if len(k) < 2 or var <= 0:
        return none
    sf = np.array([np.mean((x[j:] - x[:-j]) ** 2) for j in k])
    slope, icpt = np.polyfit(k, sf, 1)
    w2 = min(max(0.5 * icpt, 0.0), var)
    if slope <= 0 or var - w2 <= 0:
        return none
    return {"white_inc": math.sqrt(w2), "gm_inc": math.sqrt(var - w2), "tau_inc_s": float(2.0 * (var - w2) * dt / slope)}


def _best_lag(t: np.ndarray, pos: np.ndarray, reference: Track) -> tuple[float, float] | None:
    """(shift s, horizontal RMS) of the fixes (times ``t``, positions ``pos``) that fits the reference best."""
    best = None
    # a grid of LAG_STEP_S, then LAG_FINE_S about its best: at 10 m/s a lag 4 ms off is 4 cm of error
    # (the SITL copters' fixes fit their truth to 2.1 cm at 200 ms, to 0.8-1.0 cm at 204 ms)
    coarse = np.arange(-LAG_RANGE_S, LAG_RANGE_S + 1e-9, LAG_STEP_S)
    for grid in (coarse, None):
        if grid is None:
            if best is None:
                break
            grid = best[0] + np.arange(-LAG_STEP_S, LAG_STEP_S + 1e-9, LAG_FINE_S)
        for shift in grid:
            tt, e = error_series(Track(t + int(round(shift * 1e6)), pos), reference)
            if len(tt) < 0.5 * len(t):
                continue
            rms = float(np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2)))
            if best is None or rms < best[1]:
                best = (float(shift), rms)
    return best


def gnss_error(rec: Recording, noise_m: float) -> dict:
    """The receiver's error against the reference (see the module docstring)."""
    fixes = [f for f in rec.gnss if f.fix_type >= 3]
    if len(fixes) < 10:
        return {"epochs": len(fixes)}
    t = np.array([f.time_us for f in fixes], np.int64)
    keep = np.concatenate([[True], np.diff(t) > 0])
    fixes = [f for f, k in zip(fixes, keep) if k]
    t = t[keep]
    pos = np.array([(f.lat_rad, f.lon_rad, f.alt_m) for f in fixes])
    dt = np.diff(t) * 1e-6
    best = _best_lag(t, pos, rec.reference)
    if best is None:
        return {"epochs": len(fixes), "paired": 0}
    lag = -best[0]  # a fix moved back in time by the lag fits: it was late by it
    tt, e = error_series(Track(t - int(round(lag * 1e6)), pos), rec.reference)
    tt0, e0 = error_series(Track(t, pos), rec.reference)
    period = float(np.median(dt))
    axes = {ax: _acf_fit(e[:, k], period) for k, ax in enumerate(("n", "e", "d"))}
    by_type = {}
    types = np.array([f.fix_type for f in fixes])
    tfix = t - int(round(lag * 1e6))
    for ft in np.unique(types):
        m = np.isin(tt, tfix[types == ft])
        told = [f.h_acc_m for f, ty in zip(fixes, types) if ty == ft and f.h_acc_m]
        by_type[int(ft)] = {"epochs": int((types == ft).sum()), "paired": int(m.sum()),
                            "h_rms_m": float(np.sqrt(np.mean(e[m, 0] ** 2 + e[m, 1] ** 2))) if m.any() else None,
                            "h_acc_median_m": float(np.median(told)) if told else None}
    h_acc = np.array([f.h_acc_m for f in fixes if f.h_acc_m], float)
    v_acc = np.array([f.v_acc_m for f in fixes if f.v_acc_m], float)
    s_acc = np.array([f.vel_acc_m_s for f in fixes if f.vel_acc_m_s], float)
    sig_h = math.sqrt(0.5 * float(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2)))  # per horizontal axis
    vel_err = _velocity_error(rec, fixes, lag, noise_m)
    course = [math.atan2(f.vel_ne[1], f.vel_ne[0]) for f in fixes if f.vel_ne is not None and math.hypot(*f.vel_ne) > 2.0]
    heading = math.atan2(np.mean(np.sin(course)), np.mean(np.cos(course))) if course else None
    return {"epochs": len(fixes), "paired": len(tt), "period_s": period * 1.0, "mean_course_rad": heading,
            "period_jitter_ms": float(np.std(dt[(dt > 0.5 * period) & (dt < 1.5 * period)]) * 1e3),
            "rate_hz": 1.0 / period, "lag_s": round(lag, 3),
            "h_rms_m": best[1], "h_rms_at_zero_lag_m": float(np.sqrt(np.mean(e0[:, 0] ** 2 + e0[:, 1] ** 2))),
            "v_rms_m": float(np.sqrt(np.mean(e[:, 2] ** 2))), "axes": axes, "by_fix_type": by_type,
            "h_sigma_per_axis_m": sig_h,
            "h_acc_median_m": float(np.median(h_acc)) if len(h_acc) else None,
            "v_acc_median_m": float(np.median(v_acc)) if len(v_acc) else None,
            "vel_acc_median_m_s": float(np.median(s_acc)) if len(s_acc) else None,
            "h_acc_over_error": float(np.median(h_acc) / sig_h) if len(h_acc) and sig_h > 0 else None,
            "fix_types": {int(k): int(v) for k, v in zip(*np.unique(types, return_counts=True))},
            "velocity": vel_err}


def _rms(d: np.ndarray) -> float:
    return float(np.sqrt(np.mean(d ** 2))) if len(d) else math.nan


def _velocity_error(rec: Recording, fixes: list, lag: float, noise_m: float) -> dict | None:
    """The fixes' horizontal velocity (moved back by ``lag``) against the reference's (the
    simulator's own where the log has it): RMS per axis and mean; None with 10 or fewer."""
    vel = [(f.time_us - int(round(lag * 1e6)), *f.vel_ne) for f in fixes if f.vel_ne is not None]
    if len(vel) <= 10:
        return None
    v = np.array(vel)
    inside = (v[:, 0] >= rec.reference.time_us[0]) & (v[:, 0] <= rec.reference.time_us[-1])
    tv = v[inside, 0].astype(np.int64)
    if rec.vel_n is not None:  # the simulator's own velocity
        ref_v = np.stack([np.interp(tv, rec.attitude_t_us, rec.vel_n[:, k]) for k in range(2)], axis=1)
    else:
        ref_v = reference_kinematics(rec.reference, tv, noise_m)["vel"][:, :2]
    dv = v[inside, 1:3] - ref_v
    # at rest the reference's own velocity is steadiest: in motion a 10 Hz truth's interpolation, or
    # a spline's smoothing of a gait, is in the difference too (the SITL copters: 0.028 m/s in motion,
    # 0.010 at rest), while a receiver's Doppler noise does not grow with the motion
    rest = np.linalg.norm(ref_v, axis=1) < REST_SPEED_M_S
    return {"h_rms_per_axis_m_s": _rms(dv), "at_rest_h_rms_per_axis_m_s": _rms(dv[rest]) if rest.sum() >= MIN_REST_FIXES
            else None, "rest_fixes": int(rest.sum()), "bias_ne_m_s": dv.mean(axis=0).tolist() if len(dv) else None}


REFERENCE_NOISE_M = {"SIM truth": 0.002, "global_pose": 0.05, "RTK-fixed epochs": 0.02}


def calibrate(rec: Recording) -> dict:
    """Every measurement of the recording (see the module docstring), as one mapping."""
    noise_m = next((v for k, v in REFERENCE_NOISE_M.items() if rec.reference_name.startswith(k)), 0.05)
    imu = imu_noise(rec, noise_m)
    return {"dataset": rec.name, "vehicle": rec.vehicle, "reference": rec.reference_name, "sensor": rec.sensor,
            "told_latency": rec.told_latency,
            "duration_s": round((rec.imu_t_us[-1] - rec.imu_t_us[0]) * 1e-6, 1), "imu": imu,
            "vibration": vibration(rec, imu, noise_m), "gnss": gnss_error(rec, noise_m), "notes": rec.notes}


# -- the recordings of the shared data ------------------------------------------------------

HARDWARE_LOG = ("px4-cube-orange", "px4-sitl/sample_log_small.ulg")  # a real multirotor, no truth


def recordings_of(ds, truth=None, told_latency: float | None = None) -> list[Recording]:
    """One :class:`Recording` per IMU instance of a :class:`navsvc.bench.real.Dataset`
    (``truth``: the log's TruthSamples, for the reference's attitude)."""
    att_t, quat, vel = truth_arrays(truth)
    out = []
    for sensor in sorted({s.sensor_id for s in ds.imu}):
        rows = [s for s in ds.imu if s.sensor_id == sensor]
        t = np.array([s.time_us for s in rows], np.int64)
        keep = np.concatenate([[True], np.diff(t) > 0])
        gyro = np.array([s.gyro_b for s in rows], float)[keep]
        accel = np.array([s.accel_b for s in rows], float)[keep]
        out.append(Recording(ds.name, ds.vehicle, t[keep], gyro, accel, ds.gnss, ds.reference, ds.reference_name,
                             att_t, quat, vel, sensor, told_latency, list(ds.notes)))
    return out


def truth_arrays(truth) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
    """(time_us, quat_nb, vel_n) of a log's TruthSamples, times strictly increasing; Nones without."""
    if not truth:
        return None, None, None
    t = np.array([s.time_us for s in truth], np.int64)
    keep = np.concatenate([[True], np.diff(t) > 0])
    return (t[keep], np.array([s.quat_nb for s in truth], float)[keep],
            np.array([s.vel_n for s in truth], float)[keep])


def hardware_recording(path) -> Recording | None:
    """The PX4 hardware log's IMU (``sensor_combined``) and GPS, read with pyulog: navsvc's ULog
    importer stops on this log's ``vehicle_local_position``, none of whose rows is valid. Its
    GPS is its only position (no reference): its IMU noise is measured, nothing against a track."""
    from pyulog import ULog

    u = ULog(str(path), ["sensor_combined", "vehicle_gps_position"])
    d = {x.name: x.data for x in u.data_list}
    sc, gp = d.get("sensor_combined"), d.get("vehicle_gps_position")
    if sc is None or gp is None:
        return None
    t = sc["timestamp"].astype(np.int64)
    gyro = np.stack([sc[f"gyro_rad[{i}]"] for i in range(3)], axis=1).astype(float)
    accel = np.stack([sc[f"accelerometer_m_s2[{i}]"] for i in range(3)], axis=1).astype(float)
    gt = gp["timestamp"].astype(np.int64)
    keep = np.concatenate([[True], np.diff(gt) > 0])
    pos = np.stack([np.radians(gp["lat"] * 1e-7), np.radians(gp["lon"] * 1e-7), gp["alt"] * 1e-3], axis=1)[keep]
    return Recording(HARDWARE_LOG[0], "copter", t, gyro, accel, [], Track(gt[keep], pos), "its GPS (no reference)",
                     scored=False, notes=["CubePilot Cube Orange on the bench: armed, outputs at 1000 us, no flight"])


def load_recordings(data, names: list[str] | None = None) -> tuple[list[Recording], list[str]]:
    """The shared data's recordings through bench real's readers, plus the PX4 hardware log
    (reference: its own EKF2, good for vibration, not for GNSS error); and what was not read."""
    from ..bench.real import Entry, registry
    from ..errors import NavsvcError

    entries = [e for e in registry() if e.name != "ardupilot-00000003"]  # 11 s on the ground: nothing to measure
    entries.append(Entry(HARDWARE_LOG[0], HARDWARE_LOG[1], hardware_recording))
    if names:
        entries = [e for e in entries if e.name in names]
    recs, not_read = [], []
    for e in entries:
        p = data / e.path
        if e.load is None or not p.exists():
            not_read.append(f"{e.name}: {e.why_not or 'not in ' + str(data)}")
            continue
        if e.name == HARDWARE_LOG[0]:
            rec = hardware_recording(p)
            if rec is None:
                not_read.append(f"{e.name}: no sensor_combined")
            else:
                recs.append(rec)
            continue
        try:
            ds, truth = load_with_truth(e, p)
        except NavsvcError as exc:
            not_read.append(f"{e.name}: {exc}")
            continue
        recs.extend(recordings_of(ds, truth, told_latency=ds.settings.get("filter.gps.latency_s")))
    return recs, not_read


def load_with_truth(entry, path):
    """(Dataset, its simulator's TruthSamples or None) of a bench real registry entry: the truth's
    attitude, which the Dataset's reference track does not keep, from the DataFlash reader."""
    ds = entry.load(path)
    truth = None
    if path.suffix.upper() == ".BIN":
        from ..io.dataflash import open_dataflash
        from ..types import TruthSample
        truth = [s for s in open_dataflash(path).samples() if isinstance(s, TruthSample)]
    return ds, truth


# -- the emitter profile --------------------------------------------------------------------

SCENARIO_VEHICLE = {"copter": "multirotor", "car": "car", "pedestrian": "pedestrian"}
BASE = {"multirotor": ("multirotor", None), "car": ("drive", None),
        # no walk among the built-in motion programs: the drive's, slowed to a walk
        "pedestrian": (None, {"kind": "drive", "speed_m_s": 1.4, "accel_m_s2": 0.7, "turn_radius_m": 3.0})}
G0 = 9.80665


def _mean(values) -> float:
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    return float(np.mean(v)) if v else math.nan


def profile(results: list[dict], name: str) -> tuple[dict, list[str]]:
    """The emitter scenario (a mapping as a scenario file holds it) of the calibrated sensors of
    ``results`` (one vehicle; several recordings are averaged), and a line of provenance per
    field: measured (from which datasets) or not measured (left at the preset, or off)."""
    vehicle = SCENARIO_VEHICLE[results[0]["vehicle"]]
    made = _Profile(results)
    made.imu_timing()
    truth_ref = made.imu_noise()
    made.imu_vibration(truth_ref)
    made.gnss_errors()
    base, traj = BASE[vehicle]
    out = {"name": name, "vehicle": vehicle,
           "description": f"{vehicle} sensors calibrated by navsvc calibrate against {made.src}"}
    if base:
        out["extends"] = base
    if traj:
        out["trajectory"] = traj
    out["imu"], out["gnss"] = made.imu, made.gnss
    return out, made.why


class _Profile:
    """A profile's two tables being filled, field by field, each with its provenance line."""

    def __init__(self, results: list[dict]):
        self.results = results
        self.src = ", ".join(sorted({r["dataset"] for r in results}))
        self.imu, self.gnss, self.why = {"profile": "consumer-model-matched"}, {"profile": "standard"}, []

    def put(self, table: str, key: str, value, how: str) -> None:
        """``table.key = value`` (rounded), and why; nothing where the value was not measured."""
        if value is None or (isinstance(value, float) and not math.isfinite(value)):
            return
        getattr(self, table)[key] = round(value, 6) if isinstance(value, float) and key != "rate_hz" else value
        self.why.append(f"{table}.{key}: {how}")

    def imu_timing(self):
        """The IMU's rate, jitter, repeats, drops and resolution."""
        put = self.put
        tim = [r["imu"]["timing"] for r in self.results]
        period = float(np.median([t["period_us"] for t in tim]))
        put("imu", "rate_hz", 1e6 / round(period), f"median IMU period {round(period)} us ({self.src})")
        # the emitter's jitter is each stamp's error, N(0, sigma): a period, the difference of two
        # stamps, scatters by sqrt(2) sigma (emitted at 114 us: 163 us measured back)
        put("imu", "time_jitter_us", _mean(t["jitter_us"] for t in tim) / math.sqrt(2.0),
            "std of the IMU period over sqrt 2 (a period is two stamps' errors)")
        put("imu", "repeat_pct", 100 * _mean(t["repeat_frac"] for t in tim), "rows equal to the one before")
        put("imu", "drop_pct", 100 * _mean(t["gap_frac"] for t in tim), "missing periods")
        if all(math.isfinite(t["gyro_lsb_rad_s"]) for t in tim):
            put("imu", "gyro_lsb_deg_s", math.degrees(_mean(t["gyro_lsb_rad_s"] for t in tim)), "smallest gyro step")
        if all(math.isfinite(t["accel_lsb_m_s2"]) for t in tim):
            put("imu", "accel_lsb_mg", 1e3 * _mean(t["accel_lsb_m_s2"] for t in tim) / G0, "smallest accel step")

    def imu_noise(self):
        """The IMU's white noise, bias instability and bias, from the Allan deviation (in motion
        against a truth, or at rest); whether a truth was the reference."""
        put, why = self.put, self.why
        moving = [r["vibration"].get("allan_in_motion") for r in self.results]
        truth_ref = all(moving)
        # a truth slower than the IMU leaves its interpolation in the residual (the SITL copters' 10 Hz
        # SIM against their 25 Hz IMU: VRW 1.39 m/s/rt h in flight, 0.01-0.02 on the ground): at rest then
        slow = [r for r in self.results if (r["vibration"].get("truth_rate_hz") or 0.0)
                < 0.99 * r["imu"]["timing"]["rate_hz"]]
        in_motion = truth_ref
        if truth_ref and slow and all(r["imu"]["allan"] for r in self.results):
            in_motion = False
            why.append(f"imu noise at rest, not in motion against the truth: its rate is below the IMU's "
                       f"({', '.join(sorted({r['dataset'] for r in slow}))})")
        if in_motion:  # the IMU against a simulator's truth in motion: its errors where the vehicle flies
            al = [dict(m, gyro_bias_rad_s=m["bias"]["gyro"], accel_norm_minus_g_m_s2=float(np.linalg.norm(
                m["bias"]["accel"]))) for m in moving]
            at = f"Allan deviation in motion of the IMU less the truth ({self.src})"
        else:
            al = [r["imu"]["allan"] for r in self.results if r["imu"]["allan"]]
            at = f"Allan deviation at rest ({', '.join(sorted({r['dataset'] for r in self.results if r['imu']['allan']}))})"
        if al:
            put("imu", "gyro_arw_deg_sqrt_h", math.degrees(_mean(x for a in al for x in a["gyro"]["white"])) * 60.0, at)
            put("imu", "accel_vrw_m_s_sqrt_h", _mean(x for a in al for x in a["accel"]["white"]) * 60.0, at)
            gm = "the Gauss-Markov term fitted to that Allan deviation (sigma, tau), as the emitter draws it"
            put("imu", "gyro_bias_instability_deg_h",
                math.degrees(_mean(x for a in al for x in a["gyro"]["gm_sigma"])) * 3600.0, gm)
            put("imu", "gyro_bias_tau_s", max(_mean(x for a in al for x in a["gyro"]["gm_tau_s"]), 1.0), "its tau")
            put("imu", "accel_bias_instability_mg", 1e3 * _mean(x for a in al for x in a["accel"]["gm_sigma"]) / G0, gm)
            put("imu", "accel_bias_tau_s", max(_mean(x for a in al for x in a["accel"]["gm_tau_s"]), 1.0), "its tau")
            put("imu", "gyro_bias_sigma_deg_s",
                math.degrees(math.sqrt(_mean(x * x for a in al for x in a["gyro_bias_rad_s"]))), "gyro mean (at rest, or less the truth)")
            put("imu", "accel_bias_sigma_mg", 1e3 * _mean(abs(a["accel_norm_minus_g_m_s2"]) for a in al) / G0,
                "specific-force norm at rest minus gravity (or the mean less the truth)")
        else:
            self._white_in_motion()
            why.append("imu bias instability: not measured (no stationary span), left at the preset")
            bm = [r["vibration"].get("bias_in_motion") or {} for r in self.results]
            if all("gyro_rad_s" in b for b in bm):
                put("imu", "gyro_bias_sigma_deg_s", math.degrees(math.sqrt(_mean(x * x for b in bm for x in b["gyro_rad_s"]))),
                    "gyro mean in motion less the course rate (level vehicle)")
            if all("accel_norm_m_s2" in b for b in bm):
                put("imu", "accel_bias_sigma_mg", 1e3 * _mean(abs(b["accel_norm_m_s2"]) for b in bm) / G0,
                    "specific-force norm in motion less the reference's")
        why.append("imu.gyro_scale_sigma_pct, accel_scale_sigma_pct: not measured, the preset's")
        return truth_ref

    def _white_in_motion(self):
        """The white noises where the IMU was never at rest: the preset's, or the in-motion spectrum's
        bound (:func:`_white_bound`) where that is lower. A real sensor has white noise at rest too; none
        would leave a quantised gyro reading one constant count there (comma2k19's 0.069 deg/s), whose
        rounding then passes for the bias where the vehicle stops."""
        from sitl.imu import ImuConfig

        preset = ImuConfig()
        for sensor, key, unit, scale in (("gyro", "gyro_arw_deg_sqrt_h", "deg/rt h", math.degrees(1.0) * 60.0),
                                         ("accel", "accel_vrw_m_s_sqrt_h", "m/s/rt h", 60.0)):
            bound = _mean(r["vibration"]["spectra"][sensor].get("white_bound") for r in self.results
                          if r["vibration"].get("spectra")) * scale
            have = getattr(preset, key)
            if math.isfinite(bound) and bound < have:
                self.put("imu", key, bound, f"not measured at rest (no stationary span): the in-motion spectrum's "
                         f"bound, below the preset's {have:g} {unit}")
            else:
                self.why.append(f"imu.{key}: not measured at rest (no stationary span): the preset's {have:g} {unit} "
                                f"(the in-motion spectrum bounds it by {bound:.3g})")

    def imu_vibration(self, truth_ref):
        """The vibration measured in motion (none against a truth: it is in the noise)."""
        put, why = self.put, self.why
        vib = [r["vibration"] for r in self.results if r["vibration"].get("spectra")]
        if truth_ref:
            why.append("imu.vibration: none: against the truth, what the IMU reads beyond the motion is in its "
                       "Allan deviation in motion (or, against a truth slower than the IMU, not told from the "
                       "truth's interpolation; the 1 s mean would take the flight's own motion for it)")
        elif vib:
            self.imu["vibration"] = "measured"
            vs = ", ".join(sorted({r["dataset"] for r in self.results if r["vibration"].get("spectra")}))
            for sensor, unit in (("accel", "m_s2"), ("gyro", "rad_s")):
                sp = [v["spectra"][sensor] for v in vib]
                put("imu", f"vibration_{sensor}_{unit}", tuple(round(_mean(s["floor"][k] for s in sp), 5) for k in range(3)),
                    f"in motion, the IMU less its 1 s mean less the white noise at rest, less the line ({vs})")
                put("imu", f"vibration_line_{sensor}_{unit}",
                    tuple(round(_mean(s["peak_amplitude"][k] for s in sp), 5) for k in range(3)),
                    "amplitude of the strongest spectral line above 0.5 Hz")
            put("imu", "vibration_line_hz", _mean(v["spectra"]["accel"]["peak_hz"] for v in vib), "its frequency")
            for sensor in ("accel", "gyro"):
                put("imu", f"vibration_floor_{sensor}_hz", _mean(v["spectra"][sensor].get("band_hz") for v in vib),
                    "the floor's band: the one whose median frequency is the floor spectrum's (the line left out)")

    def gnss_errors(self):
        """The receiver's rate, lag, white and slow errors, lever arm, velocity error, fix type
        and how its stated accuracy compares."""
        put = self.put
        gn = [r["gnss"] for r in self.results if r["gnss"].get("axes")]
        if gn:
            gs = ", ".join(sorted({r["dataset"] for r in self.results if r["gnss"].get("axes")}))
            put("gnss", "rate_hz", round(_mean(g["rate_hz"] for g in gn), 3), f"median fix period ({gs})")
            told = [r.get("told_latency") for r in self.results]
            if all(x is not None for x in told):
                # the filter fuses the fixes on the IMU's clock, which the reference need not share: the SITL
                # copters' fixes fit their SIM truth best 203 ms late, their IMU 5-6 ms late, yet only the
                # told 200 ms flies their trajectory as the real filter does (197 or 204 ms: 2-3x its RMS)
                put("gnss", "latency_s", _mean(told), f"what the vehicle's parameters tell (the delay that fits the "
                    f"reference best: {_mean(g['lag_s'] for g in gn):.3f} s)")
            else:
                put("gnss", "latency_untold_s", max(round(_mean(g["lag_s"] for g in gn), 3), 0.0),
                    "the delay that fits the reference best")
            ax = [g["axes"] for g in gn]
            zero_ref = all(g["h_rms_m"] == 0.0 for g in gn)
            if zero_ref:  # the fixes are the reference (the walk's RTK): only the receiver's own sigmas say more
                acc = [f["h_acc_median_m"] for g in gn for f in g["by_fix_type"].values() if f["h_acc_median_m"]]
                put("gnss", "pos_white_h_m", _mean(acc), "not measurable (the fixes are the reference): the receiver's "
                    "own median sigma over fix types, an estimate")
                put("gnss", "pos_gm_h_m", 0.0, "not measurable")
                vs = [g["v_acc_median_m"] for g in gn if g.get("v_acc_median_m")]
                put("gnss", "pos_white_v_m", _mean(vs), "the receiver's own median vertical sigma, an estimate")
                put("gnss", "pos_gm_v_m", 0.0, "not measurable")
            else:
                put("gnss", "pos_white_h_m", _mean(a[k]["white"] for a in ax for k in "ne"), "white part of the error")
                put("gnss", "pos_gm_h_m", _mean(a[k]["gm"] for a in ax for k in "ne"), "Gauss-Markov part of the error")
                put("gnss", "pos_gm_tau_s", max(_mean(a[k]["tau_s"] for a in ax for k in "ne"), 1.0), "its time constant")
                put("gnss", "pos_white_v_m", _mean(a["d"]["white"] for a in ax), "vertical white part")
                put("gnss", "pos_gm_v_m", _mean(a["d"]["gm"] for a in ax), "vertical Gauss-Markov part")
            bias = np.array([_mean(a[k]["bias"] for a in ax) for k in "ned"])
            sig = np.array([_mean(a[k]["sigma"] for a in ax) for k in "ned"])
            course = [g.get("mean_course_rad") for g in gn]
            if not zero_ref and all(c is not None for c in course) and len(gn) == 1 and np.any(np.abs(bias) > 3 * sig):
                # an offset steady over the run, of a vehicle going one way: where the antenna is, from
                # the reference's point (the car's pose is its camera's), in the body (FRD, level)
                c = course[0]
                lever = (bias[0] * math.cos(c) + bias[1] * math.sin(c), -bias[0] * math.sin(c) + bias[1] * math.cos(c),
                         bias[2])
                put("gnss", "lever_arm_b_m", tuple(round(float(x), 3) for x in lever),
                    "the error's mean, steady beyond 3 sigma: the antenna from the reference's point, not told the "
                    "filter (the vehicle went one way: a bias that turns with it is assumed)")
            self.gnss_velocity(gn, zero_ref)
            types = {}
            for g in gn:
                for k, v in g["fix_types"].items():
                    types[k] = types.get(k, 0) + v
            put("gnss", "fix_type", int(max(types, key=types.get)), "the commonest fix type")
            ratio = [g["h_acc_over_error"] for g in gn if g["h_acc_over_error"]]
            if all(g["h_acc_median_m"] is None for g in gn):
                put("gnss", "acc_report", 0.0, "the receiver reports no accuracy")
            elif ratio:
                put("gnss", "acc_report", _mean(ratio), "reported h_acc over the error's sigma")


    def gnss_velocity(self, gn: list[dict], zero_ref: bool):
        """The fixes' velocity noise: at rest against the reference, or the receiver's own where the
        fixes are the reference, else in motion."""
        put = self.put
        vel = [g["velocity"] or {} for g in gn]
        said = [g.get("vel_acc_median_m_s") for g in gn]
        if zero_ref and all(said):
            # the emitter reports what it draws: the real receiver's stated sigma is what the filter
            # is told (the walk's RTKLIB 0.05 m/s; 0.011 at rest against the spline of its own fixes)
            put("gnss", "vel_white_h_m_s", _mean(said), "the fixes are the reference: the receiver's own "
                "median velocity sigma, an estimate, as the position's")
        elif all(v.get("at_rest_h_rms_per_axis_m_s") is not None for v in vel):
            put("gnss", "vel_white_h_m_s", _mean(v["at_rest_h_rms_per_axis_m_s"] for v in vel),
                "velocity error against the reference's at rest (in motion the reference's own is in it)")
        else:
            put("gnss", "vel_white_h_m_s", _mean(v.get("h_rms_per_axis_m_s") for v in vel),
                "velocity error against the reference's in motion (too few fixes at rest)")


def profile_toml(mapping: dict, why: list[str]) -> str:
    """A scenario file of ``mapping`` with its provenance in comments."""
    from ..config import _toml_value

    lines = ["# written by navsvc calibrate: what each value is and where it was measured"]
    lines += [f"#   {w}" for w in why]
    for k in ("name", "description", "vehicle", "extends"):
        if k in mapping:
            lines.append(f"{k} = {_toml_value(mapping[k])}")
    for table in ("trajectory", "imu", "gnss"):
        if table in mapping:
            lines.append(f"\n[{table}]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in mapping[table].items()]
    return "\n".join(lines) + "\n"


# -- the command ----------------------------------------------------------------------------

HEADERS = ["dataset", "imu", "rate Hz", "jit us", "rep %", "rest s", "ARW deg/rt h", "VRW m/s/rt h", "gBI deg/h",
           "aBI mg", "vib a m/s2", "vib g rad/s", "line Hz", "gnss Hz", "lag ms", "h rms m", "white m", "GM m",
           "tau s", "acc/err"]


def table_row(c: dict) -> list:
    """One row of the printed table from a :func:`calibrate` result."""
    im, al, v, g = c["imu"], c["imu"]["allan"], c["vibration"], c["gnss"]
    t = im["timing"]
    axes = g.get("axes") or {}

    def hmean(key):
        vals = [axes[k][key] for k in "ne" if k in axes]
        return _mean(vals) if vals else None

    sp = v.get("spectra") or {}
    return [c["dataset"], c["sensor"], t["rate_hz"], t["jitter_us"], 100 * t["repeat_frac"],
            round(max(im["stationary_s"]), 1) if im["stationary_s"] else 0.0,
            math.degrees(_mean(al["gyro"]["white"])) * 60 if al else None,
            _mean(al["accel"]["white"]) * 60 if al else None,
            math.degrees(_mean(al["gyro"]["bias_instability"])) * 3600 if al else None,
            1e3 * _mean(al["accel"]["bias_instability"]) / G0 if al else None,
            _mean(sp["accel"]["floor"]) if sp else None, _mean(sp["gyro"]["floor"]) if sp else None,
            sp["accel"]["peak_hz"] if sp else None, g.get("rate_hz"),
            1e3 * g["lag_s"] if "lag_s" in g else None, g.get("h_rms_m"), hmean("white"), hmean("gm"),
            hmean("tau_s"), g.get("h_acc_over_error")]


def _select(recs: list[Recording], names: list[str]) -> list[Recording]:
    """The recordings named (a name, or the start of names: ``ardupilot`` is every ArduPilot log)."""
    if not names or names == ["all"]:
        return recs
    out = [r for r in recs if any(r.name == n or r.name.startswith(n) for n in names)]
    if not out:
        from ..errors import UsageError
        known = ", ".join(sorted({r.name for r in recs}))
        raise UsageError(f"calibrate: no dataset {', '.join(names)} (known: {known}; or a prefix, or all)")
    return out


def calibrate_command(args) -> int:
    """``navsvc calibrate [DATASET...] [--profile FILE.toml] [--json FILE]``."""
    from ..bench.table import print_table, write_json
    from ..bench.real import data_folder
    from ..errors import UsageError

    data = data_folder()
    if not data.is_dir():
        raise UsageError(f"calibrate: no data folder at {data} (set NAVSVC_DATA)")
    recs, not_read = load_recordings(data)
    recs = _select(recs, list(args.dataset or []))
    results = [calibrate(r) for r in recs]
    print_table(HEADERS, [[("-" if x is None else x) for x in table_row(c)] for c in results])
    for n in not_read:
        print(f"not read: {n}")
    out = {"data": str(data), "results": results, "not_read": not_read}
    if args.profile:
        first = [c for c in results if c["sensor"] == min(r["sensor"] for r in results)]  # the primary IMU
        vehicles = {c["vehicle"] for c in first}
        if len(vehicles) != 1:
            raise UsageError(f"calibrate --profile: one kind of vehicle at a time (these are {', '.join(vehicles)})")
        name = Path(args.profile).stem
        mapping, why = profile(first, name)
        Path(args.profile).write_text(profile_toml(mapping, why))
        out["profile"] = {"file": args.profile, "mapping": mapping, "provenance": why}
        print(f"wrote {args.profile}")
    write_json(args.json, out)
    return 0
