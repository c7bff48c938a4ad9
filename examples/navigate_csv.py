"""Feed IMU and GNSS samples from a CSV file to navsvc's Navigator and print its solutions.

    python examples/navigate_csv.py                  # writes flight.csv from the emitter first
    python examples/navigate_csv.py my-flight.csv    # your own samples

The CSV has one sample a row, in time order, with a header; ``kind`` says which:

    kind,time_us,gx,gy,gz,ax,ay,az,mx,my,mz,fix,lat_deg,lon_deg,alt_m,vn,ve,vd,h_acc,v_acc,vel_acc
    imu,1000,0.0001,...                   gyro rad/s, specific force m/s^2, field gauss (FRD; may be empty)
    gnss,200000,,,,,,,,,,3,47.39,8.54,...  fix type, degrees, m AMSL, m/s NED, 1-sigma m and m/s (may be empty)
    truth,1000,...                         optional: the true position, to print the error

Only the public API (``from navsvc import ...``) is used, and for the error against the truth
``navsvc.truth.error_at``, the solution-minus-truth every navsvc figure comes from (not part of
the versioned API); see the README's "Embedding navsvc".
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

from navsvc import FilterConfig, GnssFix, ImuSample, Navigator, NavMode
from navsvc.truth import error_at

COLUMNS = ["kind", "time_us", "gx", "gy", "gz", "ax", "ay", "az", "mx", "my", "mz", "fix", "lat_deg", "lon_deg",
           "alt_m", "vn", "ve", "vd", "h_acc", "v_acc", "vel_acc"]


def write_csv_from_emitter(path: Path, seconds: float, scenario: str = "survey", seed: int = 1) -> int:
    """A CSV of the built-in emitter's samples (navsvc's simulator), for trying the example."""
    from sitl.emitter import Emitter
    from navsvc import TruthSample

    rows = 0
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        em = Emitter(scenario, seed=seed)
        end_us = None
        for s in em.samples():
            end_us = s.time_us + int(seconds * 1e6) if end_us is None else end_us
            if s.time_us > end_us:
                break
            row = dict.fromkeys(COLUMNS, "")
            row["time_us"] = s.time_us
            if isinstance(s, ImuSample):
                row.update(kind="imu", **dict(zip(("gx", "gy", "gz"), s.gyro_b)),
                           **dict(zip(("ax", "ay", "az"), s.accel_b)))
                if s.mag_b is not None:
                    row.update(dict(zip(("mx", "my", "mz"), s.mag_b)))
            elif isinstance(s, GnssFix):
                row.update(kind="gnss", fix=s.fix_type, lat_deg=math.degrees(s.lat_rad),
                           lon_deg=math.degrees(s.lon_rad), alt_m=s.alt_m, h_acc=s.h_acc_m or "",
                           v_acc=s.v_acc_m or "", vel_acc=s.vel_acc_m_s or "")
                if s.vel_ne is not None:
                    row.update(vn=s.vel_ne[0], ve=s.vel_ne[1])
                if s.vel_d is not None:
                    row["vd"] = s.vel_d
            elif isinstance(s, TruthSample):
                row.update(kind="truth", lat_deg=math.degrees(s.lat_rad), lon_deg=math.degrees(s.lon_rad),
                           alt_m=s.alt_m)
            w.writerow([row[c] for c in COLUMNS])
            rows += 1
    return rows


def _f(text: str) -> float | None:
    return float(text) if text != "" else None


def read_csv(path: Path):
    """The CSV's rows as ImuSample, GnssFix and ("truth", time_us, lat_rad, lon_rad, alt_m)."""
    with path.open(newline="") as f:
        for row in csv.DictReader(f):
            t = int(row["time_us"])
            if row["kind"] == "imu":
                mag = tuple(_f(row[c]) for c in ("mx", "my", "mz"))
                yield ImuSample(t, tuple(float(row[c]) for c in ("gx", "gy", "gz")),
                                tuple(float(row[c]) for c in ("ax", "ay", "az")),
                                mag_b=mag if None not in mag else None)
            elif row["kind"] == "gnss":
                vn, ve = _f(row["vn"]), _f(row["ve"])
                yield GnssFix(t, int(row["fix"]), math.radians(float(row["lat_deg"])),
                              math.radians(float(row["lon_deg"])), float(row["alt_m"]),
                              (vn, ve) if vn is not None and ve is not None else None, _f(row["vd"]),
                              h_acc_m=_f(row["h_acc"]), v_acc_m=_f(row["v_acc"]), vel_acc_m_s=_f(row["vel_acc"]))
            elif row["kind"] == "truth":
                yield ("truth", t, math.radians(float(row["lat_deg"])), math.radians(float(row["lon_deg"])),
                       float(row["alt_m"]))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("csv", nargs="?", help="samples (default: write flight.csv from the emitter)")
    ap.add_argument("--seconds", type=float, default=60.0, help="length of the emitter's CSV")
    ap.add_argument("--every", type=float, default=5.0, help="print a solution every S seconds")
    args = ap.parse_args(argv)
    path = Path(args.csv) if args.csv else Path("flight.csv")
    if not args.csv:
        print(f"wrote {path}: {write_csv_from_emitter(path, args.seconds)} samples from the emitter")

    nav = Navigator(FilterConfig.from_mapping({"gps": {"latency_s": 0.0}}))
    sol, next_print, errors, truths = None, None, [], []
    print(f"{'time s':>8} {'mode':<10} {'lat deg':>12} {'lon deg':>12} {'alt m':>8} {'sigma N/E m':>12} {'err m':>6}")
    for s in read_csv(path):
        if isinstance(s, ImuSample):
            sol = nav.add_imu(s) or sol
        elif isinstance(s, GnssFix):
            nav.add_gnss(s)
        else:
            _, t, lat, lon, alt = s
            truths = [*truths[-1:], (t, (lat, lon, alt))]
            if sol is None or sol.mode not in (NavMode.AIDED, NavMode.PREDICTION):
                continue
            # the solution of the last IMU epoch, against the truth interpolated to it
            e = error_at(sol.time_us, (sol.lat_rad, sol.lon_rad, sol.alt_m), [u for u, _ in truths],
                         [p for _, p in truths], [(0.0, 0.0, 0.0)] * len(truths))
            if e is None:
                continue
            err = math.hypot(e[0][0], e[0][1])
            errors.append(err)
            if next_print is None or t >= next_print:
                next_print = t + int(args.every * 1e6)
                print(f"{t / 1e6:8.2f} {sol.mode.name:<10} {math.degrees(sol.lat_rad):12.7f} "
                      f"{math.degrees(sol.lon_rad):12.7f} {sol.alt_m:8.2f} "
                      f"{sol.pos_sigma_m[0]:5.2f}/{sol.pos_sigma_m[1]:<6.2f} {err:6.2f}")
    if sol is None:
        print("no solution: the filter never aligned (too few samples?)", file=sys.stderr)
        return 1
    st = nav.status()
    print(f"fixes accepted {st.fixes_accepted}, rejected {st.fixes_rejected}; rejected samples: "
          f"{dict(nav.rejected) or 'none'}")
    if errors:
        rms = math.sqrt(sum(e * e for e in errors) / len(errors))
        print(f"horizontal error against the truth: RMS {rms:.2f} m over {len(errors)} epochs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
