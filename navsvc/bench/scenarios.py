"""``navsvc bench scenarios``: a scorecard per emitter scenario.

For each scenario and seed the emitter's samples go through a Navigator
(defaults, plus the scenario's declination, lever arm, latency and the
receiver's correlated error budget: what an operator configures), and the output is compared with the truth: horizontal
and vertical RMS, CEP50/CEP95, the error at the end of each outage and
whether it is inside the filter's own 3-sigma, the time to recover after each
glitch, fixes rejected inside and outside glitches, and the NEES of position
and velocity (6-dof, sampled every second after the first 30 s; and each alone, 3-dof: which
of the two the filter does not know).

The default sensors are the realistic ones (``--profile realistic``: the
``realistic-*`` scenarios, whose errors the filter does not model);
``--profile consumer-model-matched`` gives the table of before issue 15, whose
errors are all ones the filter models. Besides the built-in scenarios, two
variants carry the issue's targets:
``survey-outages-2min`` (30 s outages every 2 minutes after a 3-minute start)
and ``survey-glitch-3x30m`` (three 30 m step glitches of 10 s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..analysis import metrics
from ..config import to_dict
from ..filter import FilterConfig
from ..navigator import Navigator
from ..types import FixOutcome, GnssFix, ImuSample, TruthSample
from ..truth import minus_truth
from .table import print_table, write_json

VARIANTS = {
    "survey-outages-2min": ("survey", {"gnss.outage_period_s": 120.0, "gnss.outage_length_s": 30.0,
                                       "gnss.outage_first_s": 180.0}),
    "survey-glitch-3x30m": ("survey", {"gnss.glitches": [
        {"start_s": 150.0, "duration_s": 10.0, "kind": "step", "offset_n_m": [30.0, 0.0, 0.0]},
        {"start_s": 300.0, "duration_s": 10.0, "kind": "step", "offset_n_m": [0.0, 30.0, 0.0]},
        {"start_s": 450.0, "duration_s": 10.0, "kind": "step", "offset_n_m": [-21.2, 21.2, 0.0]}]}),
}
# The consumer profile whose every error is one the filter models (the table before issue 15)...
MODEL_MATCHED = ["survey", "survey-outage", "survey-glitch", "survey-latency", "survey-outages-2min",
                 "survey-glitch-3x30m", "multirotor", "multirotor-degraded", "drive", "drive-tunnel"]
# ... and the errors real sensors have (sitl/realistic.py): the default since issue 15
REALISTIC = ["realistic-multirotor", "realistic-car", "realistic-plane", "realistic-pedestrian"]
PROFILES = {"realistic": REALISTIC, "consumer-model-matched": MODEL_MATCHED}
SCENARIOS = REALISTIC
NEES_EVERY_US = 1_000_000
SETTLE_US = 30_000_000


@dataclass
class Flight:
    """One scenario flown through one navigator: the output against the truth, per truth sample."""

    t_us: np.ndarray  # (N,)
    pos_err: np.ndarray  # (N, 3) NED m
    vel_err: np.ndarray  # (N, 3) m/s
    pos_sigma: np.ndarray  # (N, 3)
    nees_t_us: np.ndarray  # (M,)
    nees: np.ndarray  # (M,) 6-dof, position and velocity
    nees_pos: np.ndarray  # (M,) 3-dof, position alone
    nees_vel: np.ndarray  # (M,) 3-dof, velocity alone
    fixes: list = field(default_factory=list)  # (GnssFix, FixReport)
    nav: Navigator | None = None


def operator_config(scenario, mapping: dict | None = None) -> FilterConfig:
    """The filter configuration an operator of this vehicle would set: declination, lever arm, latency,
    and the receiver's correlated error budget (from its data sheet: here the emitter's receiver model),
    and the kind of vehicle (as a live run hears from its HEARTBEAT, or is told for a walker)."""
    m = {"align": {}, "gps": {}, "vehicle": scenario.vehicle_kind}
    g = scenario.gnss
    m["gps"].update(pos_gm_h_m=g.pos_gm_h_m, pos_gm_v_m=g.pos_gm_v_m, pos_gm_tau_s=g.pos_gm_tau_s)
    field_n = scenario.imu.mag_field_n_gauss
    m["align"]["mag_declination_rad"] = math.atan2(field_n[1], field_n[0])
    m["gps"]["lever_arm_b"] = list(scenario.gnss.lever_arm_b_m)
    m["gps"]["latency_s"] = scenario.gnss.latency_s
    for k, v in (mapping or {}).items():
        m.setdefault(k, {}).update(v) if isinstance(v, dict) else m.__setitem__(k, v)
    return FilterConfig.from_mapping(m, source="bench")


def fly(emitter, config: FilterConfig, start_at_truth: bool = False, nees_every_us: int = NEES_EVERY_US) -> Flight:
    """Feed every sample of ``emitter`` to a Navigator and compare its output with the truth."""
    nav = Navigator(config)
    if start_at_truth:
        t0 = emitter.initial_truth()
        nav.initialize(t0.time_us, t0.lat_rad, t0.lon_rad, t0.alt_m, t0.vel_n, t0.quat_nb)
    est, true, t_list, sig, fixes = [], [], [], [], []
    nees_t, nees_err, nees_cov = [], [], []
    sol = None
    next_nees = None
    for s in emitter.samples():
        if isinstance(s, ImuSample):
            sol = nav.add_imu(s)
        elif isinstance(s, GnssFix):
            fixes.append((s, nav.add_gnss(s)))
        elif isinstance(s, TruthSample) and sol is not None and sol.time_us == s.time_us:
            t_list.append(s.time_us)
            est.append((sol.lat_rad, sol.lon_rad, sol.alt_m, *sol.vel_n))
            true.append((s.lat_rad, s.lon_rad, s.alt_m, *s.vel_n))
            sig.append(sol.pos_sigma_m)
            if next_nees is None:
                next_nees = s.time_us + SETTLE_US
            if s.time_us >= next_nees:
                next_nees += nees_every_us
                nees_t.append(s.time_us)
                nees_cov.append(nav.covariance_pos_vel())
                nees_err.append(len(t_list) - 1)
    e, tr = np.array(est).reshape(-1, 6), np.array(true).reshape(-1, 6)
    t_arr = np.array(t_list, dtype=np.int64)
    err = minus_truth(t_arr, e[:, :3], t_arr, tr[:, :3], vel_n=e[:, 3:6], truth_vel_n=tr[:, 3:6])
    # each solution is on its own truth epoch, so every epoch pairs: err is in t_list's order
    pos_err, vel_err = err.pos_ned, err.vel_ned
    nees, nees_pos, nees_vel = split_nees(np.hstack([pos_err, vel_err])[nees_err], np.array(nees_cov).reshape(-1, 6, 6))
    return Flight(np.array(t_list), pos_err, vel_err, np.array(sig).reshape(-1, 3), np.array(nees_t), nees,
                  nees_pos, nees_vel, fixes, nav)


def split_nees(err6: np.ndarray, cov6: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The 6-dof NEES of (M, 6) position-and-velocity errors on their (M, 6, 6) covariances, and
    the 3-dof NEES of the position and of the velocity alone (each on its own block): which
    error the filter does not know of (a consistent filter has 6, 3 and 3)."""
    if not len(err6):
        return np.zeros(0), np.zeros(0), np.zeros(0)
    return (metrics.nees(err6, cov6), metrics.nees(err6[:, :3], cov6[:, :3, :3]),
            metrics.nees(err6[:, 3:], cov6[:, 3:, 3:]))


