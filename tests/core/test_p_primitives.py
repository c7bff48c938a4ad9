"""``P`` (and ``x``) of the error-state filter change only through its primitives.

Every assignment in ``navsvc/`` whose target is a filter's ``P`` or ``x`` (``kf.P[...] = ``,
``self.kf.x[i] *= ``, ``kf.P = ``) must be inside :class:`navsvc.kalman.ErrorStateKalman`: a
reset's covariance is then stated once, there (issue 25: 25 such writes were in the navigator).
"""

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[2] / "navsvc"
# the filter itself; and bench speed's reference pipeline, whose ``kf`` is filterpy's KalmanFilter
NOT_HELD = {"kalman.py", "bench/speed.py"}


def _writes(tree: ast.AST) -> list[int]:
    """Lines that assign to ``<...>kf.P`` or ``<...>kf.x`` (or an item or slice of them)."""
    out = []
    for node in ast.walk(tree):
        targets = node.targets if isinstance(node, ast.Assign) else [node.target] \
            if isinstance(node, (ast.AugAssign, ast.AnnAssign)) else []
        for t in targets:
            while isinstance(t, ast.Subscript):
                t = t.value
            if isinstance(t, ast.Attribute) and t.attr in ("P", "x"):
                base = t.value
                name = base.attr if isinstance(base, ast.Attribute) else getattr(base, "id", "")
                if name == "kf":
                    out.append(node.lineno)
    return out


def test_no_filter_state_written_outside_the_filter():
    found = {}
    for path in sorted(PKG.rglob("*.py")):
        if path.relative_to(PKG).as_posix() in NOT_HELD:
            continue
        lines = _writes(ast.parse(path.read_text()))
        if lines:
            found[path.relative_to(PKG).as_posix()] = lines
    assert not found, f"writes to kf.P / kf.x outside ErrorStateKalman: {found}"


def test_the_check_sees_a_write():
    tree = ast.parse("kf.P[i, :] = 0.0\nself.kf.x[3] *= 2\nkf.P += q\nc.P[i] = P\ny = kf.P[0, 0]\n")
    assert _writes(tree) == [1, 2, 3]
