"""Result objects are frozen all the way down: no attribute assignment and no in-place array edits.

A frozen dataclass stops ``result.fit = ...`` but not ``result.fit[:] = 100``; these tests edit
the arrays of every result kind in place and expect numpy's read-only error, and check that the
models the library wraps are copies (the caller's own ``control.StateSpace`` stays writable).
"""

from __future__ import annotations

import dataclasses

import control
import numpy as np
import pytest

from reduction import balanced_reduction, residualize
from sysid.arx import arx
from sysid.closedloop.controllers import design_model
from sysid.data import Experiment
from sysid.metrics import compare, resid
from sysid.models import IdentifiedModel, statespace
from sysid.subspace import select_order


@pytest.fixture(scope="module")
def record():
    rng = np.random.default_rng(3)
    G = statespace([[0.9, 0.2], [0.0, 0.7]], [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]], 1.0)
    u = rng.standard_normal((400, 1))
    y = np.asarray(control.forced_response(G, U=u[:, 0]).outputs).reshape(-1, 1)
    return Experiment(u=u, y=y + 0.01 * rng.standard_normal(y.shape), dt=1.0)


def _arrays(obj):
    """Every ndarray among the dataclass fields (and in tuple fields)."""
    out = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if isinstance(v, np.ndarray) and v.size:
            out[f.name] = v
        elif isinstance(v, tuple):
            out.update({f"{f.name}[{i}]": a for i, a in enumerate(v) if isinstance(a, np.ndarray) and a.size})
    return out


def _assert_read_only(obj, expected):
    arrays = _arrays(obj)
    assert set(expected) <= set(arrays), sorted(arrays)
    for name, a in arrays.items():
        with pytest.raises(ValueError, match="read-only"):
            a.flat[0] = a.flat[0]
        assert not a.flags.writeable, name


def test_identification_results_are_read_only(record):
    a = arx(record, 2, 2, 1)
    _assert_read_only(a, ["A", "B", "na", "nb", "nk", "params", "cov", "noise_cov"])
    c = compare(a.model, record)
    _assert_read_only(c, ["fit", "rmse", "nrmse", "pooled_fit", "pooled_rmse", "yhat[0]"])
    r = resid(a.model, record)
    _assert_read_only(r, ["e[0]", "ree", "reu", "white", "independent", "whiteness_p"])
    s = select_order(record, orders=range(1, 5))
    _assert_read_only(s, ["singular_values", "gap", "aic", "bic"])


def test_wrapped_models_are_read_only_copies(record):
    G = statespace([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1.0, input_names=["u1"], output_names=["y1"])
    m = IdentifiedModel(sys=G)
    for M in (m.sys.A, m.A, m.sys.B, m.sys.C, m.sys.D):
        with pytest.raises(ValueError, match="read-only"):
            M[0, 0] = 0.0
    G.A[0, 0] = 0.25  # the caller's object is not locked by wrapping it
    assert m.A[0, 0] == 0.5 and m.sys.input_labels == ["u1"] and m.dt == 1.0
    assert m.replace(method="x").sys.A[0, 0] == 0.5


def test_reduction_and_design_model_are_read_only():
    G = statespace(np.diag([-1.0, -50.0, -80.0]), np.ones((3, 1)), np.ones((1, 3)), [[0.0]], 0.0,
                   state_names=["a", "b", "c"])  # fmt: skip
    for r in (balanced_reduction(G, 1), residualize(G, ["b", "c"])):
        with pytest.raises(ValueError, match="read-only"):
            r.sys.A[0, 0] = 0.0
        _assert_read_only(r, ["lift", "restrict"])
    dm = design_model(control.c2d(G, 0.01), dt=0.01)
    _assert_read_only(dm, ["A", "B", "C", "D", "u0", "y0"])


def test_a_result_built_from_the_callers_arrays_leaves_them_writable(record):
    """The result classes are public: building one from your own arrays must not lock them."""
    from sysid.metrics import CompareResult

    fit = np.array([[90.0]])
    yhat = np.zeros((10, 1))
    c = CompareResult(yhat=(yhat,), fit=fit, nrmse=fit / 900, rmse=fit / 90, x0=np.zeros((1, 1)),
                      pooled_fit=fit[0], pooled_rmse=fit[0] / 90, kstep=None, skip=0, output_names=("y",))  # fmt: skip
    fit[0, 0] = 50.0
    yhat[0, 0] = 1.0  # still the caller's to change
    assert c.fit[0, 0] == 90.0 and c.yhat[0][0, 0] == 0.0
    with pytest.raises(ValueError, match="read-only"):
        c.fit[0, 0] = 1.0