def load(name: str, quick: bool = False):
    from sitl.scenario import load_scenario

    base, overrides = VARIANTS.get(name, (name, {}))
    overrides = dict(overrides)
    if quick:
        overrides["trajectory.duration_s"] = 240.0
    return load_scenario(base, overrides)


def score(name: str, seeds: int, quick: bool = False) -> dict:
    """Mean scorecard of ``name`` over ``seeds`` seeds."""
    from sitl.emitter import Emitter

    cards = []
    for seed in range(1, seeds + 1):
        sc = load(name, quick)
        em = Emitter(sc, seed=seed)
        fl = fly(em, operator_config(sc))
        cards.append(card(fl, em.outage_windows, em.glitch_windows))
    out = {"scenario": name, "seeds": seeds}
    for k in cards[0]:
        vals = [c[k] for c in cards]
        if k in ("outage_end_m", "outage_end_3sigma"):
            out[k] = [v for c in vals for v in c]
        else:
            out[k] = float(np.nanmean(vals)) if not all(np.isnan(vals)) else float("nan")
    ends = np.array(out.pop("outage_end_m"))
    inside = np.array(out.pop("outage_end_3sigma"))
    out["outage_end_median_m"] = float(np.median(ends)) if ends.size else float("nan")
    out["outage_end_max_m"] = float(ends.max()) if ends.size else float("nan")
    out["outage_end_in_3sigma_pct"] = float(100 * inside.mean()) if inside.size else float("nan")
    out["outages"] = int(ends.size)
    aided = [c["aided_after_max_s"] for c in cards if not math.isnan(c["aided_after_max_s"])]
    out["aided_after_max_s"] = float(max(aided)) if aided else float("nan")
    return out


