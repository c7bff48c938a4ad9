"""No function in ``navsvc/`` over 60 lines, so that each reads as one step.

A function's length is its lines from ``def`` to its last line, docstring included. The
estimator's files still being restructured (issue 25) are left out whole; the functions still
over the limit are listed with their length today, so the list can only shrink: a listed
function may not grow, and one that has come under the limit must leave it.
"""

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "navsvc"
LIMIT = 60
# the estimator's files still under restructuring (issue 25): the GNSS model trial and scatter
ESTIMATOR = {"gnss_scatter.py", "model_trial.py"}
# over the limit today: file:function -> its length now (shorten, then remove the row)
OVER = {
    "strapdown.py:_step": 98,
    "error_models.py:_full_propagate": 74,
    "io/mcapread.py:_iter": 64,
    "bench/live.py:play": 64,
    "bench/speed.py:time_straightforward": 61,
}


def lengths(root: Path = PKG) -> dict[str, int]:
    """``file:function`` -> lines, for every function (methods and nested ones too) of every
    module under ``root``; the longest where one name occurs twice in a file."""
    out: dict[str, int] = {}
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root).as_posix()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                key = f"{rel}:{node.name}"
                out[key] = max(out.get(key, 0), node.end_lineno - node.lineno + 1)
    return out


def _held(key: str) -> bool:
    return key.split(":")[0] not in ESTIMATOR


def test_no_function_over_the_limit_but_the_listed_ones():
    found = {k: n for k, n in lengths().items() if n > LIMIT and _held(k)}
    new = {k: n for k, n in found.items() if k not in OVER}
    grown = {k: (n, OVER[k]) for k, n in found.items() if k in OVER and n > OVER[k]}
    assert not new, f"functions over {LIMIT} lines: {new}"
    assert not grown, f"listed functions grown (now, listed): {grown}"


def test_the_list_only_shrinks():
    now = lengths()
    stale = {k: now.get(k) for k in OVER if now.get(k, 0) <= LIMIT}
    assert not stale, f"under {LIMIT} lines now (or gone): remove them from OVER: {stale}"
    shorter = {k: (now[k], n) for k, n in OVER.items() if LIMIT < now.get(k, 0) < n}
    assert not shorter, f"shorter now (now, listed): write the new length in OVER: {shorter}"


def test_the_count_sees_a_long_function(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "m.py").write_text("class C:\n    def f(self):\n" + "        x = 1\n" * 70 + "\n"
                                           "def g():\n    pass\n")
    assert lengths(tmp_path) == {"sub/m.py:f": 71, "sub/m.py:g": 2}
