"""The Experiment data model and its transformations."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sysid.data import Experiment, as_experiments, concat, detrend, resample, select, split
from sysid.errors import DataError, DimensionError, OptionError


def make(N=200, nu=2, ny=3, nx=0, dt=0.01, seed=0, **kw):
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((N, nx)) if nx else None
    return Experiment(
        u=rng.standard_normal((N, nu)),
        y=rng.standard_normal((N, ny)),
        dt=dt,
        input_names=[f"in{i}" for i in range(nu)],
        output_names=[f"out{i}" for i in range(ny)],
        input_units=["A"] * nu,
        output_units=["m"] * ny,
        x_true=x,
        state_names=[f"s{i}" for i in range(nx)] if nx else (),
        meta={"plant": {"name": "test"}},
        **kw,
    )


def test_arrays_are_read_only_copies():
    u = np.zeros((10, 1))
    e = Experiment(u, np.zeros((10, 1)), 0.1)
    u[0, 0] = 5.0
    assert e.u[0, 0] == 0.0
    with pytest.raises(ValueError):
        e.u[0, 0] = 1.0
    with pytest.raises(AttributeError):
        e.dt = 0.2  # frozen


def test_meta_is_read_only():
    e = make()
    with pytest.raises(TypeError):
        e.meta["x"] = 1  # type: ignore[index]


def test_defaults_and_properties():
    e = Experiment(np.zeros(50), np.zeros((50, 2)), 0.5, t0=1.0)
    assert (e.N, e.nu, e.ny, e.nx) == (50, 1, 2, 0)
    assert e.input_names == ("u1",) and e.output_names == ("y1", "y2")
    assert e.input_units == ("",) and e.duration == 25.0
    np.testing.assert_allclose(e.t[[0, -1]], [1.0, 25.5])


def test_output_only_and_input_only_records():
    assert Experiment(np.zeros((10, 0)), np.ones((10, 1)), 1.0).nu == 0
    assert Experiment(np.ones((10, 1)), np.zeros((10, 0)), 1.0).ny == 0


@pytest.mark.parametrize(
    "kw, exc, match",
    [
        ({"u": np.zeros((2, 100)), "input_names": ["a", "b"]}, DimensionError, "transpose"),
        ({"u": np.zeros((3, 100))}, DimensionError, "transpose"),
        ({"u": np.zeros((99, 1))}, DimensionError, "equally long"),
        ({"u": np.full((100, 1), np.nan)}, DataError, "non-finite"),
        ({"y": np.array([[np.inf]] * 100)}, DataError, "non-finite"),
        ({"dt": 0.0}, DataError, "positive"),
        ({"dt": -1.0}, DataError, "positive"),
        ({"dt": float("nan")}, DataError, "positive"),
        ({"input_names": ["a", "b"]}, DimensionError, "columns"),
        ({"input_names": ["a"], "output_names": ["a"]}, DataError, "used twice"),
        ({"input_names": ["t"]}, DataError, "reserved"),
        ({"input_names": ["a,b"]}, DataError, "comma"),
        ({"input_units": ["A", "V"]}, DimensionError, "one unit per column"),
        ({"u": np.zeros((1, 1)), "y": np.zeros((1, 1))}, DataError, "at least 2"),
        ({"u": np.zeros((100, 0)), "y": np.zeros((100, 0))}, DataError, "at least one"),
        ({"u": [["a"]] * 100}, DataError, "not numeric"),
        ({"state_names": ["s"]}, DataError, "without x_true"),
        ({"x_true": np.zeros((50, 1))}, DimensionError, "samples"),
        ({"meta": [1, 2]}, DataError, "mapping"),
    ],
)
def test_validation_errors(kw, exc, match):
    args = {"u": np.zeros((100, 1)), "y": np.zeros((100, 1)), "dt": 0.1}
    args.update(kw)
    with pytest.raises(exc, match=match):
        Experiment(**args)


def test_states_have_their_own_namespace():
    e = Experiment(np.zeros((5, 1)), np.zeros((5, 1)), 1.0, output_names=["x"], x_true=np.zeros((5, 1)),
                   state_names=["x"])
    assert e.state_names == ("x",)
    with pytest.raises(DataError, match="states"):
        Experiment(np.zeros((5, 1)), np.zeros((5, 1)), 1.0, x_true=np.zeros((5, 2)), state_names=["s", "s"])


def test_split_by_fraction_and_index():
    e = make(N=100, nx=2)
    a, b = split(e, 0.7)
    assert (a.N, b.N) == (70, 30)
    assert b.t0 == pytest.approx(0.7)
    np.testing.assert_array_equal(np.vstack([a.y, b.y]), e.y)
    np.testing.assert_array_equal(np.vstack([a.x_true, b.x_true]), e.x_true)
    a2, b2 = split(e, 70)
    assert a2.equals(a) and b2.equals(b)
    assert b.meta["history"][-1]["op"] == "split"
    with pytest.raises(OptionError):
        split(e, 1.5)
    with pytest.raises(DataError):
        split(e, 99)


def test_select_by_name():
    e = make(nx=2)
    s = select(e, inputs=["in1"], outputs="out2", states=["s1"])
    assert s.input_names == ("in1",) and s.output_names == ("out2",) and s.state_names == ("s1",)
    np.testing.assert_array_equal(s.y[:, 0], e.y[:, 2])
    assert select(e, states=[]).x_true is None
    with pytest.raises(DataError, match="available outputs: out0, out1, out2"):
        select(e, outputs=["nope"])


def test_detrend_constant_and_linear():
    t = np.arange(500) * 0.1
    y = np.column_stack([3.0 + 0.5 * t, np.sin(t)])
    e = Experiment(np.ones((500, 1)) * 2.0, y, 0.1)
    c = detrend(e)
    np.testing.assert_allclose(c.y.mean(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(c.u, 0.0, atol=1e-15)
    lin = detrend(e, "linear", channels="outputs")
    np.testing.assert_allclose(lin.y[:, 0], 0.0, atol=1e-10)  # an exact line is removed exactly
    h = lin.meta["history"][-1]
    assert h["y_offset"]["y1"] == pytest.approx(3.0) and h["y_slope"]["y1"] == pytest.approx(0.5)
    np.testing.assert_array_equal(lin.u, e.u)  # inputs untouched
    with pytest.raises(OptionError):
        detrend(e, "quadratic")


def test_resample_is_anti_aliased():
    dt = 0.001
    t = np.arange(4000) * dt
    slow = np.sin(2 * np.pi * 5 * t)
    fast = np.sin(2 * np.pi * 400 * t)  # above the new Nyquist (250 Hz at dt = 2 ms)
    e = Experiment(np.zeros((4000, 1)), np.column_stack([slow, fast]), dt)
    r = resample(e, 0.002)
    assert r.N == 2000 and r.dt == 0.002
    inner = slice(100, -100)
    np.testing.assert_allclose(r.y[inner, 0], slow[::2][inner], atol=2e-3)
    assert np.max(np.abs(r.y[inner, 1])) < 0.02  # the 400 Hz tone is filtered, not aliased to 100 Hz
    with pytest.raises(DataError):
        resample(e, 0.0)


def test_concat_and_lists():
    e = make(N=50)
    a, b = split(e, 0.5)
    c = concat([a, b])
    np.testing.assert_array_equal(c.y, e.y)
    assert as_experiments(e) == [e]
    with pytest.raises(DataError, match="channels"):
        as_experiments([e, select(e, outputs=["out0"])])
    with pytest.raises(DataError, match="dt"):
        as_experiments([e, make(dt=0.02)])
    with pytest.raises(DataError, match="empty"):
        as_experiments([])
    with pytest.raises(DataError, match="not an Experiment"):
        as_experiments([e, 3])  # type: ignore[list-item]


@settings(max_examples=30, deadline=None)
@given(N=st.integers(10, 300), frac=st.floats(0.2, 0.8), dt=st.floats(1e-4, 10.0))
def test_dt_and_names_survive_every_transformation(N, frac, dt):
    e = make(N=N, nx=1, dt=dt)
    outs = [
        split(e, frac)[1],
        select(e, outputs=["out1"]),
        detrend(e, "linear"),
        concat([e, e]),
    ]
    for o in outs:
        assert o.dt == e.dt
        assert o.input_names == e.input_names
        assert set(o.output_names) <= set(e.output_names)
        assert o.meta["plant"] == e.meta["plant"]
        assert len(o.meta["history"]) == 1


def test_complex_and_non_numeric_sample_times_are_refused():
    with pytest.raises(DataError, match="u is complex"):
        Experiment(u=np.ones((10, 1)) + 1j, y=np.ones((10, 1)), dt=0.1)
    for dt in (True, "0.1", None):
        with pytest.raises(DataError, match="must be numbers"):
            Experiment(u=np.zeros((10, 1)), y=np.zeros((10, 1)), dt=dt)
    assert Experiment(u=np.zeros((10, 1)), y=np.zeros((10, 1)), dt=np.float32(0.5)).dt == 0.5
