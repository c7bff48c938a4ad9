"""``navsvc report LOG.mcap -o DIR``: the figures and summary a navigation engineer expects.

Figures (PNG): ``trajectory`` (truth, GPS, solution on a local NED map in
metres), ``position_error``, ``velocity_error`` and ``attitude_error`` per axis
against time with the +-3-sigma envelope and GPS outages shaded (the
paper's Fig. 4),
``biases`` (estimated, and true when the log has ``/truth/biases``),
``innovations`` (each component with its +-3-sigma gate, and the test
ratios against the gate of 1), ``mode`` (mode timeline and fix outcomes).
Summary: ``summary.md`` and ``summary.json`` (duration, messages, time per
mode, fix outcomes, and against truth: RMS, CEP50/95, max, the error at the
end of each GPS outage; ``summary.json`` also carries the service's own
``/navsvc/summary`` when the log has one).

Truth is interpolated linearly to the solution times; errors are taken only
where a solution has a position (aided or prediction mode) inside the span of
the truth. The local map's origin is the first truth sample (else the first
solution, else the first fix). RMS and CEP are computed here (navsvc has no
shared metrics module yet). A truncated log gives a report of what was
recovered, and the summary says so.
"""

from __future__ import annotations

import json
import math
from array import array
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import metrics
from .earth import LocalFrame
from .errors import LogError
from .io.mcapread import LogReader
from .types import FixOutcome, NavMode

_POSITION_MODES = (int(NavMode.AIDED), int(NavMode.PREDICTION))
_RAD_S_TO_DEG_H = 180.0 / math.pi * 3600.0
_PLOT_POINTS = 20_000  # per line: more only slows matplotlib down (metrics use every epoch)
_TOPICS = ["/navsvc/solution", "/truth", "/gnss", "/navsvc/fix_report", "/navsvc/event", "/truth/biases",
           "/navsvc/summary"]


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


