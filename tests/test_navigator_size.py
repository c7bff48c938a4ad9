"""The Navigator's size budget (issue 25): its module at most 400 lines, the state and the loop.

Every other concept of the navigator is a part (a class the Navigator is made of) in a module of
its own, whose docstring states what it owns and which of the navigator's state it writes; a part
has a budget too, so that the navigator's growth goes into a new concept's module rather than
into the largest part. What each part assigns of the navigator's attributes (``self.x = ``,
``self.x += ``, ``self.x[i] = ``) is held to :data:`PART_WRITES`: a part that starts writing
another attribute changes its contract, and says so here and in its docstring.
"""

import ast
import inspect
from pathlib import Path

from navsvc.navigator import Navigator

PKG = Path(__file__).resolve().parents[1] / "navsvc"
NAVIGATOR_LINES = 400
PART_LINES = 250  # a part's class, from ``class`` to its last line
PART_WRITES = {
    "ImuIntake": {"_backward", "_last_cov_us", "_last_gyro", "_last_imu_us", "_run_last", "_run_why", "mode",
                  "rejected", "run_states"},
    "FixUpdate": {"_last_report", "fixes_accepted", "fixes_rejected", "mode", "rejected"},
    "FixResets": {"mode", "resets"},
    "InsStart": {"_last_cov_us", "_last_imu_us", "_year", "ins", "kf", "mode", "noise_at_rest", "origin", "rejected"},
    "NavOutputs": {"_events", "_frame"},
}


def _parts() -> list[type]:
    return [c for c in Navigator.__mro__[1:] if c.__module__.startswith("navsvc.")]


def test_the_navigator_module_is_within_its_budget():
    n = len((PKG / "navigator.py").read_text().splitlines())
    assert n <= NAVIGATOR_LINES, f"navsvc/navigator.py is {n} lines (budget {NAVIGATOR_LINES})"


def test_each_part_is_in_its_own_module_with_its_contract():
    parts = _parts()
    assert parts, "the Navigator has no parts"
    modules = [c.__module__ for c in parts]
    assert len(set(modules)) == len(modules), f"two parts in one module: {modules}"
    for c in parts:
        assert c.__module__ != "navsvc.navigator"
        doc = inspect.getmodule(c).__doc__ or ""
        assert c.__name__ in doc and "navigator" in doc.lower(), f"{c.__module__}: no docstring naming the part"


def _class_node(c: type) -> ast.ClassDef:
    tree = ast.parse(Path(inspect.getsourcefile(c)).read_text())
    return next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == c.__name__)


def assigned(node: ast.AST) -> set[str]:
    """The attributes of ``self`` that ``node`` assigns, augments or assigns an item of."""
    out = set()
    for n in ast.walk(node):
        targets = n.targets if isinstance(n, ast.Assign) else [n.target] \
            if isinstance(n, (ast.AugAssign, ast.AnnAssign)) else []
        for t in targets:
            for e in t.elts if isinstance(t, ast.Tuple) else [t]:
                while isinstance(e, ast.Subscript):
                    e = e.value
                if isinstance(e, ast.Attribute) and isinstance(e.value, ast.Name) and e.value.id == "self":
                    out.add(e.attr)
    return out


def test_each_part_is_within_its_budget():
    over = {}
    for c in _parts():
        node = _class_node(c)
        lines = node.end_lineno - node.lineno + 1
        if lines > PART_LINES:
            over[c.__qualname__] = lines
    assert not over, f"parts over {PART_LINES} lines: {over}"


def test_no_method_is_defined_twice_among_the_parts():
    seen: dict[str, str] = {}
    twice = {}
    for c in [Navigator, *_parts()]:
        for name, v in vars(c).items():
            if callable(v) or isinstance(v, property):
                if name in seen and not name.startswith("__"):
                    twice[name] = (seen[name], c.__name__)
                seen.setdefault(name, c.__name__)
    assert not twice, f"methods defined in two parts (one hides the other): {twice}"


def test_each_part_writes_what_its_contract_says():
    parts = {c.__name__: c for c in _parts()}
    assert set(parts) == set(PART_WRITES), f"parts {sorted(parts)}, contracts {sorted(PART_WRITES)}"
    writes = {name: assigned(_class_node(c)) for name, c in parts.items()}
    off = {name: (sorted(w - PART_WRITES[name]), sorted(PART_WRITES[name] - w))
           for name, w in writes.items() if w != PART_WRITES[name]}
    assert not off, f"writes not in the contract, and listed but not written: {off}"


def test_the_check_sees_a_write():
    tree = ast.parse("class C:\n    def f(self):\n        self.a = 1\n        self.b += 1\n"
                     "        self.c[0] = 2\n        self.d, x = 1, 2\n        y = self.e\n        self.f.g = 3\n")
    assert assigned(tree) == {"a", "b", "c", "d"}
