"""``navsvc report LOG -o DIR``: the figures and summary a navigation engineer expects.

``LOG`` is an MCAP of navsvc, or a flight log (``.BIN``, ``.ulg``, ``.tlog``)
that is replayed on the fly into ``DIR/replay.mcap`` first.

Figures (PNG), on the log's own time axis (seconds since the autopilot booted):
``trajectory`` (truth, GPS, solution and the autopilot's own estimates --
EKF3 ``XKF1``, EKF2 ``EKF2``, ... -- on a local NED map in metres),
``position_error``, ``velocity_error`` and ``attitude_error`` per axis
against time with the +-3-sigma envelope and GPS outages shaded (the
paper's Fig. 4), the autopilot's own error beside navsvc's where the log has
both truth and a reference; ``position_vs_reference`` and
``attitude_vs_reference`` (navsvc minus each autopilot estimate, with
navsvc's +-3 sigma), ``biases`` (estimated with their +-3-sigma band, and
true when the log has ``/truth/biases``), ``innovations`` (each component
with its +-3-sigma gate, and the test ratios against the gate of 1),
``mode`` (mode timeline and fix outcomes); ``smoothed`` where the log has
``/navsvc/smoothed`` (``replay --smooth``, or ``report --smooth`` of a flight log):
the smoothed, the real-time and the autopilot's position error side by side,
each with its own +-3-sigma band (against the truth, else against the first
autopilot estimate).
Summary: ``summary.md``, ``summary.json`` (duration, messages, time per
mode, fix outcomes, and against truth: RMS, CEP50/95, max, the error at the
end of each GPS outage; the side-by-side comparison with the references;
``summary.json`` also carries the service's own ``/navsvc/summary`` when the
log has one), and ``index.html``: the tables and every figure in one file
(the pictures inside it), to open or send.

Errors are taken where a solution has a position (aided or prediction mode),
with the truth paired to it by :func:`navsvc.truth.minus_truth` (interpolated
linearly, inside its span and not across its gaps), as the run summary and the
comparison do; RMS and CEP come from :mod:`navsvc.analysis.metrics`. The local
map's origin is the first truth sample (else the first solution, else the first
fix). A truncated log gives a report of what was recovered, and the summary
says so.
"""

from __future__ import annotations

import json
import math
import sys
from array import array
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import metrics
from ..earth import LocalFrame
from ..errors import InputError, LogError, NavsvcError
from ..truth import attitude_minus_truth, minus_truth
from ..io.mcapread import LogReader
from ..types import FixOutcome, NavMode

_POSITION_MODES = (int(NavMode.AIDED), int(NavMode.PREDICTION))
_RAD_S_TO_DEG_H = 180.0 / math.pi * 3600.0
_PLOT_POINTS = 20_000  # per line: more only slows matplotlib down (metrics use every epoch)
_TOPICS = ["/navsvc/solution", "/truth", "/gnss", "/navsvc/fix_report", "/navsvc/event", "/truth/biases",
           "/navsvc/summary", "/navsvc/filter", "/navsvc/smoothed"]
_REFERENCE_PREFIX = "/reference/"
# the autopilot's filter first: the one a reader compares with
_REFERENCE_ORDER = ("XKF1", "NKF1", "EKF2")
REPLAYED_SUFFIXES = (".bin", ".ulg", ".tlog")


# --------------------------------------------------------------------------- metrics

def rms(x: np.ndarray) -> float:
    """Root mean square of every element (NaN for no samples)."""
    x = np.asarray(x, dtype=float)
    return float(metrics.rms(x.ravel())) if x.size else math.nan


cep = metrics.cep


def outages(fix_times_us: np.ndarray, start_us: int, end_us: int, min_gap_s: float | None = None,
            ) -> list[tuple[int, int]]:
    """GPS outages: gaps between fixes longer than ``min_gap_s``.

    Without ``min_gap_s`` a gap counts when it is longer than 1.5 times the
    median fix interval (and 0.5 s). A log that starts or ends without fixes
    has an outage there too.
    """
    t = np.asarray(fix_times_us, dtype=np.int64)
    if t.size == 0:
        return [(start_us, end_us)] if end_us > start_us else []
    if min_gap_s is None:
        med = float(np.median(np.diff(t))) / 1e6 if t.size > 1 else 1.0
        min_gap_s = max(1.5 * med, 0.5)
    gap = int(min_gap_s * 1e6)
    out = []
    if t[0] - start_us > gap:
        out.append((start_us, int(t[0])))
    for a, b in zip(t[:-1], t[1:]):
        if b - a > gap:
            out.append((int(a), int(b)))
    if end_us - t[-1] > gap:
        out.append((int(t[-1]), end_us))
    return out


# --------------------------------------------------------------------------- data

class _Series:
    """The columns of one topic: flat float64 arrays (a 1-hour log stays small in memory)."""

    def __init__(self):
        self._cols: dict[str, array] = {}
        self._width: dict[str, int] = {}
        self._extra: dict[str, np.ndarray] = {}
        self._n = 0

    def add(self, **kw) -> None:
        for k, v in kw.items():
            col = self._cols.get(k)
            if col is None:
                col = self._cols[k] = array("d")
                self._width[k] = 1 if isinstance(v, (int, float)) else len(v)
            if self._width[k] == 1:
                col.append(v)
            else:
                col.extend(v)
        self._n += 1

    def set(self, name: str, values: np.ndarray) -> None:
        self._extra[name] = values

    def __len__(self) -> int:
        return self._n

    def a(self, name: str) -> np.ndarray:
        """Column ``name``: shape (n,) or (n, width)."""
        if name in self._extra:
            return self._extra[name]
        col = self._cols.get(name)
        if col is None:
            return np.empty(0)
        out = np.frombuffer(col, dtype=float)
        w = self._width[name]
        return out if w == 1 else out.reshape(-1, w)


def _nan(v):
    return math.nan if v is None else v


def _vec(v, n=3):
    return [math.nan] * n if v is None else [_nan(x) for x in v]


