"""Benchmarks: ``navsvc bench paper|scenarios|speed|log|real|batch|soak|live|smooth|spoof|simreal|fuzz|fromlog|hostile``. Each prints
a table and can write JSON."""

from __future__ import annotations

# what each benchmark measures, for ``navsvc bench --help`` (each module's docstring says how)
BENCHMARKS = {
    "paper": "Table 1 of the seed paper side by side, both error models (--seeds per row, default 20)",
    "scenarios": "a scorecard per emitter scenario: RMS, CEP, outage ends, NEES (--seeds each, default 5; "
                 "--profile)",
    "speed": "replay throughput against a pymavlink + filterpy pipeline, and memory over an hour",
    "log": "what logging costs a live run, per chunk compression, and its longest hold-up",
    "real": "every real dataset in the shared data through the live path, against its reference (--set)",
    "batch": "navsvc batch on 1, 2 and every core of a local Ray cluster: speed-up and efficiency (--data)",
    "soak": "a long survey at full speed: memory and NEES drift (--hours, default 24)",
    "live": "navsvc run on loopback UDP: RAW_IMU -> LOCAL_POSITION_NED latency against a bare echo, "
            "--repeats times (default 5), the worst repeat and where its stalls fell",
    "smooth": "replay and replay --smooth of a 400 Hz survey: peak memory and time (--hours, default 1)",
    "spoof": "GNSS attacks on the emitter and real logs: detection, time to detect, error against the same "
             "outage; false alarms per clean dataset",
    "simreal": "each real dataset's trajectory flown by the emitter with its calibrated profile: sim against real",
    "fromlog": "each shared ULog with GPS and two ArduPilot logs flown live (sim --from into navsvc run over "
               "UDP) against their replay: live / replay of the RMS against the log's reference",
    "hostile": "issue 27's probes over loopback UDP against navsvc run: floods, bursts, early stamps, hostile "
               "parameters and commands, a 60 s silence, MAVProxy pulling the IMU down, kill -9 (--only, --repeats)",
    "fuzz": "damaged copies of every log kind through replay, convert and report: each ends cleanly or in one "
            "line (--cases, default 10,000; --workers)",
}
