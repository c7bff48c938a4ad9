"""The Navigator's size budget (issue 25): its module at most 400 lines, the state and the loop.

Every other concept of the navigator is a part (a class the Navigator is made of) in a module of
its own, whose docstring states what it owns and which of the navigator's state it writes; a part
has a budget too, so that the navigator's growth goes into a new concept's module rather than
into the largest part.
"""

import ast
import inspect
from pathlib import Path

from navsvc.navigator import Navigator

PKG = Path(__file__).resolve().parents[1] / "navsvc"
NAVIGATOR_LINES = 400
PART_LINES = 250  # a part's class, from ``class`` to its last line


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


def test_each_part_is_within_its_budget():
    over = {}
    for c in _parts():
        tree = ast.parse(Path(inspect.getsourcefile(c)).read_text())
        node = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == c.__name__)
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