@dataclass
class LogData:
    """What the report needs from one log, in arrays (times in seconds)."""

    reader: LogReader
    sol: _Series
    truth: _Series
    gnss: _Series
    fixes: _Series
    biases: _Series
    events: list[tuple[float, str]]
    service_summary: dict | None  # the service's own end-of-run summary, when it wrote one
    origin: tuple[float, float, float] | None
    t0_us: int
    refs: dict  # source (XKF1, EKF2, POS, ...) -> _Series of the autopilot's solutions
    filt: _Series  # the filter's bias estimates with their 1-sigma (/navsvc/filter)
    smoothed: _Series = field(default_factory=_Series)  # /navsvc/smoothed (replay --smooth)


def load(path: str | Path) -> LogData:
    """Read the topics of a report from ``path`` (one pass)."""
    reader = LogReader(path)
    sol, truth, gnss, fixes, biases, filt = _Series(), _Series(), _Series(), _Series(), _Series(), _Series()
    smoothed = _Series()
    events = []
    service_summary = None
    ref_topics = sorted(t for t in reader.topics() if t.startswith(_REFERENCE_PREFIX) and t.count("/") == 2)
    refs: dict[str, _Series] = {}
    for topic, t, d in reader.messages(_TOPICS + ref_topics):
        if topic.startswith(_REFERENCE_PREFIX):
            refs.setdefault(topic[len(_REFERENCE_PREFIX):], _Series()).add(
                t=t, lat=_nan(d["lat_rad"]), lon=_nan(d["lon_rad"]), alt=_nan(d["alt_m"]), vel=_vec(d.get("vel_n")),
                q=_vec(d.get("quat_nb"), 4))
            continue
        if topic == "/navsvc/smoothed":
            smoothed.add(t=t, mode=d["mode"], lat=_nan(d["lat_rad"]), lon=_nan(d["lon_rad"]), alt=_nan(d["alt_m"]),
                         sp=_vec(d["pos_sigma_m"]))
        elif topic == "/navsvc/solution":
            sol.add(t=t, mode=d["mode"], lat=_nan(d["lat_rad"]), lon=_nan(d["lon_rad"]), alt=_nan(d["alt_m"]),
                    sp=_vec(d["pos_sigma_m"]), vel=_vec(d["vel_n"]), sv=_vec(d["vel_sigma_m_s"]),
                    q=_vec(d["quat_nb"], 4), sa=_vec(d["att_sigma_rad"]),
                    bg=_vec(d["gyro_bias_b"]), ba=_vec(d["accel_bias_b"]))
        elif topic == "/truth":
            truth.add(t=t, lat=d["lat_rad"], lon=d["lon_rad"], alt=d["alt_m"], vel=_vec(d["vel_n"]),
                      q=_vec(d["quat_nb"], 4))
        elif topic == "/gnss":
            gnss.add(t=t, lat=d["lat_rad"], lon=d["lon_rad"], alt=d["alt_m"], fix_type=d["fix_type"])
        elif topic == "/navsvc/fix_report":
            inno = list(d["innovation"]) + [math.nan] * (6 - len(d["innovation"]))
            var = list(d["innovation_var"]) + [math.nan] * (6 - len(d["innovation_var"]))
            fixes.add(t=t, outcome=d["outcome"], rp=_nan(d["test_ratio_pos"]), rv=_nan(d["test_ratio_vel"]),
                      r_scale=_nan(d["r_scale"]), inno=_vec(inno[:6], 6), var=_vec(var[:6], 6))
        elif topic == "/navsvc/event":
            events.append((t, d["text"] or d["kind"]))
        elif topic == "/truth/biases":
            biases.add(t=t, bg=_vec(d["gyro_bias_b"]), ba=_vec(d["accel_bias_b"]))
        elif topic == "/navsvc/summary":
            service_summary = d
        elif topic == "/navsvc/filter" and "p_diag" in d and "gyro_bias_b" in d:
            p = d["p_diag"]
            keys = [f"{k}_bias_{a}" for k in ("gyro", "accel") for a in "xyz"]
            if all(k in p for k in keys):
                sd = [math.sqrt(max(_nan(p[k]), 0.0)) for k in keys]
                filt.add(t=t, bg=_vec(d["gyro_bias_b"]), ba=_vec(d["accel_bias_b"]), sbg=sd[:3], sba=sd[3:])
    origin = _first_position(truth, sol, gnss)
    starts = [int(s.a("t")[0]) for s in (sol, truth, gnss, fixes) if len(s)]
    t0 = min(starts) if starts else (reader.start_time_us or 0)
    order = sorted(refs, key=lambda k: (_REFERENCE_ORDER.index(k) if k in _REFERENCE_ORDER else 99, k))
    refs = {k: refs[k] for k in order}
    data = LogData(reader, sol, truth, gnss, fixes, biases, [((t - t0) / 1e6, x) for t, x in events],
                   service_summary, origin, t0, refs, filt, smoothed)
    for s in (sol, truth, gnss, *refs.values()):
        _local(s, origin)
    return data


def _first_position(*series: _Series) -> tuple[float, float, float] | None:
    """The first finite (lat, lon, alt) of the first of ``series`` that has one: the local origin."""
    for s in series:
        lat, lon, alt = s.a("lat"), s.a("lon"), s.a("alt")
        ok = np.isfinite(lat) & np.isfinite(lon) & np.isfinite(alt)
        if ok.any():
            i = int(np.argmax(ok))
            return float(lat[i]), float(lon[i]), float(alt[i])
    return None


def _local(s: _Series, origin) -> None:
    ned = np.full((len(s), 3), math.nan)
    if len(s) and origin is not None:
        frame = LocalFrame(origin)
        for i, (la, lo, al) in enumerate(zip(s.a("lat"), s.a("lon"), s.a("alt"))):
            if math.isfinite(la):
                ned[i] = frame.ned(la, lo, al)
    s.set("ned", ned)


# --------------------------------------------------------------------------- analysis