def load(path: str | Path) -> LogData:
    """Read the topics of a report from ``path`` (one pass)."""
    reader = LogReader(path)
    sol, truth, gnss, fixes, biases = _Series(), _Series(), _Series(), _Series(), _Series()
    events = []
    service_summary = None
    for topic, t, d in reader.messages(_TOPICS):
        if topic == "/navsvc/solution":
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
    origin = None
    for s in (truth, sol, gnss):
        lat, lon, alt = s.a("lat"), s.a("lon"), s.a("alt")
        ok = np.isfinite(lat) & np.isfinite(lon) & np.isfinite(alt)
        if ok.any():
            i = int(np.argmax(ok))
            origin = (float(lat[i]), float(lon[i]), float(alt[i]))
            break
    starts = [int(s.a("t")[0]) for s in (sol, truth, gnss, fixes) if len(s)]
    t0 = min(starts) if starts else (reader.start_time_us or 0)
    data = LogData(reader, sol, truth, gnss, fixes, biases, [((t - t0) / 1e6, x) for t, x in events],
                   service_summary, origin, t0)
    for s in (sol, truth, gnss):
        _local(s, origin)
    return data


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
    err = errors(data)
    if err is None:
        out["vs_truth"] = None
        return out
    t, pos_err, vel_err, _, _ = err
    horiz = np.hypot(pos_err[:, 0], pos_err[:, 1])
    outage_end = []
    for a, b in gaps:
        before = np.nonzero((t >= a) & (t < b))[0]
        if before.size:
            i = before[-1]
            outage_end.append({"end_s": (b - data.t0_us) / 1e6, "length_s": (b - a) / 1e6,
                               "horizontal_error_m": float(horiz[i]), "error_ned_m": pos_err[i].tolist()})
    out["vs_truth"] = {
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
    return out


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
    sq = data.sol.a("q")[use]
    t = st[use]
    if not t.size or not np.isfinite(tq).all():
        return None
    i = np.clip(np.searchsorted(tt, t), 1, len(tt) - 1)
    q0, q1 = tq[i - 1], tq[i]
    q1 = np.where((np.sum(q0 * q1, axis=1) < 0)[:, None], -q1, q1)  # the same hemisphere
    f = ((t - tt[i - 1]) / np.maximum(tt[i] - tt[i - 1], 1))[:, None]
    qt = q0 + f * (q1 - q0)
    qt /= np.linalg.norm(qt, axis=1)[:, None]
    # q_err = conj(q_true) * q_sol, then ZYX Euler angles of the (small) error rotation
    w1, x1, y1, z1 = qt[:, 0], -qt[:, 1], -qt[:, 2], -qt[:, 3]
    w2, x2, y2, z2 = sq[:, 0], sq[:, 1], sq[:, 2], sq[:, 3]
    w = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2
    x = w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2
    y = w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2
    z = w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    err = np.column_stack([roll, pitch, yaw])
    ok = np.isfinite(err).all(axis=1)
    sa = data.sol.a("sa")[use]
    return t[ok], err[ok], sa[ok]


def errors(data: LogData):
    """Solution minus truth at the solution times: ``(t_us, pos_err, vel_err, pos_sigma, vel_sigma)``.

    ``None`` when there is no truth or no positioned solution inside its span.
    """
    span = _truth_span(data)
    if span is None:
        return None
    order, tt, st, use = span
    t_ned = data.truth.a("ned")[order]
    t_vel = data.truth.a("vel")[order]
    if not use.any():
        return None
    s_ned = data.sol.a("ned")[use]
    s_vel = data.sol.a("vel")[use]
    t = st[use]
    truth_pos = np.column_stack([np.interp(t, tt, t_ned[:, k]) for k in range(3)])
    truth_vel = np.column_stack([np.interp(t, tt, t_vel[:, k]) for k in range(3)])
    ok = np.isfinite(s_ned).all(axis=1)
    sp = data.sol.a("sp")[use]
    sv = data.sol.a("sv")[use]
    return t[ok], (s_ned - truth_pos)[ok], (s_vel - truth_vel)[ok], sp[ok], sv[ok]


# --------------------------------------------------------------------------- figures

def _figures(data: LogData, summary: dict, out: Path) -> list[str]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []

    def save(fig, name):
        fig.tight_layout()
        fig.savefig(out / f"{name}.png", dpi=110)
        plt.close(fig)
        written.append(f"{name}.png")

    t0 = data.t0_us
    secs = lambda s: (s.a("t") - t0) / 1e6  # noqa: E731
    gaps = [(g["start_s"], g["end_s"]) for g in summary["gps_outages"]]

    def shade(ax):
        for a, b in gaps:
            ax.axvspan(a, b, color="0.85", zorder=0, lw=0)

    def thin(n: int) -> slice:
        return slice(None, None, max(1, n // _PLOT_POINTS))

    # trajectory
    fig, ax = plt.subplots(figsize=(7, 6))
    if len(data.truth):
        ned = data.truth.a("ned")[thin(len(data.truth))]
        ax.plot(ned[:, 1], ned[:, 0], color="k", lw=1.5, label="truth")
    if len(data.sol):
        ned = data.sol.a("ned").copy()
        ned[~np.isin(data.sol.a("mode").astype(int), _POSITION_MODES)] = np.nan  # no position yet
        ned = ned[thin(len(ned))]
        ax.plot(ned[:, 1], ned[:, 0], color="tab:blue", lw=1.0, label="solution")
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
    save(fig, "trajectory")

    err = errors(data)
    if err is not None:
        keep = thin(len(err[0]))
        t_us, pos_err, vel_err, sp, sv = (x[keep] for x in err)
        t = (t_us - t0) / 1e6
        for name, e, s, unit in (("position_error", pos_err, sp, "m"), ("velocity_error", vel_err, sv, "m/s")):
            fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
            for k, (ax, axis) in enumerate(zip(axes, "NED")):
                shade(ax)
                ax.plot(t, e[:, k], color="tab:blue", lw=0.9, label="error")
                ax.plot(t, 3 * s[:, k], "--", color="tab:red", lw=0.8, label="+-3 sigma")
                ax.plot(t, -3 * s[:, k], "--", color="tab:red", lw=0.8)
                ax.set_ylabel(f"{axis} [{unit}]")
                ax.grid(True, alpha=0.3)
            axes[0].legend(loc="upper right", fontsize=8)
            axes[0].set_title(f"{name.replace('_', ' ').capitalize()} vs truth (GPS outages shaded)")
            axes[-1].set_xlabel("time [s]")
            save(fig, name)

    att = attitude_errors(data)
    if att is not None:
        keep = thin(len(att[0]))
        t_us, e, sa = (x[keep] for x in att)
        t = (t_us - t0) / 1e6
        fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
        for k, (ax, name) in enumerate(zip(axes, ("roll", "pitch", "yaw"))):
            shade(ax)
            ax.plot(t, np.degrees(e[:, k]), color="tab:blue", lw=0.9, label="error")
            ax.plot(t, np.degrees(3 * sa[:, k]), "--", color="tab:red", lw=0.8, label="+-3 sigma")
            ax.plot(t, -np.degrees(3 * sa[:, k]), "--", color="tab:red", lw=0.8)
            ax.set_ylabel(f"{name} [deg]")
            ax.grid(True, alpha=0.3)
        axes[0].legend(loc="upper right", fontsize=8)
        axes[0].set_title("Attitude error vs truth (GPS outages shaded)")
        axes[-1].set_xlabel("time [s]")
        save(fig, "attitude_error")

    # biases
    if len(data.sol):
        keep = thin(len(data.sol))
        t = secs(data.sol)[keep]
        bg = data.sol.a("bg")[keep] * _RAD_S_TO_DEG_H
        ba = data.sol.a("ba")[keep]
        fig, axes = plt.subplots(2, 3, figsize=(11, 6), sharex=True)
        tb = secs(data.biases) if len(data.biases) else None
        for k, axis in enumerate("xyz"):
            for row, est, key, unit in ((0, bg, "bg", "deg/h"), (1, ba, "ba", "m/s^2")):
                ax = axes[row, k]
                shade(ax)
                ax.plot(t, est[:, k], color="tab:blue", lw=0.9, label="estimated")
                if tb is not None:  # held until the next value: a constant bias is logged once
                    true = data.biases.a(key)[:, k]
                    scale = _RAD_S_TO_DEG_H if key == "bg" else 1.0
                    ax.step(np.append(tb, max(t[-1], tb[-1])), np.append(true, true[-1]) * scale, "k--",
                            where="post", lw=0.9, label="true")
                ax.set_title(f"{'gyro' if row == 0 else 'accel'} {axis} [{unit}]", fontsize=9)
                ax.grid(True, alpha=0.3)
        axes[0, 0].legend(fontsize=8)
        for ax in axes[1]:
            ax.set_xlabel("time [s]")
        fig.suptitle("Sensor biases" + ("" if tb is not None else " (estimated; no truth biases in the log)"))
        save(fig, "biases")

    # innovations with their gates
    if len(data.fixes):
        t = secs(data.fixes)
        inno = data.fixes.a("inno")
        var = data.fixes.a("var")
        outcome = data.fixes.a("outcome").astype(int)
        comps = [k for k in range(6) if np.isfinite(inno[:, k]).any()]
        labels = ["pos N [m]", "pos E [m]", "pos D [m]", "vel N [m/s]", "vel E [m/s]", "vel D [m/s]"]
        fig, axes = plt.subplots(len(comps) + 1, 1, figsize=(9, 1.6 * (len(comps) + 1) + 1), sharex=True)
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
        ax.set_xlabel("time [s]")
        axes[0].set_title("Innovations with +-3 sigma gates (x: rejected), test ratios against the gate")
        save(fig, "innovations")

    # mode timeline
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 4), sharex=True)
    if len(data.sol):
        # every mode change, whatever the thinning: the timeline is a step plot of them
        mode = data.sol.a("mode")
        change = np.nonzero(np.diff(mode))[0] + 1
        idx = np.unique(np.concatenate(([0], change, [len(mode) - 1])))
        ax1.step(secs(data.sol)[idx], mode[idx], where="post", color="tab:blue")
    ax1.set_yticks([int(m) for m in NavMode], [m.name for m in NavMode])
    ax1.grid(True, alpha=0.3)
    shade(ax1)
    for te, text in data.events:
        ax1.axvline(te, color="0.5", lw=0.6, ls=":")
    if len(data.fixes):
        ax2.plot(secs(data.fixes), data.fixes.a("outcome"), "|", ms=8)
    ax2.set_yticks([int(o) for o in FixOutcome], [o.name for o in FixOutcome], fontsize=7)
    ax2.grid(True, alpha=0.3)
    ax2.set_xlabel("time [s]")
    ax1.set_title("Mode and GNSS fix outcomes")
    save(fig, "mode")
    return written


# --------------------------------------------------------------------------- summary

def _fmt(x, unit="", digits=2) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.{digits}f}{unit}"


