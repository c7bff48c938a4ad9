"""docs/benchmarks.md, rendered from the benches' JSON, so that no table in it is typed by hand.

Each bench's JSON (``navsvc bench NAME --json FILE``) is kept in ``docs/bench/NAME.json``,
wrapped with the commit and the date it was made at::

    python docs/tables.py add real /tmp/real.json [--commit REV] [--date YYYY-MM-DD] [--note TEXT]
    python docs/tables.py            # write docs/benchmarks.md from docs/bench/*.json
    python docs/tables.py --check    # exit 1 when docs/benchmarks.md is not what they render

``add`` takes the commit from ``git rev-parse --short HEAD`` and the date from today (UTC)
unless told: pass ``--commit`` when the bench ran at another commit than the one checked out.
A file under ``docs/bench/`` whose name is not a known bench is rendered as a list of its
top-level figures, so a new bench shows up before it gets a table of its own.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import subprocess
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS.parent))  # this checkout's navsvc, whatever is installed

from navsvc.bench.table import fmt as bench_fmt  # noqa: E402  (after the path it comes from)

BENCH_DIR = DOCS / "bench"
OUT = DOCS / "benchmarks.md"

# the order of the sections, and the command that makes each bench's JSON
COMMANDS = {
    "paper": "navsvc bench paper --json FILE",
    "real": "navsvc bench real --json FILE",
    "scenarios": "navsvc bench scenarios --quick --json FILE",
    "scenarios-mm": "navsvc bench scenarios --profile consumer-model-matched --quick --json FILE",
    "speed": "navsvc bench speed --quick --json FILE",
    "log": "navsvc bench log --quick --json FILE",
    "live": "navsvc bench live --quick --json FILE",
    "soak": "navsvc bench soak --hours 1 --json FILE",
    "batch": "navsvc bench batch --json FILE",
}


def fmt(v) -> str:
    """As the benches print a figure (:func:`navsvc.bench.table.fmt`); ``-`` for a missing or NaN one."""
    if v is None or isinstance(v, float) and math.isnan(v):
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (list, tuple)):
        return "/".join(fmt(x) for x in v)
    return bench_fmt(v)


def table(headers: list[str], rows: list[list]) -> list[str]:
    out = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    out += ["| " + " | ".join(fmt(c) for c in r) + " |" for r in rows]
    return out


# ---------------------------------------------------------------------------- one renderer per bench

def render_paper(r: dict) -> list[str]:
    rows, ins_dev, worst = [], 0.0, (0.0, "")
    for x in r["rows"]:
        ratio = [a / b for a, b in zip(x["ins_gps_rms_m"], x["paper_ins_gps_rms_m"])]
        ins_dev = max(ins_dev, *(abs(a / b - 1.0) for a, b in zip(x["ins_rms_m"], x["paper_ins_rms_m"])))
        if x["model"] == "full":
            for axis, q in zip("xy", ratio):
                if q > worst[0]:
                    worst = (q, f"{x['sensor_error']} {x['gps_hz']} Hz, {axis}")
        rows.append([x["sensor_error"], x["gps_hz"], x["model"], x["ins_rms_m"], x["paper_ins_rms_m"],
                     x["ins_gps_rms_m"], x["paper_ins_gps_rms_m"], ratio])
    return [f"{r['seeds']} seeds. RMS position error over the whole 25.8 s run, x = north, y = east, m. "
            "`paper` is the paper's error model (1)-(5) in its cascade scheme, `full` the 15-state model "
            "in the feedback scheme; both start at the true state. The INS-only column depends only on the "
            "reconstructed trajectory.", "",
            *table(["sensor error", "GPS Hz", "model", "INS x/y", "paper's INS x/y", "INS/GPS x/y",
                    "paper's INS/GPS x/y", "INS/GPS / paper's x/y"], rows), "",
            f"- INS-only against the paper's: at most {100 * ins_dev:.1f} % apart (target 10 %).",
            f"- `full` INS/GPS against the paper's: at most {worst[0]:.3f}x, on {worst[1]} (target 0.25x)."]


REAL_COLUMNS = [("dataset", "dataset"), ("split", "split"), ("told", "told"), ("outage_s", "outage s"),
                ("h_rms_aided_m", "aided RMS m"), ("peer_h_rms_aided_m", "EKF3 m"), ("x_peer", "x EKF3"),
                ("x_told", "x told"), ("gnss_model", "GNSS model"), ("outage_end_median_m", "end median m"),
                ("outage_end_max_m", "end max m"), ("end_inside_3sigma_frac", "share of ends in 3σ"),
                ("reacquire_max_s", "reacquire s"), ("resets", "resets"),
                ("good_fixes_rejected_frac", "share rejected"), ("nis_mean_per_dof", "NIS/dof"),
                ("peer_nis_mean_per_dof", "EKF3 NIS/dof"), ("n_ref", "epochs")]


def render_real(r: dict) -> list[str]:
    rows = r["rows"]
    out = ["Every dataset streamed as a vehicle sends it (pymavlink's encoder makes HIGHRES_IMU, GPS_RAW_INT "
           "with h_acc/v_acc/vel_acc and the fix type, RTK fixed 6, float 5, else 3, and a HEARTBEAT a second; "
           "each frame goes alone into `Pipeline.feed`), with default settings plus what a live run reads from "
           "the vehicle's parameters (listed below). Each runs with all GPS (outage 0) and with GPS withheld "
           "(the column is the seconds withheld in all): 20 s every 60 s after the first minute while 10 s of "
           "GPS follow on the long logs (60-80 s and 120-140 s), one window of min(20 s, a third of the length) "
           "mid-way on the short ones (00000004: 29-49 s; the walk: 60-80 s; the car minute: 20-40 s; "
           "00000003: 3.5-7.0 s; at 11 s it is too short to score the aided error). The car's pose is its "
           "camera's (the lever arm ignored) and its magnetometer is not sent. Scored against the reference (SIM truth, the RTK-fixed epochs, "
           "comma's `global_pose`; the PX4 log has no truth and is scored against EKF2) at its epochs, after "
           "the first 10 s from alignment, outside the outages and where the solution then was aided. "
           "EKF3 is the ArduPilot logs' own estimator (`XKF1`, core 0) on the same epochs; its NIS is from "
           "its `XKF4` test ratios (an upper end: the log keeps their square root to 0.01). A share "
           "of 1 is all of them.", "",
           *table([h for _, h in REAL_COLUMNS],
                  [[x.get(k) if k != "told" else ("blind" if x.get("blind") else "told") for k, _ in REAL_COLUMNS]
                   for x in rows])]
    if r.get("families"):
        out += ["", "By family, split and told/blind (a blind row: a live vehicle that answers no parameter): the "
                "median and worst ratio to the autopilot's estimate and to the told row.", "",
                *table(["family", "split", "told", "rows", "x EKF median", "x EKF worst", "x told median",
                        "x told worst", "end x told median"],
                       [[f["family"], f["split"], "blind" if f["blind"] else "told", f["rows"], f["x_peer_median"],
                         f["x_peer_worst"], f["x_told_median"], f["x_told_worst"], f["x_told_end_median"]]
                        for f in r["families"]])]
    fits = [x for x in rows if x.get("time_fit")]
    if fits:
        out += ["", "How much of it is timing: each track moved in time (within 100 ms, 5 ms steps) to fit "
                "the reference best on the same epochs; a negative shift is a track that runs late.", "",
                *table(["dataset", "navsvc m", "fits at ms", "then m", "EKF3 m", "EKF3 fits at ms", "EKF3 then m"],
                       [[x["dataset"], x["h_rms_aided_m"], x["time_fit"]["shift_ms"], x["time_fit"]["h_rms_m"],
                         x.get("peer_h_rms_aided_m"), (x.get("peer_time_fit") or {}).get("shift_ms"),
                         (x.get("peer_time_fit") or {}).get("h_rms_m")] for x in fits])]
    by_row = [x for x in rows if x.get("nis_mean_by_row") and x["outage_s"] == 0]
    if by_row:
        keys = sorted({k for x in by_row for k in x["nis_mean_by_row"]})
        out += ["", "NIS by innovation row, all GPS:", "",
                *table(["dataset", *keys], [[x["dataset"], *(x["nis_mean_by_row"].get(k) for k in keys)]
                                             for x in by_row])]
    out += ["", "Settings each dataset ran with (the vehicle's parameters, as a live run reads them):", ""]
    out += [f"- {x['dataset']}: {x['settings'] or 'defaults'}" for x in rows if x["outage_s"] == 0]
    out += ["", "Targets (issue 12):", ""]
    out += [f"- {'met' if t['met'] else 'NOT MET' if t['met'] is False else 'n/a'}: {t['target']} ({t['detail']})"
            for t in r.get("targets", [])]
    if r.get("targets_24"):
        out += ["", "Targets (issue 24):", ""]
        out += [f"- {'met' if t['met'] else 'NOT MET' if t['met'] is False else 'n/a'}: {t['target']} "
                f"({t['detail']})" for t in r["targets_24"]]
    out += [f"- not run: {n}" for n in r.get("not_run", [])]
    return out


SCENARIO_COLUMNS = [("scenario", "scenario"), ("h_rms_m", "h RMS m"), ("v_rms_m", "v RMS m"), ("cep50_m", "CEP50 m"),
                    ("cep95_m", "CEP95 m"), ("h_max_m", "h max m"), ("outages", "outages"),
                    ("outage_end_median_m", "outage-end median m"), ("outage_end_in_3sigma_pct", "ends in 3σ %"),
                    ("aided_after_max_s", "aided again s"), ("rejected_good_pct", "good fixes rejected %"),
                    ("resets", "resets"), ("nees6_mean", "NEES (6 dof)")]


def render_scenarios(r: dict) -> list[str]:
    runs = "240 s runs (`--quick`)" if r.get("quick") else "full-length runs"
    return [f"`{r['profile']}` sensors, {r['seeds']} seeds, {runs}; the figures are means over the seeds. "
            "The filter is told what an operator would tell it (the receiver's error budget, lever arm, the "
            "latency it states, the vehicle), not the sensors' hidden errors. \"aided again\" is the longest "
            "time from an outage's end to the first fused fix.", "",
            *table([h for _, h in SCENARIO_COLUMNS] + ["glitched fixes rejected", "glitch recovered s"],
                   [[x.get(k) for k, _ in SCENARIO_COLUMNS] + _glitch(x) for x in r["rows"]])]


def _glitch(x: dict) -> list:
    n = x.get("fixes_in_glitch") or 0.0
    return [f"{x['rejected_in_glitch']:.0f} of {n:.0f}" if n else None, x.get("glitch_recovery_s") if n else None]


def render_speed(r: dict) -> list[str]:
    st, n = r["stage_us_per_imu"], r["imu_messages"]
    total = r["navsvc_s"] / n * 1e6
    return [f"A {r['log_minutes']:g}-minute `survey` log (IMU 200 Hz, GPS 5 Hz, truth 10 Hz) replayed end to end "
            "on one core, best of 3, each pipeline interleaved with the other: MCAP read, decode, filter, and "
            "the solution at 50 Hz written to MCAP with the rest of a replay's log. The straightforward "
            "pipeline (mcap's reader, pymavlink's `parse_buffer`, a 15-state filterpy predict per IMU "
            "sample, `json.dumps`) does far less and writes only the solution.", "",
            *table(["pipeline", "IMU messages", "seconds", "IMU messages/s", "ratio"],
                   [["navsvc replay", n, r["navsvc_s"], r["navsvc_imu_msgs_per_s"], r["ratio"]],
                    ["straightforward", n, r["straightforward_s"], r["straightforward_imu_msgs_per_s"], 1.0]]),
            "", "Where navsvc's time goes, µs per IMU message:", "",
            *table(["read MCAP", "decode + filter + outputs", "MCAP logging", "total"],
                   [[st["read"], st["read+pipeline"] - st["read"], total - st["read+pipeline"], total]]),
            "", f"Peak memory replaying a {r['memory_log_minutes']:g}-minute {r['memory_imu_hz']} Hz log "
            f"({fmt(r['memory_imu_messages'])} IMU messages): {r['peak_rss_mb']:.0f} MB. Targets: ≥ 100,000 IMU "
            "messages/s, ≥ 5x the straightforward pipeline, < 300 MB for 1 h at 400 Hz."]


def render_log(r: dict) -> list[str]:
    rows = [[x["compression"], x["mb_per_min"], x["realtime_factor"], x["chunk_closes"],
             [x["close_wall_ms"][k] for k in ("median", "p99", "max")],
             [x["close_cpu_ms"][k] for k in ("median", "p99", "max")],
             [x["feed_us"][k] for k in ("median", "p99.9", "max")]] for x in r["results"]]
    return [f"The live run's pipeline and log (`navsvc run`'s defaults), a {r['minutes']:g}-minute survey fed one "
            "frame at a time as fast as it goes, for each chunk compression. A chunk close holds the loop "
            f"up; the target is {r['target_close_ms']:g} ms.", "",
            *table(["compression", "MB per minute", "x real time", "chunk closes", "close ms median/p99/max (wall)",
                    "close ms (CPU)", "frame µs median/p99.9/max"], rows)]


def render_live(r: dict) -> list[str]:
    lat = [["navsvc, RAW_IMU at 400 Hz to the LOCAL_POSITION_NED it causes", ""], ["the same, without its log", "nolog_"],
           ["the default outputs (50 Hz)", "default_"], ["pymavlink echo (the floor)", "echo"]]
    rows = []
    for label, key in lat:
        pre = "echo_" if key == "echo" else f"latency_{key}"
        rows.append([label, r[f"{pre}p50_ms"], r[f"{pre}p99_ms"], r[f"{pre}max_ms"], r[f"{pre}samples"]])
    rates = [[run["rate_hz"], run["sent"], run["received"], run["lost"], run["rejected"], log]
             for log, key in (("with", "rate_runs"), ("without", "rate_runs_nolog")) for run in r[key]]
    return ["navsvc on a loopback UDP link against a vehicle streaming RAW_IMU, beside a bare pymavlink echo "
            "on the same link (whose latency is the machine's wake-up time).", "",
            *table(["path", "p50 ms", "p99 ms", "max ms", "samples"], rows), "",
            f"CPU at 400 Hz, % of one core: {fmt(r['cpu_pct_400hz'])} with the default outputs "
            f"({fmt(r['naps_400hz'])} naps), {fmt(r['cpu_pct_400hz_every_sample'])} with a LOCAL_POSITION_NED per "
            f"sample, {fmt(r['cpu_pct_400hz_every_sample_nolog'])} that without the log. Requests (the origin to its "
            f"COMMAND_ACK, {r['requests_n']}): p50 {fmt(r['request_p50_ms'])} ms, max {fmt(r['request_max_ms'])} ms. "
            f"Highest rate held for {fmt(r['rate_seconds'])} s with no loss: {fmt(r['max_rate_hz'])} Hz with the log, "
            f"{fmt(r['max_rate_hz_nolog'])} Hz without. Targets: p99 ≤ 1 ms and ≤ 2x the echo's, CPU ≤ 10 %, "
            "≥ 5 kHz held, requests answered within 100 ms.", "",
            *table(["rate Hz", "sent", "received", "lost", "rejected", "log"], rates)]


def render_smooth(r: dict) -> list[str]:
    rows = [[x["run"], x["wall_s"], x["cpu_s"], x["max_rss_mb"], x.get("epochs", ""), x.get("checkpoint_mb", "")]
            for x in r["runs"]]
    return [f"`replay` and `replay --smooth` of the emitter's survey, {r['hours']:g} h with its IMU at {r['imu_hz']} Hz, "
            f"each in its own process, {r['pairs']} pair(s) in turn. Targets: the smoothed run under "
            f"{r['target_mb']:g} MB and at most {r['target_ratio']:g}x the replay's time.", "",
            *table(["run", "wall s", "CPU s", "peak MB", "epochs", "checkpoints MB"], rows), "",
            f"replay --smooth / replay: {fmt(r['ratio_cpu'])}x CPU, {fmt(r['ratio_wall'])}x wall; memory "
            f"{'met' if r['memory_met'] else 'not met'}, time {'met' if r['time_met'] else 'not met'}."]


def render_figures(r: dict) -> list[str]:
    """A bench without a table of its own here: its top-level figures, one a line."""
    out = []
    for k, v in r.items():
        if isinstance(v, dict):
            out += [f"- {k}: " + ", ".join(f"{a} {fmt(b)}" for a, b in v.items() if not isinstance(b, (dict, list)))]
        elif not isinstance(v, list):
            out += [f"- {k}: {fmt(v)}"]
    return out


TITLES = {"paper": ("The paper's Table 1", render_paper), "real": ("Real data", render_real),
          "scenarios": ("Scenarios, realistic sensors", render_scenarios),
          "scenarios-mm": ("Scenarios, model-matched sensors", render_scenarios),
          "speed": ("Speed and memory", render_speed), "log": ("Logging in a live run", render_log),
          "live": ("On a live link", render_live), "smooth": ("Smoothing a long log", render_smooth)}


def render(bench_dir: Path = BENCH_DIR) -> str:
    kept = {p.stem: json.loads(p.read_text()) for p in sorted(bench_dir.glob("*.json"))}
    order = [n for n in COMMANDS if n in kept] + sorted(n for n in kept if n not in COMMANDS)
    out = ["# Benchmarks", "",
           "Generated by `python docs/tables.py` from the benches' JSON in `docs/bench/`: do not edit by hand. "
           "To refresh a table, run its command (below each title) with `--json /tmp/F.json`, then "
           "`python docs/tables.py add NAME /tmp/F.json` and `python docs/tables.py`. CHANGELOG.md keeps the "
           "figures of earlier runs. Timed figures depend on the machine and its load (2 shared cores here): "
           "compare ratios within one run, not across tables.", ""]
    for name in order:
        k = kept[name]
        title, fn = TITLES.get(name, (f"`bench {name}`", render_figures))
        out += [f"## {title}", "",
                f"`{k['command']}`, at commit {k['commit']} on {k['date']}." + (f" {k['note']}" if k.get("note") else ""),
                "", *fn(k["result"]), ""]
    missing = [n for n in COMMANDS if n not in kept]
    if missing:
        out += ["## Not in this file", "", "Run and `add` these to have their tables here:", ""]
        out += [f"- `{COMMANDS[n]}`" for n in missing]
        out += [""]
    return "\n".join(out)


def add(name: str, path: str, commit: str | None, date: str | None, note: str | None) -> None:
    result = json.loads(Path(path).read_text())
    if commit is None:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                                cwd=DOCS, check=True).stdout.strip()
    if date is None:
        date = datetime.datetime.now(datetime.timezone.utc).date().isoformat()
    kept = {"bench": name, "command": COMMANDS.get(name, f"navsvc bench {name} --json FILE"), "commit": commit,
            "date": date, "result": result}
    if note:
        kept["note"] = note
    BENCH_DIR.mkdir(exist_ok=True)
    (BENCH_DIR / f"{name}.json").write_text(json.dumps(kept, indent=1) + "\n")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="docs/tables.py", description="docs/benchmarks.md from the benches' JSON")
    p.add_argument("--check", action="store_true", help="exit 1 if docs/benchmarks.md is not what the JSON renders")
    sub = p.add_subparsers(dest="cmd")
    a = sub.add_parser("add", help="keep a bench's JSON in docs/bench/NAME.json with its commit and date")
    a.add_argument("name")
    a.add_argument("json")
    a.add_argument("--commit")
    a.add_argument("--date")
    a.add_argument("--note", help="what else the reader must know (the machine's load, ...)")
    args = p.parse_args(argv)
    if args.cmd == "add":
        add(args.name, args.json, args.commit, args.date, args.note)
    text = render()
    if args.check:
        if not OUT.exists() or OUT.read_text() != text:
            print("docs/benchmarks.md is not what docs/bench/*.json render: run python docs/tables.py", file=sys.stderr)
            return 1
        return 0
    OUT.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