def analyse(data: LogData) -> dict:
    """The summary numbers of a log (what ``summary.json`` holds)."""
    r = data.reader
    sol_t = data.sol.a("t")
    end_candidates = [int(s.a("t")[-1]) for s in (data.sol, data.truth, data.gnss, data.fixes) if len(s)]
    end_us = max(end_candidates) if end_candidates else data.t0_us
    counts = r.topics()
    out: dict = {
        "log": str(r.path),
        "complete": r.complete,
        "truncated": not r.complete,
        "damaged": bool(r.damaged or r.orphaned),
        "recovered": r.recovered,
        "metadata": r.metadata.get("navsvc", {}),
        "duration_s": _duration_s(r, data.t0_us, end_us),
        "start_s": data.t0_us / 1e6,
        "clock": clock_of(data.t0_us),
        "messages": sum(counts.values()),
        "messages_per_topic": counts,
        "service_summary": data.service_summary,
    }
    mode_time: dict[str, float] = {m.name: 0.0 for m in NavMode}
    if sol_t.size > 1:
        dt = np.diff(sol_t) / 1e6
        modes = data.sol.a("mode")[:-1].astype(int)
        for m in NavMode:
            mode_time[m.name] = float(dt[modes == int(m)].sum())
    out["mode_time_s"] = mode_time
    outcome = data.fixes.a("outcome").astype(int)
    out["fix_outcomes"] = {o.name: int((outcome == int(o)).sum()) for o in FixOutcome}
    out["fixes"] = int(outcome.size)
    out["rejections"] = out["fix_outcomes"]["REJECTED"]
    gaps = outages(data.gnss.a("t").astype(np.int64), data.t0_us, end_us)
    out["gps_outages"] = [{"start_s": (a - data.t0_us) / 1e6, "end_s": (b - data.t0_us) / 1e6,
                           "length_s": (b - a) / 1e6} for a, b in gaps]
    out["comparison"] = _comparison(data)
    err = errors(data)
    if err is None:
        out["vs_truth"] = None
        return out
    out["vs_truth"] = _vs_truth(data, err, gaps)
    return out


def _vs_truth(data: LogData, err: tuple, gaps) -> dict:
    """The solution against truth: RMS, CEP, maxima, the share inside 3 sigma, the attitude, and
    the error at each GPS outage's end."""
    t, pos_err, vel_err, _, _ = err
    horiz = np.hypot(pos_err[:, 0], pos_err[:, 1])
    outage_end = []
    for a, b in gaps:
        before = np.nonzero((t >= a) & (t < b))[0]
        if before.size:
            i = before[-1]
            outage_end.append({"end_s": (b - data.t0_us) / 1e6, "length_s": (b - a) / 1e6,
                               "horizontal_error_m": float(horiz[i]), "error_ned_m": pos_err[i].tolist()})
    return {
        "epochs": int(t.size),
        "rms_pos_ned_m": [rms(pos_err[:, k]) for k in range(3)],
        "rms_horizontal_m": rms(horiz),
        "rms_3d_m": rms(np.linalg.norm(pos_err, axis=1)),
        "rms_vel_ned_m_s": [rms(vel_err[:, k]) for k in range(3)],
        "cep50_m": cep(horiz, 0.50),
        "cep95_m": cep(horiz, 0.95),
        "max_horizontal_m": float(horiz.max()),
        "max_abs_pos_ned_m": np.abs(pos_err).max(axis=0).tolist(),
        "within_3sigma": _within_3sigma(data, err),
        "rms_attitude_deg": _rms_attitude_deg(data),
        "outage_end": outage_end,
    }


def _comparison(data: LogData) -> dict:
    """The side-by-side table: the replay's own when the log has it (what it printed), else
    navsvc, the references and the truth compared here, by the same function."""
    own = (data.service_summary or {}).get("comparison")
    if own:
        return own
    if not data.refs:
        return {}
    from .compare import side_by_side
    positioned = np.isin(data.sol.a("mode").astype(int), _POSITION_MODES) if len(data.sol) else None
    return side_by_side(_track(data.sol, positioned), {k: _track(v) for k, v in data.refs.items()},
                        _track(data.truth) if len(data.truth) > 1 else None)


def _duration_s(r: LogReader, t0_us: int, end_us: int) -> float:
    # every topic counts (the chunk headers know them all), not only the ones the report reads
    if r.start_time_us is not None:
        t0_us, end_us = min(t0_us, r.start_time_us), max(end_us, r.end_time_us)
    return (end_us - t0_us) / 1e6


def _rms_attitude_deg(data: LogData) -> list[float] | None:
    att = attitude_errors(data)
    if att is None:
        return None
    return [math.degrees(rms(att[1][:, k])) for k in range(3)]


def _within_3sigma(data: LogData, err) -> list[float]:
    _, pos_err, _, sigma, _ = err
    ok = np.abs(pos_err) <= 3.0 * sigma
    return [float(ok[:, k].mean()) for k in range(3)]


def _truth_span(data: LogData):
    """``(truth order, sorted truth times, solution times, positioned solutions inside the truth's
    span)``, or None without truth or solution."""
    if len(data.truth) < 2 or not len(data.sol):
        return None
    tt = data.truth.a("t")
    order = np.argsort(tt, kind="stable")
    tt = tt[order]
    st = data.sol.a("t")
    use = np.isin(data.sol.a("mode").astype(int), _POSITION_MODES) & (st >= tt[0]) & (st <= tt[-1])
    return order, tt, st, use


def attitude_errors(data: LogData):
    """Solution attitude minus truth as (roll, pitch, yaw) of ``q_true^-1 * q_sol``, rad.

    Returns ``(t_us, err, att_sigma)`` or None; truth quaternions are
    interpolated component-wise and renormalised (truth comes at a high rate).
    """
    span = _truth_span(data)
    if span is None:
        return None
    order, tt, st, use = span
    tq = data.truth.a("q")[order]
    if not use.any() or not np.isfinite(tq).all():
        return None
    t, err, keep = attitude_difference(st[use], data.sol.a("q")[use], tt, tq)
    return t, err, data.sol.a("sa")[use][keep]


def attitude_difference(t, q, t_ref, q_ref, max_gap_us: int = 1_000_000):
    """``q`` relative to ``q_ref`` as (roll, pitch, yaw) of ``q_ref^-1 * q``, rad, at the times ``t``,
    paired by :func:`navsvc.truth.attitude_minus_truth`.

    Returns ``(t kept, err (m, 3), index into t of the kept epochs)``.
    """
    e = attitude_minus_truth(np.asarray(t, dtype=np.int64), q, np.asarray(t_ref, dtype=np.int64), q_ref,
                             max_gap_us=max_gap_us)
    # ZYX Euler angles of the (small) error rotation
    w, x, y, z = e.quat_err.T
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    err = np.column_stack([roll, pitch, yaw])
    keep = np.isfinite(err).all(axis=1)
    return e.time_us[keep], err[keep], e.index[keep]


