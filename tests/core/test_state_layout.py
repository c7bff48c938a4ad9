"""One named state layout (issue 25): the error state's indices are written once, in
:mod:`navsvc.state_layout`, and every model is the layout (with its tail) or a view of it.

The check that no second layout appears reads the estimator's source: outside
``state_layout.py`` no module may bind a name to a ``slice`` of numbers, unpack a ``range`` into
state indices, or hold a tuple naming the layout's errors.
"""

import ast
from pathlib import Path

import numpy as np
import pytest

from navsvc import state_layout as sl
from navsvc.error_models import FullModel, Noise, PaperModel

PKG = Path(__file__).resolve().parents[2] / "navsvc"
# the estimator's modules (the I/O, the service and the benches hold no error state)
NOT_ESTIMATOR = ("io/", "bench/", "analysis/")
# index tables of other arrays than the error state, each with its owner: the strapdown's state
# array (the INS, not its errors)
OTHER_ARRAYS = {"strapdown.py"}
NOISE = Noise(1e-3, 1e-4, 1e-2, 300.0, 1e-4, 300.0)


def second_layouts(tree: ast.AST) -> list[str]:
    """What in a module's top level defines state indices: ``X = slice(0, 3)``, ``A, B = range(2)``,
    a tuple of strings naming two or more of the layout's errors."""
    names = set(sl.FULL_NAMES) | set(sl.PAPER.names) | {n for t in sl.TAIL for n in t}
    out = []
    for node in tree.body:
        if not isinstance(node, ast.Assign):
            continue
        v, target = node.value, ast.unparse(node.targets[0])
        if isinstance(v, ast.Call) and getattr(v.func, "id", "") == "slice" and all(
                isinstance(a, ast.Constant) for a in v.args):
            out.append(f"{target} = {ast.unparse(v)}")
        elif isinstance(v, ast.Call) and getattr(v.func, "id", "") == "range" and isinstance(node.targets[0], ast.Tuple):
            out.append(f"{target} = {ast.unparse(v)}")
        else:
            strings = {c.value for c in ast.walk(v) if isinstance(c, ast.Constant) and isinstance(c.value, str)}
            if len(strings & names) >= 2:
                out.append(f"{target}: names {sorted(strings & names)}")
    return out


def _estimator_files():
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(PKG).as_posix()
        if rel != "state_layout.py" and rel not in OTHER_ARRAYS and not rel.startswith(NOT_ESTIMATOR):
            yield rel, path


def test_no_second_layout_in_the_estimator():
    found = {rel: got for rel, path in _estimator_files() if (got := second_layouts(ast.parse(path.read_text())))}
    assert not found, f"state indices defined outside navsvc/state_layout.py: {found}"


def test_the_check_sees_a_second_layout():
    tree = ast.parse('POS = slice(0, 3)\nP_RX, P_VX = range(2)\nNAMES = ("dpos_n", "dvel_n")\n'
                     'OK = slice(a, b)\nLABEL = ("dpos_n",)\n')
    assert second_layouts(tree) == ["POS = slice(0, 3)", "(P_RX, P_VX) = range(2)",
                                    "NAMES: names ['dpos_n', 'dvel_n']"]


def test_the_slices_tile_the_layout_in_its_names():
    parts = [sl.POS, sl.VEL, sl.ATT, sl.BA, sl.BG]
    assert [p.start for p in parts] == [0, *(p.stop for p in parts[:-1])] and parts[-1].stop == sl.N_FULL
    assert len(sl.FULL_NAMES) == sl.N_FULL
    assert [sl.FULL_NAMES[p][0][:-2] for p in parts] == ["dpos", "dvel", "att", "accel_bias", "gyro_bias"]


def test_each_error_has_its_index_by_name():
    assert [getattr(sl, n.upper()) for n in sl.FULL_NAMES] == list(range(sl.N_FULL))
    assert [sl.DPOS_N, sl.DVEL_N, sl.ATT_N, sl.ACCEL_BIAS_X, sl.GYRO_BIAS_X] == [
        p.start for p in (sl.POS, sl.VEL, sl.ATT, sl.BA, sl.BG)]


@pytest.mark.parametrize("scale, gps, lag", [((0.0, 0.0), None, None), ((1e-3, 0.0), None, None),
                                             ((1e-3, 1e-3), (1.0, 2.0, 60.0), None), ((0.0, 0.0), (1.0, 2.0, 60.0), None),
                                             ((1e-3, 1e-3), (1.0, 2.0, 60.0), (0.1, 1e-4)), ((0.0, 0.0), None, (0.1, 1e-4))])
def test_the_full_model_is_the_layout_and_its_tail(scale, gps, lag):
    m = FullModel(NOISE, gps, scale, lag)
    tail = [t for t, on in zip(sl.TAIL, (scale[0] > 0, scale[1] > 0, gps is not None, lag is not None)) if on]
    assert m.names == sl.FULL_NAMES + sum(tail, ())
    assert np.array_equal(m.to_full, np.eye(sl.N_FULL, m.n))
    assert [m.names[i] for i in m.sa_idx + m.sg_idx + m.gps_idx + m.lag_idx] == list(sum(tail, ()))


def test_the_paper_model_is_a_view_of_the_layout():
    m = PaperModel(NOISE, drift_beta=0.01, drift_sigma=1e-3)
    assert m.names == sl.PAPER.names and m.n == sl.PAPER.n
    assert np.array_equal(m.to_full, sl.PAPER.to_full())
    # a view: each of its states is one error of the layout, with a sign of 1
    assert (np.count_nonzero(m.to_full, axis=0) == 1).all() and set(np.abs(m.to_full[m.to_full != 0])) == {1.0}
    assert sl.FULL_NAMES[int(np.argmax(np.abs(m.to_full[:, sl.PAPER.index("Phi_x")])))] == "att_n"


def test_a_view_refuses_an_error_the_layout_has_not():
    with pytest.raises(ValueError, match="layout"):
        sl.View.of_rows((("dRx", "dpos_x", 1),))
    with pytest.raises(ValueError, match="once"):
        sl.View.of_rows((("a", "dpos_n", 1), ("b", "dpos_n", -1)))