def card(fl: Flight, outages, glitches) -> dict:
    """The scorecard of one flight."""
    h = metrics.horizontal(fl.pos_err)
    t = fl.t_us
    settled = t >= t[0] + SETTLE_US if t.size else t
    ends = metrics.outage_end_errors(t, h, outages)
    sig_h = np.hypot(fl.pos_sigma[:, 0], fl.pos_sigma[:, 1])
    sig_ends = metrics.outage_end_errors(t, sig_h, outages)
    in_glitch = lambda tt: any(a <= tt < b for a, b in glitches)
    used = [(f, r) for f, r in fl.fixes if r.outcome not in (FixOutcome.SKIPPED, FixOutcome.USED_FOR_ALIGNMENT)]
    bad = (FixOutcome.REJECTED, FixOutcome.RESET)
    rej_in = sum(1 for f, r in used if in_glitch(f.time_us) and r.outcome in bad)
    n_in = sum(1 for f, r in used if in_glitch(f.time_us))
    rej_out = sum(1 for f, r in used if not in_glitch(f.time_us) and r.outcome in bad)
    n_out = sum(1 for f, r in used if not in_glitch(f.time_us))
    quiet = settled & ~np.array([in_glitch(x) for x in t], dtype=bool) if glitches else settled
    threshold = max(1.0, 2.0 * metrics.cep(h[quiet], 0.95))
    rec = [metrics.recovery_time_s(t, h, b, threshold) for _, b in glitches]
    # aided again: the first fix fused (accepted or down-weighted) after each outage's end
    fused = sorted(f.time_us for f, r in fl.fixes if r.outcome in (FixOutcome.ACCEPTED, FixOutcome.DOWNWEIGHTED))
    aided = []
    for _, b in outages:
        if not t.size or b > t[-1]:  # the run ends inside the outage
            continue
        k = np.searchsorted(fused, b)
        aided.append((fused[k] - b) / 1e6 if k < len(fused) else float("inf"))
    return {
        "h_rms_m": float(metrics.rms(h[settled])),
        "v_rms_m": float(metrics.rms(fl.pos_err[settled, 2])),
        "cep50_m": metrics.cep(h[settled], 0.5),
        "cep95_m": metrics.cep(h[settled], 0.95),
        "h_max_m": float(h[settled].max()),
        "outage_end_m": [float(v) for v in ends],
        "outage_end_3sigma": [bool(e <= 3 * s) for e, s in zip(ends, sig_ends)],
        "glitch_recovery_s": float(np.nanmax(rec)) if rec and not all(np.isnan(rec)) else float("nan"),
        "rejected_in_glitch": float(rej_in),
        "fixes_in_glitch": float(n_in),
        "rejected_good_pct": float(100.0 * rej_out / max(n_out, 1)),
        "resets": float(fl.nav.resets),
        "nees6_mean": float(np.mean(fl.nees)) if fl.nees.size else float("nan"),
        "nees_pos_mean": float(np.mean(fl.nees_pos)) if fl.nees_pos.size else float("nan"),
        "nees_vel_mean": float(np.mean(fl.nees_vel)) if fl.nees_vel.size else float("nan"),
        "aided_after_max_s": float(max(aided)) if aided else float("nan"),
    }


COLUMNS = [("scenario", "scenario"), ("h_rms_m", "h rms m"), ("v_rms_m", "v rms m"), ("cep50_m", "CEP50"),
           ("cep95_m", "CEP95"), ("h_max_m", "h max"), ("outages", "outages"),
           ("outage_end_median_m", "out-end med m"), ("outage_end_in_3sigma_pct", "in 3sig %"),
           ("glitch_recovery_s", "recover s"), ("rejected_in_glitch", "rej in gl"),
           ("rejected_good_pct", "rej good %"), ("resets", "resets"), ("aided_after_max_s", "aided s"),
           ("nees6_mean", "NEES6"), ("nees_pos_mean", "NEES pos3"), ("nees_vel_mean", "NEES vel3")]


def run(args) -> int:
    seeds = args.seeds or (2 if args.quick else 5)
    profile = getattr(args, "profile", None) or "realistic"
    names = PROFILES[profile]
    rows = [score(n, seeds, args.quick) for n in names]
    print(f"navsvc bench scenarios: {profile} sensors, {seeds} seed(s){' (quick: 240 s runs)' if args.quick else ''}, "
          f"filter defaults: {FilterConfig().model} model, {FilterConfig().scheme} scheme")
    print_table([h for _, h in COLUMNS], [[r.get(k, "") for k, _ in COLUMNS] for r in rows])
    write_json(args.json, {"benchmark": "scenarios", "profile": profile, "seeds": seeds, "quick": bool(args.quick),
                           "filter": to_dict(FilterConfig()), "rows": rows})
    return 0