def _track(s: _Series, positioned: np.ndarray | None = None):
    """The geodetic track of a series (only ``positioned`` epochs if given)."""
    from .compare import Track
    t = s.a("t").astype(np.int64)
    pos = np.column_stack([s.a("lat"), s.a("lon"), s.a("alt")]) if len(s) else np.zeros((0, 3))
    ok = np.isfinite(pos).all(axis=1) if len(s) else np.zeros(0, bool)
    if positioned is not None:
        ok &= positioned
    t, pos = t[ok], pos[ok]
    keep = np.concatenate(([True], np.diff(t) > 0)) if len(t) else np.zeros(0, bool)
    return Track(t[keep], pos[keep])


def reference_errors(data: LogData) -> dict:
    """For each reference: navsvc minus it at navsvc's epochs ``(t_us, err_ned, navsvc 1-sigma)``,
    and, with truth, it minus the truth ``(t_us, err_ned)``, through :func:`navsvc.analysis.compare.error_series`."""
    from .compare import error_series
    out: dict = {}
    if not data.refs:
        return out
    positioned = np.isin(data.sol.a("mode").astype(int), _POSITION_MODES) if len(data.sol) else None
    sol = _track(data.sol, positioned)
    sol_t = data.sol.a("t").astype(np.int64)
    truth = _track(data.truth) if len(data.truth) > 1 else None
    for name, ref in data.refs.items():
        rt = _track(ref)
        if len(rt) < 2:
            continue
        entry = {}
        t, err = error_series(sol, rt)
        if len(t):
            idx = np.searchsorted(sol_t, t)
            entry["vs_navsvc"] = (t, err, data.sol.a("sp")[idx])
        if truth is not None:
            t2, err2 = error_series(rt, truth)
            if len(t2):
                entry["vs_truth"] = (t2, err2)
        if entry:
            out[name] = entry
    return out


def against(s: _Series, reference) -> tuple | None:
    """A solution series (positioned epochs) minus a reference :class:`~navsvc.analysis.compare.Track`
    at its own epochs, by :func:`navsvc.truth.minus_truth`: ``(t_us, pos_err, pos_sigma)``, or None."""
    if not len(s) or reference is None or len(reference) < 2:
        return None
    lla = np.column_stack([s.a("lat"), s.a("lon"), s.a("alt")])
    use = np.nonzero(np.isin(s.a("mode").astype(int), _POSITION_MODES) & np.isfinite(lla).all(axis=1))[0]
    e = minus_truth(s.a("t")[use].astype(np.int64), lla[use], reference.time_us, reference.pos)
    if not len(e):
        return None
    return e.time_us, e.pos_ned, s.a("sp")[use[e.index]]


def errors(data: LogData):
    """Solution minus truth at the solution times, by :func:`navsvc.truth.minus_truth`:
    ``(t_us, pos_err, vel_err, pos_sigma, vel_sigma)``.

    ``None`` when there is no truth or no positioned solution it can be paired with.
    """
    if len(data.truth) < 2 or not len(data.sol):
        return None
    lla = np.column_stack([data.sol.a("lat"), data.sol.a("lon"), data.sol.a("alt")])
    use = np.nonzero(np.isin(data.sol.a("mode").astype(int), _POSITION_MODES) & np.isfinite(lla).all(axis=1))[0]
    e = minus_truth(data.sol.a("t")[use].astype(np.int64), lla[use], data.truth.a("t").astype(np.int64),
                    np.column_stack([data.truth.a("lat"), data.truth.a("lon"), data.truth.a("alt")]),
                    vel_n=data.sol.a("vel")[use], truth_vel_n=data.truth.a("vel"))
    if not len(e):
        return None
    k = use[e.index]
    return e.time_us, e.pos_ned, e.vel_ned, data.sol.a("sp")[k], data.sol.a("sv")[k]


# --------------------------------------------------------------------------- figures

# a clock past this (2001-09-09 as UNIX time, 31.7 years since boot) is a UNIX time
UNIX_CLOCK_US = 1_000_000_000_000_000


def clock_of(t0_us: int) -> str:
    """What a log's time axis is, from its first time: PX4's SITL stamps its ULogs with the host's
    UNIX time, an autopilot's own logs count from its boot."""
    return "UNIX time, the log's own clock" if t0_us >= UNIX_CLOCK_US else "the autopilot's clock since boot"


def _figures(data: LogData, summary: dict, out: Path) -> list[str]:
    """Draw every figure the log has data for into ``out``; the PNG names written, in order."""
    import matplotlib
    matplotlib.use("Agg")
    figs = _Figures(data, summary, out)
    for draw in (figs.trajectory, figs.errors, figs.attitude_error, figs.position_vs_reference,
                 figs.attitude_vs_reference, figs.smoothed, figs.biases, figs.innovations, figs.mode):
        draw()
    return figs.written


