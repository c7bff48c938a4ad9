"""The kernels a live run uses are all compiled (or loaded) by warm_up, before any link opens:
afterwards a live pipeline on the emitter's flight compiles or loads nothing (on a fresh install
each compile was a stall of seconds, at alignment). In a fresh interpreter, so that no other test
has loaded them first."""

import json
import subprocess
import sys

SCRIPT = """
import json, sys
from numba.core.registry import CPUDispatcher
from navsvc.service import Pipeline, load_config, sim_frames
from navsvc.warmup import warm_up

def overloads():
    return {f"{m}.{k}": len(v.overloads) for m, mod in list(sys.modules.items()) if m.startswith("navsvc")
            for k, v in vars(mod).items() if isinstance(v, CPUDispatcher)}

config = load_config(None, sys.argv[2:])
mode = warm_up(config.filter).name if sys.argv[1] == "warm" else "none"
before = overloads()
pipe = Pipeline(config, None, lambda f: None)
frames, _ = sim_frames("survey", 2)
t0 = None
for t, frame in frames:
    pipe.feed(frame)  # frame by frame, as a live link delivers
    t0 = t if t0 is None else t0
    if t - t0 > 15_000_000:
        break
print(json.dumps({"mode": mode, "nav": pipe.nav.mode.name, "before": before, "after": overloads()}))
"""


def _run(*args):
    out = subprocess.run([sys.executable, "-c", SCRIPT, *args], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.splitlines()[-1])


def test_after_warm_up_a_live_run_compiles_nothing():
    r = _run("warm")
    assert r["mode"] == r["nav"] == "AIDED"
    assert r["after"] == r["before"]


def test_without_it_the_run_would_load_kernels_midway():
    r = _run("cold")
    assert r["after"] != r["before"]  # what the test above would see if warm_up did nothing
