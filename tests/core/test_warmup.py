"""The kernels a live run uses are all compiled (or loaded) by warm_up, before any link opens:
afterwards a live pipeline on the emitter's flight compiles or loads nothing (on a fresh install
each compile was a stall of seconds, at alignment). In a fresh interpreter, so that no other test
has loaded them first."""

import json
import os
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


def test_a_first_run_on_an_empty_cache_navigates_at_once_on_plain_python(tmp_path):
    # GIVEN numba's cache empty (a fresh install) WHEN navsvc runs 3 s of the emitter's survey
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    out = subprocess.run([sys.executable, "-m", "navsvc", "run", "--duration", "3", "--fast", "--no-log"],
                         capture_output=True, text=True, env=env, timeout=300, cwd=tmp_path)
    # THEN it navigated (aided) without waiting for the compile, which it said was going on
    assert out.returncode == 0, out.stderr
    assert "compiling the filter's kernels in the background" in out.stderr
    assert "kernels compiled in the background" not in out.stderr  # (minutes of CPU: not in 3 s)
    assert "time in mode: aided" in out.stdout


def test_the_background_compile_puts_the_compiled_kernels_in_place(capsys):
    # GIVEN kernels the child finds in the cache (this session's) WHEN compiled in the background
    from navsvc import jitswap
    from navsvc.filter import FilterConfig
    from navsvc.warmup import compile_in_background
    kernels = jitswap.dispatchers()
    said = []
    bg = compile_in_background(FilterConfig(), said.append)
    try:
        import navsvc.strapdown
        assert navsvc.strapdown.integrate is kernels["navsvc.strapdown.integrate"].py_func  # meanwhile
        assert bg.wait(240)
    finally:
        bg.close()
    # THEN the dispatchers are back, loaded with what the child compiled, and it was said
    assert bg.failed is None and bg.done_s is not None
    assert jitswap.dispatchers() == kernels
    assert kernels["navsvc.strapdown.integrate_one"].signatures and kernels["navsvc.io.framing.frame_at"].signatures
    assert len(said) == 1 and said[0].startswith("navsvc: kernels compiled in the background in")