class _Figures:
    """The report's figures of one log, one method each, on the log's own clock (seconds since
    the autopilot booted, so times match its other tools), GPS outages shaded."""

    def __init__(self, data: LogData, summary: dict, out: Path):
        import matplotlib.pyplot as plt
        self.plt, self.data, self.out = plt, data, out
        self.written: list[str] = []
        self.t0s = data.t0_us / 1e6
        self.gaps = [(g["start_s"] + self.t0s, g["end_s"] + self.t0s) for g in summary["gps_outages"]]
        self.xlabel = f"log time [s] ({clock_of(data.t0_us)})"
        self.ref_err = reference_errors(data)
        self.ref_colors = dict(zip(data.refs, ("tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive")))

    def save(self, fig, name):
        from matplotlib.ticker import MaxNLocator
        fig.tight_layout()
        for ax in fig.axes:  # the log's seconds as they are (a SITL clock can read ~1.7e9 s): no offset
            ax.ticklabel_format(axis="x", useOffset=False, style="plain")
            if ax.get_xscale() == "linear" and max(abs(x) for x in ax.get_xlim()) >= 1e4:
                width_in = ax.get_position().width * fig.get_figwidth()
                ax.xaxis.set_major_locator(MaxNLocator(nbins=max(2, int(width_in / 1.2))))
        fig.savefig(self.out / f"{name}.png", dpi=110)
        self.plt.close(fig)
        self.written.append(f"{name}.png")

    @staticmethod
    def secs(s):
        return s.a("t") / 1e6

    def shade(self, ax):
        for a, b in self.gaps:
            ax.axvspan(a, b, color="0.85", zorder=0, lw=0)

    @staticmethod
    def thin(n: int) -> slice:
        return slice(None, None, max(1, n // _PLOT_POINTS))

    def _three_axes(self, title: str, name: str, axes) -> None:
        """Legend, title and time label of a figure of three stacked axes, then saved."""
        axes[0].legend(loc="upper right", fontsize=8)
        axes[0].set_title(title)
        axes[-1].set_xlabel(self.xlabel)
        self.save(axes[0].figure, name)

    def _sigma_band(self, ax, t, sigma3, label="navsvc +-3 sigma"):
        ax.plot(t, sigma3, "--", color="tab:red", lw=0.8, label=label)
        ax.plot(t, -sigma3, "--", color="tab:red", lw=0.8)

    def trajectory(self):
        data, thin = self.data, self.thin
        fig, ax = self.plt.subplots(figsize=(7, 6))
        if len(data.truth):
            ned = data.truth.a("ned")[thin(len(data.truth))]
            ax.plot(ned[:, 1], ned[:, 0], color="k", lw=1.5, label="truth")
        if len(data.sol):
            ned = data.sol.a("ned").copy()
            ned[~np.isin(data.sol.a("mode").astype(int), _POSITION_MODES)] = np.nan  # no position yet
            ned = ned[thin(len(ned))]
            ax.plot(ned[:, 1], ned[:, 0], color="tab:blue", lw=1.0, label="solution")
        for name, ref in data.refs.items():
            ned = ref.a("ned")[thin(len(ref))]
            ax.plot(ned[:, 1], ned[:, 0], "--", color=self.ref_colors.get(name, "0.4"), lw=1.0, label=name)
        if len(data.gnss):
            ned = data.gnss.a("ned")
            ax.plot(ned[:, 1], ned[:, 0], ".", ms=3, color="tab:orange", label="GPS")
        ax.set_xlabel("east [m]")
        ax.set_ylabel("north [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend()
        ax.set_title("Trajectory (local NED about the first truth / solution point)")
        self.save(fig, "trajectory")

    def errors(self):
        """Position and velocity error against truth, with navsvc's 3 sigma (and the autopilot's)."""
        err = errors(self.data)
        if err is None:
            return
        thin = self.thin
        keep = thin(len(err[0]))
        t_us, pos_err, vel_err, sp, sv = (x[keep] for x in err)
        t = t_us / 1e6
        for name, e, s, unit in (("position_error", pos_err, sp, "m"), ("velocity_error", vel_err, sv, "m/s")):
            fig, axes = self.plt.subplots(3, 1, figsize=(9, 7), sharex=True)
            for k, (ax, axis) in enumerate(zip(axes, "NED")):
                self.shade(ax)
                ax.plot(t, e[:, k], color="tab:blue", lw=0.9, label="navsvc")
                self._sigma_band(ax, t, 3 * s[:, k])
                if name == "position_error":
                    for ref_name, r in self.ref_err.items():
                        if "vs_truth" in r:
                            rt, re_ = r["vs_truth"]
                            keep_r = thin(len(rt))
                            ax.plot(rt[keep_r] / 1e6, re_[keep_r, k], color=self.ref_colors.get(ref_name, "0.4"),
                                    lw=0.8, alpha=0.8, label=ref_name)
                ax.set_ylabel(f"{axis} [{unit}]")
                ax.grid(True, alpha=0.3)
            self._three_axes(f"{name.replace('_', ' ').capitalize()} vs truth (GPS outages shaded)", name, axes)

    def _reference_attitude_errors(self) -> dict:
        """Each reference's attitude minus truth's, where both have one."""
        data = self.data
        span = _truth_span(data)
        ref_att = {}
        for ref_name, ref in data.refs.items():
            rq = ref.a("q")
            if span is not None and np.isfinite(rq).all(axis=1).any():
                order, tt, _, _ = span
                rt_, ra_, _ = attitude_difference(ref.a("t"), rq, tt, data.truth.a("q")[order])
                if len(rt_):
                    ref_att[ref_name] = (rt_, ra_)
        return ref_att

    def attitude_error(self):
        att = attitude_errors(self.data)
        if att is None:
            return
        keep = self.thin(len(att[0]))
        t_us, e, sa = (x[keep] for x in att)
        t = t_us / 1e6
        ref_att = self._reference_attitude_errors()
        fig, axes = self.plt.subplots(3, 1, figsize=(9, 7), sharex=True)
        for k, (ax, name) in enumerate(zip(axes, ("roll", "pitch", "yaw"))):
            self.shade(ax)
            ax.plot(t, np.degrees(e[:, k]), color="tab:blue", lw=0.9, label="navsvc")
            ax.plot(t, np.degrees(3 * sa[:, k]), "--", color="tab:red", lw=0.8, label="navsvc +-3 sigma")
            ax.plot(t, -np.degrees(3 * sa[:, k]), "--", color="tab:red", lw=0.8)
            for ref_name, (rt_, ra_) in ref_att.items():
                ax.plot(rt_ / 1e6, np.degrees(ra_[:, k]), color=self.ref_colors.get(ref_name, "0.4"), lw=0.8,
                        alpha=0.8, label=ref_name)
            ax.set_ylabel(f"{name} [deg]")
            ax.grid(True, alpha=0.3)
        self._three_axes("Attitude error vs truth (GPS outages shaded)", "attitude_error", axes)

    def _against_references(self, diffs: dict, labels, unit: str, scale, title: str, name: str) -> None:
        """navsvc minus each reference (``diffs``: name -> (t, difference, navsvc's sigma)) on three
        axes, navsvc's 3 sigma drawn once; ``scale`` turns the values into ``unit``."""
        fig, axes = self.plt.subplots(3, 1, figsize=(9, 7), sharex=True)
        first = True
        for ref_name, (rt_, re_, sp_) in diffs.items():
            keep_r = self.thin(len(rt_))
            for k, (ax, axis) in enumerate(zip(axes, labels)):
                if first:
                    self.shade(ax)
                    ax.plot(rt_[keep_r] / 1e6, scale(3 * sp_[keep_r, k]), "--", color="tab:red", lw=0.8,
                            label="navsvc +-3 sigma")
                    ax.plot(rt_[keep_r] / 1e6, -scale(3 * sp_[keep_r, k]), "--", color="tab:red", lw=0.8)
                    ax.set_ylabel(f"{axis} [{unit}]")
                    ax.grid(True, alpha=0.3)
                ax.plot(rt_[keep_r] / 1e6, scale(re_[keep_r, k]), color=self.ref_colors.get(ref_name, "0.4"),
                        lw=0.9, label=f"navsvc - {ref_name}")
            first = False
        self._three_axes(title, name, axes)

    def position_vs_reference(self):
        """navsvc against the autopilot's own estimates (the only comparison a real flight has)."""
        vs = {k: v["vs_navsvc"] for k, v in self.ref_err.items() if "vs_navsvc" in v}
        if vs:
            self._against_references(vs, "NED", "m", lambda x: x,
                                     "Position: navsvc minus the autopilot's estimates (GPS outages shaded)",
                                     "position_vs_reference")

    def attitude_vs_reference(self):
        data = self.data
        positioned = np.isin(data.sol.a("mode").astype(int), _POSITION_MODES) if len(data.sol) else None
        att_vs = {}
        if positioned is not None and positioned.any():
            for ref_name, ref in data.refs.items():
                rq = ref.a("q")
                if np.isfinite(rq).all(axis=1).any():
                    at, ae, keep_a = attitude_difference(data.sol.a("t")[positioned], data.sol.a("q")[positioned],
                                                         ref.a("t"), rq)
                    if len(at):
                        att_vs[ref_name] = (at, ae, data.sol.a("sa")[positioned][keep_a])
        if att_vs:
            self._against_references(att_vs, ("roll", "pitch", "yaw"), "deg", np.degrees,
                                     "Attitude: navsvc minus the autopilot's estimates", "attitude_vs_reference")

    def smoothed(self):
        """Smoothed, real-time and the autopilot's estimate side by side, each with its sigma band."""
        data = self.data
        if not len(data.smoothed):
            return
        truth = _track(data.truth) if len(data.truth) > 1 else None
        first_ref = next(iter(data.refs), None)
        base, base_name = (truth, "truth") if truth is not None else (
            (_track(data.refs[first_ref]), first_ref) if first_ref else (None, None))
        lines = [(name, against(s, base), color) for name, s, color in
                 (("real time", data.sol, "tab:blue"), ("smoothed", data.smoothed, "tab:orange"))]
        if truth is not None:
            lines += [(name, (r["vs_truth"][0], r["vs_truth"][1], None), self.ref_colors.get(name, "0.4"))
                      for name, r in self.ref_err.items() if "vs_truth" in r]
        if not any(e is not None for _n, e, _c in lines):
            return
        fig, axes = self.plt.subplots(3, 1, figsize=(9, 7), sharex=True)
        for k, (ax, axis) in enumerate(zip(axes, "NED")):
            self.shade(ax)
            for name, e, color in lines:
                if e is None:
                    continue
                keep = self.thin(len(e[0]))
                t = e[0][keep] / 1e6
                if e[2] is not None:
                    band = 3 * e[2][keep, k]
                    ax.fill_between(t, -band, band, color=color, alpha=0.15, lw=0, label=f"{name} +-3 sigma")
                ax.plot(t, e[1][keep, k], color=color, lw=0.9, ls="-" if e[2] is not None else "--", label=name)
            ax.set_ylabel(f"{axis} [m]")
            ax.grid(True, alpha=0.3)
        self._three_axes(f"Position error vs {base_name}: smoothed, real time and the autopilot's "
                         "(GPS outages shaded)", "smoothed", axes)

    def biases(self):
        data, secs = self.data, self.secs
        if not len(data.sol):
            return
        keep = self.thin(len(data.sol))
        t = secs(data.sol)[keep]
        bg = data.sol.a("bg")[keep] * _RAD_S_TO_DEG_H
        ba = data.sol.a("ba")[keep]
        fig, axes = self.plt.subplots(2, 3, figsize=(11, 6), sharex=True)
        tb = secs(data.biases) if len(data.biases) else None
        tf = secs(data.filt) if len(data.filt) else None
        for k, axis in enumerate("xyz"):
            for row, est, key, unit in ((0, bg, "bg", "deg/h"), (1, ba, "ba", "m/s^2")):
                ax = axes[row, k]
                self.shade(ax)
                scale = _RAD_S_TO_DEG_H if key == "bg" else 1.0
                if tf is not None:  # the filter's own estimate and its +-3 sigma, at the filter log's rate
                    centre = data.filt.a(key)[:, k] * scale
                    band = 3 * data.filt.a("s" + key)[:, k] * scale
                    ax.fill_between(tf, centre - band, centre + band, color="tab:blue", alpha=0.15, lw=0,
                                    label="+-3 sigma")
                ax.plot(t, est[:, k], color="tab:blue", lw=0.9, label="estimated")
                if tb is not None:  # held until the next value: a constant bias is logged once
                    true = data.biases.a(key)[:, k]
                    ax.step(np.append(tb, max(t[-1], tb[-1])), np.append(true, true[-1]) * scale, "k--",
                            where="post", lw=0.9, label="true")
                ax.set_title(f"{'gyro' if row == 0 else 'accel'} {axis} [{unit}]", fontsize=9)
                ax.grid(True, alpha=0.3)
        axes[0, 0].legend(fontsize=8)
        for ax in axes[1]:
            ax.set_xlabel(self.xlabel)
        fig.suptitle("Sensor biases" + ("" if tb is not None else " (estimated; no truth biases in the log)"))
        self.save(fig, "biases")

    def innovations(self):
        """Innovations with their gates, and the test ratios."""
        data = self.data
        if not len(data.fixes):
            return
        t = self.secs(data.fixes)
        inno = data.fixes.a("inno")
        var = data.fixes.a("var")
        outcome = data.fixes.a("outcome").astype(int)
        comps = [k for k in range(6) if np.isfinite(inno[:, k]).any()]
        labels = ["pos N [m]", "pos E [m]", "pos D [m]", "vel N [m/s]", "vel E [m/s]", "vel D [m/s]"]
        fig, axes = self.plt.subplots(len(comps) + 1, 1, figsize=(9, 1.6 * (len(comps) + 1) + 1), sharex=True)
        axes = np.atleast_1d(axes)
        rejected = outcome == int(FixOutcome.REJECTED)
        for ax, k in zip(axes, comps):
            gate = 3 * np.sqrt(var[:, k])
            ax.plot(t, inno[:, k], ".", ms=2.5, color="tab:blue")
            ax.plot(t[rejected], inno[rejected, k], "x", ms=4, color="tab:red")
            ax.plot(t, gate, "-", color="tab:red", lw=0.7)
            ax.plot(t, -gate, "-", color="tab:red", lw=0.7)
            ax.set_ylabel(labels[k], fontsize=8)
            ax.grid(True, alpha=0.3)
        ax = axes[-1]
        ax.semilogy(t, np.maximum(data.fixes.a("rp"), 1e-4), ".", ms=2.5, label="position")
        ax.semilogy(t, np.maximum(data.fixes.a("rv"), 1e-4), ".", ms=2.5, label="velocity")
        ax.axhline(1.0, color="tab:red", lw=0.8, label="gate")
        ax.set_ylabel("test ratio", fontsize=8)
        ax.legend(fontsize=7, loc="upper right")
        ax.grid(True, alpha=0.3)
        ax.set_xlabel(self.xlabel)
        axes[0].set_title("Innovations with +-3 sigma gates (x: rejected), test ratios against the gate")
        self.save(fig, "innovations")

    def mode(self):
        """The mode timeline (every change, whatever the thinning) and the GNSS fix outcomes."""
        data, secs = self.data, self.secs
        fig, (ax1, ax2) = self.plt.subplots(2, 1, figsize=(9, 4), sharex=True)
        if len(data.sol):
            mode = data.sol.a("mode")
            change = np.nonzero(np.diff(mode))[0] + 1
            idx = np.unique(np.concatenate(([0], change, [len(mode) - 1])))
            ax1.step(secs(data.sol)[idx], mode[idx], where="post", color="tab:blue")
        ax1.set_yticks([int(m) for m in NavMode], [m.name for m in NavMode])
        ax1.grid(True, alpha=0.3)
        self.shade(ax1)
        for te, text in data.events:
            ax1.axvline(te + self.t0s, color="0.5", lw=0.6, ls=":")
        if len(data.fixes):
            ax2.plot(secs(data.fixes), data.fixes.a("outcome"), "|", ms=8)
        ax2.set_yticks([int(o) for o in FixOutcome], [o.name for o in FixOutcome], fontsize=7)
        ax2.grid(True, alpha=0.3)
        ax2.set_xlabel(self.xlabel)
        ax1.set_title("Mode and GNSS fix outcomes")
        self.save(fig, "mode")


# --------------------------------------------------------------------------- summary

def _fmt(x, unit="", digits=2) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.{digits}f}{unit}"


def summary_blocks(s: dict) -> list[tuple]:
    """``summary.json`` as page blocks: ``("h1"|"h2"|"h3"|"p", text)``, ``("ul", [items])``,
    ``("table", header, rows)``; :func:`summary_markdown` and :func:`summary_html` render them.
    Text may hold ``**bold**`` and ```code```."""
    meta = s["metadata"]
    out: list[tuple] = [("h1", f"navsvc report: {Path(s['log']).name}")]
    state = "complete" if s["complete"] else "**truncated**"
    if s["damaged"]:
        state += ", **damaged parts skipped**"
    items = [f"file: {state} ({s['recovered']})"]
    if s.get("replayed_from"):
        items.append(f"replayed from: {s['replayed_from']}")
    items += [f"{k}: {meta[k]}" for k in ("scenario", "seed", "version", "git_revision", "source") if k in meta]
    items.append(f"duration: {s['duration_s']:.2f} s from {s['start_s']:.3f} s of {s['clock']}, "
                 f"{s['messages']} messages")
    items.append(f"GNSS fixes: {s['fixes']} ("
                 + ", ".join(f"{k.lower()} {v}" for k, v in s["fix_outcomes"].items() if v) + ")")
    items.append(f"GPS outages: {len(s['gps_outages'])}"
                 + (f" (total {sum(g['length_s'] for g in s['gps_outages']):.1f} s)" if s["gps_outages"] else ""))
    out += [("ul", items), ("h2", "Time per mode"),
            ("table", ["mode", "time [s]"], [[m, f"{t:.2f}"] for m, t in s["mode_time_s"].items()])]
    v = s["vs_truth"]
    out.append(("h2", "Against truth"))
    if v is None:
        out.append(("p", "No truth in the log (or no positioned solution inside its span)."))
    else:
        n, e, d = v["rms_pos_ned_m"]
        rows = [["RMS position N / E / D", f"{_fmt(n)} / {_fmt(e)} / {_fmt(d)} m"],
                ["RMS horizontal / 3-D", f"{_fmt(v['rms_horizontal_m'])} / {_fmt(v['rms_3d_m'])} m"],
                ["RMS velocity N / E / D", " / ".join(_fmt(x, digits=3) for x in v["rms_vel_ned_m_s"]) + " m/s"],
                ["CEP50 / CEP95", f"{_fmt(v['cep50_m'])} / {_fmt(v['cep95_m'])} m"],
                ["max horizontal", f"{_fmt(v['max_horizontal_m'])} m"],
                ["within 3 sigma N / E / D", " / ".join(f"{100 * x:.1f} %" for x in v["within_3sigma"])]]
        if v.get("rms_attitude_deg"):
            rows.append(["RMS attitude roll / pitch / yaw",
                         " / ".join(_fmt(x, digits=3) for x in v["rms_attitude_deg"]) + " deg"])
        out += [("p", f"Over {v['epochs']} solution epochs (truth interpolated to the solution times)."),
                ("table", ["metric", "value"], rows)]
        if v["outage_end"]:
            out += [("h3", "Error at the end of each GPS outage"),
                    ("table", ["outage end [s]", "length [s]", "horizontal error [m]"],
                     [[f"{o['end_s']:.2f}", f"{o['length_s']:.2f}", f"{o['horizontal_error_m']:.2f}"]
                      for o in v["outage_end"]])]
    cmp_ = s.get("comparison")
    if cmp_:
        out += [("h2", "Side by side with the autopilot's estimates"),
                ("table", ["pair", "horizontal RMS [m]", "CEP95 [m]", "max [m]", "vertical RMS [m]", "epochs"],
                 [[name, _fmt(c.get("h_rms_m"), digits=3), _fmt(c.get("h_cep95_m"), digits=3),
                   _fmt(c.get("h_max_m"), digits=3), _fmt(c.get("v_rms_m"), digits=3), str(c.get("n", 0))]
                  for name, c in cmp_.items()])]
    out += [("h2", "Messages per topic"),
            ("table", ["topic", "messages"], [[f"`{t}`", str(c)] for t, c in sorted(s["messages_per_topic"].items())])]
    return out


def summary_markdown(s: dict) -> str:
    """``summary.json`` as a readable page."""
    lines: list[str] = []
    for block in summary_blocks(s):
        kind = block[0]
        if kind in ("h1", "h2", "h3"):
            lines += ["#" * int(kind[1]) + " " + block[1], ""]
        elif kind == "p":
            lines += [block[1], ""]
        elif kind == "ul":
            lines += [f"- {x}" for x in block[1]] + [""]
        else:
            header, rows = block[1], block[2]
            lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
            lines += ["| " + " | ".join(r) + " |" for r in rows] + [""]
    return "\n".join(lines).rstrip("\n") + "\n"


def _inline_html(text: str) -> str:
    import html
    import re
    t = html.escape(text)
    t = re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", t)
    return re.sub(r"`(.+?)`", r"<code>\1</code>", t)


_CSS = ("body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}"
        "table{border-collapse:collapse;margin:.5em 0 1.5em}td,th{border:1px solid #ccc;padding:.25em .6em;"
        "text-align:left}th{background:#f2f2f2}img{max-width:100%;border:1px solid #eee;margin:.5em 0}"
        "code{font-size:90%}h2{border-bottom:1px solid #ddd;padding-bottom:.2em}")


def summary_html(s: dict, figures_dir: Path | None = None) -> str:
    """The summary's tables and every figure in one HTML page; the PNGs are embedded, so the one
    file can be opened or sent on its own."""
    import base64
    parts = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
             f"<title>{_inline_html(Path(s['log']).name)}: navsvc report</title><style>{_CSS}</style></head><body>"]
    for block in summary_blocks(s):
        kind = block[0]
        if kind in ("h1", "h2", "h3", "p"):
            parts.append(f"<{kind}>{_inline_html(block[1])}</{kind}>")
        elif kind == "ul":
            parts.append("<ul>" + "".join(f"<li>{_inline_html(x)}</li>" for x in block[1]) + "</ul>")
        else:
            head = "".join(f"<th>{_inline_html(h)}</th>" for h in block[1])
            body = "".join("<tr>" + "".join(f"<td>{_inline_html(c)}</td>" for c in r) + "</tr>" for r in block[2])
            parts.append(f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")
    if figures_dir is not None and s.get("figures"):
        parts.append("<h2>Figures</h2>")
        for name in s["figures"]:
            data = base64.b64encode((figures_dir / name).read_bytes()).decode("ascii")
            title = name.rsplit(".", 1)[0].replace("_", " ")
            parts.append(f'<h3>{_inline_html(title)}</h3><img alt="{_inline_html(title)}" '
                         f'src="data:image/png;base64,{data}">')
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def _jsonable(o):
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, dict):
        return {k: _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    return o


def report(log: str | Path, output: str | Path, smooth: bool = False) -> dict:
    """Write the figures, ``summary.md``, ``summary.json`` and ``index.html`` of ``log`` into ``output``.

    A flight log (``.BIN``, ``.ulg``, ``.tlog``) is replayed first, into
    ``output/replay.mcap``, with the settings the log itself tells (``smooth``: with
    ``replay --smooth``, for the ``smoothed`` figure).

    Returns
    -------
    dict
        The summary, with ``figures`` listing the PNG files written.
    """
    try:
        import matplotlib  # noqa: F401  (checked first: a replay on the fly would be wasted without it)
    except ImportError:
        raise NavsvcError("report draws its figures with matplotlib: pip install 'navsvc[report]'") from None
    out = Path(output)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LogError(f"cannot create report folder {out}: {exc.strerror or exc}") from None
    replayed_from = None
    if Path(log).suffix.lower() in REPLAYED_SUFFIXES:
        from ..replay import nothing_to_navigate, replay
        replayed_from = str(log)
        done = replay(log, output=out / "replay.mcap", quiet=True, smooth=smooth)
        why = nothing_to_navigate(done, log)
        if why:
            raise InputError(why)
        log = done["log"]
    data = load(log)
    summary = analyse(data)
    if replayed_from:
        summary["replayed_from"] = replayed_from
    summary["figures"] = _figures(data, summary, out)
    summary = _jsonable(summary)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out / "summary.md").write_text(summary_markdown(summary))
    (out / "index.html").write_text(summary_html(summary, out))
    return summary


NAVIGATION_TOPICS = ("/navsvc/solution", "/gnss", "/truth")  # without any of them a report shows nothing


def report_command(args) -> int:
    """``navsvc report LOG -o DIR``: exit 1 (one line) for a log with nothing to show, whose
    report is still written (it says what the log holds)."""
    s = report(args.log, args.output, smooth=args.smooth)
    if not any(s["messages_per_topic"].get(t) for t in NAVIGATION_TOPICS):
        print(f"navsvc: {args.log}: nothing to report (no solution, GNSS fix or truth in it; a log of received "
              f"frames alone is replayed first: navsvc replay); an empty report is in {args.output}", file=sys.stderr)
        return 1
    print(f"navsvc report: {args.log}: {s['recovered']}")
    v = s["vs_truth"]
    if v is not None:
        print(f"  RMS horizontal {_fmt(v['rms_horizontal_m'])} m, CEP50 {_fmt(v['cep50_m'])} m, "
              f"CEP95 {_fmt(v['cep95_m'])} m, max {_fmt(v['max_horizontal_m'])} m")
    print(f"  wrote {len(s['figures'])} figures, summary.md, summary.json and index.html to {args.output}")
    return 0