def summary_markdown(s: dict) -> str:
    """``summary.json`` as a readable page."""
    meta = s["metadata"]
    lines = [f"# navsvc report: {Path(s['log']).name}", ""]
    state = "complete" if s["complete"] else "**truncated**"
    if s["damaged"]:
        state += ", **damaged parts skipped**"
    lines.append(f"- file: {state} ({s['recovered']})")
    for k in ("scenario", "seed", "version", "git_revision", "source"):
        if k in meta:
            lines.append(f"- {k}: {meta[k]}")
    lines.append(f"- duration: {s['duration_s']:.2f} s, {s['messages']} messages")
    lines.append(f"- GNSS fixes: {s['fixes']} ("
                 + ", ".join(f"{k.lower()} {v}" for k, v in s["fix_outcomes"].items() if v) + ")")
    lines.append(f"- GPS outages: {len(s['gps_outages'])}"
                 + (f" (total {sum(g['length_s'] for g in s['gps_outages']):.1f} s)" if s["gps_outages"] else ""))
    lines += ["", "## Time per mode", "", "| mode | time [s] |", "|---|---|"]
    lines += [f"| {m} | {t:.2f} |" for m, t in s["mode_time_s"].items()]
    v = s["vs_truth"]
    lines += ["", "## Against truth", ""]
    if v is None:
        lines.append("No truth in the log (or no positioned solution inside its span).")
    else:
        n, e, d = v["rms_pos_ned_m"]
        lines += [f"Over {v['epochs']} solution epochs (truth interpolated to the solution times).", "",
                  "| metric | value |", "|---|---|",
                  f"| RMS position N / E / D | {_fmt(n)} / {_fmt(e)} / {_fmt(d)} m |",
                  f"| RMS horizontal / 3-D | {_fmt(v['rms_horizontal_m'])} / {_fmt(v['rms_3d_m'])} m |",
                  "| RMS velocity N / E / D | " + " / ".join(_fmt(x, digits=3) for x in v["rms_vel_ned_m_s"])
                  + " m/s |",
                  f"| CEP50 / CEP95 | {_fmt(v['cep50_m'])} / {_fmt(v['cep95_m'])} m |",
                  f"| max horizontal | {_fmt(v['max_horizontal_m'])} m |",
                  "| within 3 sigma N / E / D | " + " / ".join(f"{100 * x:.1f} %" for x in v["within_3sigma"])
                  + " |"]
        if v.get("rms_attitude_deg"):
            lines.append("| RMS attitude roll / pitch / yaw | "
                         + " / ".join(_fmt(x, digits=3) for x in v["rms_attitude_deg"]) + " deg |")
        if v["outage_end"]:
            lines += ["", "### Error at the end of each GPS outage", "",
                      "| outage end [s] | length [s] | horizontal error [m] |", "|---|---|---|"]
            lines += [f"| {o['end_s']:.2f} | {o['length_s']:.2f} | {o['horizontal_error_m']:.2f} |"
                      for o in v["outage_end"]]
    cmp_ = (s.get("service_summary") or {}).get("comparison")
    if cmp_:
        lines += ["", "## Side by side (the replay's comparison with the log's references)", "",
                  "| pair | horizontal RMS [m] | CEP95 [m] | max [m] | vertical RMS [m] | epochs |",
                  "|---|---|---|---|---|---|"]
        lines += [f"| {name} | {_fmt(c.get('h_rms_m'), digits=3)} | {_fmt(c.get('h_cep95_m'), digits=3)} | "
                  f"{_fmt(c.get('h_max_m'), digits=3)} | {_fmt(c.get('v_rms_m'), digits=3)} | {c.get('n', 0)} |"
                  for name, c in cmp_.items()]
    lines += ["", "## Messages per topic", "", "| topic | messages |", "|---|---|"]
    lines += [f"| `{t}` | {c} |" for t, c in sorted(s["messages_per_topic"].items())]
    return "\n".join(lines) + "\n"


def _jsonable(o):
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, dict):
        return {k: _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    return o


def report(log: str | Path, output: str | Path) -> dict:
    """Write the figures, ``summary.md`` and ``summary.json`` of ``log`` into ``output``.

    Returns
    -------
    dict
        The summary, with ``figures`` listing the PNG files written.
    """
    out = Path(output)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LogError(f"cannot create report folder {out}: {exc.strerror or exc}") from None
    data = load(log)
    summary = analyse(data)
    summary["figures"] = _figures(data, summary, out)
    summary = _jsonable(summary)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out / "summary.md").write_text(summary_markdown(summary))
    return summary


def report_command(args) -> int:
    """``navsvc report LOG -o DIR``."""
    s = report(args.log, args.output)
    print(f"navsvc report: {args.log}: {s['recovered']}")
    v = s["vs_truth"]
    if v is not None:
        print(f"  RMS horizontal {_fmt(v['rms_horizontal_m'])} m, CEP50 {_fmt(v['cep50_m'])} m, "
              f"CEP95 {_fmt(v['cep95_m'])} m, max {_fmt(v['max_horizontal_m'])} m")
    print(f"  wrote {len(s['figures'])} figures, summary.md and summary.json to {args.output}")
    return 0
