"""API audit of the closed-loop package: inputs refused with the project's errors, results frozen.

One test (or parametrised case) per reviewer finding; each failed before its fix with a raw
numpy/scipy/Python exception, a silently wrong result or a writable result field.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from plants import get_plant
from sysid.closedloop import DESIGNS, DesignRequest, cases, design_model, place
from sysid.closedloop import force_position as fp
from sysid.closedloop import skyhook as sk
from sysid.closedloop.de_tuning import pressure_levels, tune_pid_de
from sysid.closedloop.flatness import Trajectory, VaneActuator, flat_inputs, flatness_control, integrator_gain
from sysid.closedloop.plant_designs import PUMP_STEP
from sysid.curves import PolynomialLeakage, Stribeck
from sysid.errors import DataError, DimensionError, OptionError, PlantError
from sysid.models import statespace

START, TARGET = PUMP_STEP


@pytest.fixture(scope="module")
def pump():
    return get_plant("swashplate_pump")


@pytest.fixture(scope="module")
def pump_model(pump):
    return cases.reduced_model(pump, 1e-3)


@pytest.fixture(scope="module")
def car():
    return get_plant("quarter_car")


@pytest.fixture(scope="module")
def car_model(car):
    """The quarter car's linearisation (inputs i, zr, vr; outputs d, a_s, a_u, tyre, F): a fast design model."""
    return cases.linear_model(car, 1e-3)


@pytest.fixture(scope="module")
def skyhook(car, car_model):
    return sk.design_skyhook(car_model, car, grid={"kp": (5.0,), "td": (0.0,), "kpf": (1e-8,)})


@pytest.fixture(scope="module")
def road():
    return sk.road_multisine(period=1.0, periods=2, f_max=5.0)


@pytest.fixture(scope="module")
def emulated(car, skyhook, road):
    return sk.emulation_run(car, skyhook.controller, road)


@pytest.fixture(scope="module")
def vane():
    return get_plant("rotary_vane")


@pytest.fixture(scope="module")
def vane_model(vane):
    return cases.reduced_model(vane, 1e-3)


@pytest.fixture(scope="module")
def curves():
    """Friction and leakage curves close to the vane's fitted ones (no rig test needed)."""
    return Stribeck(3.0, 40.0, 60.0, 39.0, 0.15, 1.0), PolynomialLeakage((1, 3), (2e-12, 5e-27))


@pytest.fixture(scope="module")
def servo():
    return get_plant("servo_cylinder")


@pytest.fixture(scope="module")
def servo_model(servo):
    return cases.reduced_model(servo, 1e-3)


# ---------------------------------------------------------------------------------------------
# 1. tune_pid_de
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "override, error, match",
    [
        ({"levels": [{"A_o": math.nan}]}, OptionError, "A_o=nan"),
        ({"duration": 1e-3}, OptionError, "under 10 samples"),
        ({"u_limits": [1.0, 0.0]}, OptionError, "low < high"),
        ({"start": -3.0}, PlantError, "physical range"),
        ({"levels": [1.0]}, OptionError, "mapping"),
        ({"bounds": [1, 2, 3]}, OptionError, "three \\(low, high\\) pairs"),
    ],
)
def test_tune_pid_de_refuses_before_the_search(pump, pump_model, override, error, match):
    kw = dict(start=START, target=TARGET, levels=[{"A_o": 2.7e-6}], popsize=2, maxiter=1, duration=0.05,
              inputs="V", controlled="theta")  # fmt: skip
    with pytest.raises(error, match=match):
        tune_pid_de(pump_model, pump, **{**kw, **override})


def test_pid_de_design_needs_one_input_and_output(pump, pump_model):
    with pytest.raises(OptionError, match="one input"):
        DESIGNS["pid-de"](pump_model, pump, DesignRequest((), (), (), params={"maxiter": "1", "popsize": "2"}))


def test_pressure_levels_refuses_a_scalar(pump):
    with pytest.raises(OptionError, match="sequence"):
        pressure_levels(pump, 7e6, theta=TARGET)


def test_de_tuning_is_frozen(pump, pump_model):
    tun = tune_pid_de(pump_model, pump, start=START, target=TARGET, levels=[{"A_o": 2.7e-6}], popsize=2, maxiter=1,
                      duration=0.05, inputs="V", controlled="theta")  # fmt: skip
    with pytest.raises(TypeError):
        tun.levels[0]["A_o"] = 0.0  # type: ignore[index]
    with pytest.raises(TypeError):
        tun.settings["x"] = 0  # type: ignore[index]


# ---------------------------------------------------------------------------------------------
# 2. transmissibility and the emulation run
# ---------------------------------------------------------------------------------------------
def test_transmissibility_refuses_another_road_of_the_same_length(car, emulated, road):
    other = sk.road_multisine(period=0.5, periods=4, f_max=5.0)
    assert other.N == road.N
    with pytest.raises(OptionError, match="not made over this road"):
        sk.transmissibility(emulated, other, car)
    assert sk.transmissibility(emulated, road, car).band() > 0  # the run's own road is fine


def test_emulation_and_transmissibility_check_types(car, emulated, road):
    with pytest.raises(OptionError, match="NoneType"):
        sk.emulation_run(car, None, road)  # type: ignore[arg-type]
    with pytest.raises(OptionError, match="RoadExcitation"):
        sk.transmissibility(emulated, None, car)  # type: ignore[arg-type]


@pytest.mark.parametrize("f", [[math.nan], [-1.0], [math.inf], "a"])
def test_ideal_transmissibility_refuses_bad_frequencies(car, f):
    with pytest.raises(OptionError, match="frequencies"):
        sk.ideal_transmissibility(car, f)


# ---------------------------------------------------------------------------------------------
# 3. frozen results
# ---------------------------------------------------------------------------------------------
def test_skyhook_design_is_frozen(skyhook):
    for a in (skyhook.frequencies, skyhook.predicted_error):
        with pytest.raises(ValueError, match="read-only"):
            a[0] = 0.0
    with pytest.raises(TypeError):
        skyhook.damping[1.0] = 5.0  # type: ignore[index]
    with pytest.raises(TypeError):
        skyhook.candidates[0]["kp"] = 0.0  # type: ignore[index]
    assert skyhook.damping[1.0] >= sk.MIN_DAMPING  # still keyed by the gain factor
    assert skyhook.candidates[0]["kp"] == 5.0


def test_transmissibility_and_road_are_frozen(car, emulated, road):
    tr = sk.transmissibility(emulated, road, car)
    for a in (tr.frequencies, tr.measured, tr.error, road.lines):
        with pytest.raises(ValueError, match="read-only"):
            a[0] = 0.0


def test_pid_equations_are_frozen_and_own_their_poles():
    poles = np.array([-3.0, -1.0, -2.0], dtype=complex)
    eq = fp.pid_equations([1.0], [1.0, 1.0, 0.0], poles)
    assert not np.shares_memory(eq.requested, poles)
    poles[0] = -10.0
    assert -10.0 not in eq.requested
    for a in (eq.requested, eq.achieved):
        with pytest.raises(ValueError, match="read-only"):
            a[0] = 0.0
    with pytest.raises(TypeError):
        eq.gains["Kp"] = 0.0  # type: ignore[index]
    assert eq.gains["Kp"] == pytest.approx(11.0)


def test_flatness_law_design_is_frozen(vane, vane_model, curves):
    fr, lk = curves
    law = flatness_control(vane_model, vane, Trajectory(0.0, (), (), 1.0, 1.0), friction=fr, leakage=lk)
    with pytest.raises(TypeError):
        law.design["x"] = 1  # type: ignore[index]
    assert law.with_trajectory(law.trajectory).design["crossover"] == law.design["crossover"]
    assert law.describe()["design"] == dict(law.design)


# ---------------------------------------------------------------------------------------------
# 4. LoopCase and validate_case
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "changes, match",
    [
        ({"design": "bogus"}, "unknown design"),
        ({"dt": -1e-3}, "dt"),
        ({"hold": -0.5}, "hold"),
        ({"amplitude": -1.0}, "amplitude"),
        ({"amplitude": math.nan}, "amplitude"),
        ({"bandwidth": 0.0}, "bandwidth"),
        ({"rest": {"omega": math.nan}}, "rest"),
    ],
)
def test_loop_case_validates(changes, match):
    kw = dict(plant="servo_cylinder", input="i", controlled="x", dt=1e-3, design="pole", amplitude=5e-3, hold=0.5)
    with pytest.raises(OptionError, match=match):
        cases.LoopCase(**{**kw, **changes})


def test_loop_case_mappings_are_frozen():
    with pytest.raises(TypeError):
        cases.CASES["rotary_vane"].rest["omega"] = 1.0  # type: ignore[index]


def test_validate_case_refuses_plant_names_and_law_names(servo, servo_model):
    with pytest.raises(OptionError, match="plants.base.Plant"):
        cases.validate_case("servo_cylinder", servo_model)  # type: ignore[arg-type]
    with pytest.raises(OptionError, match="str"):
        cases.validate_case(servo, servo_model, law="pid")
    with pytest.raises(OptionError, match="swashplate_pump loop"):
        cases.validate_case(servo, servo_model, case=cases.CASES["swashplate_pump"])


def test_validate_case_takes_a_case_by_name(servo, servo_model):
    assert cases.validate_case(servo, servo_model, case="servo_cylinder").validated  # type: ignore[arg-type]


def test_validate_case_refuses_a_model_at_another_rate(servo):
    with pytest.raises(OptionError, match="0.005 s but the servo_cylinder loop at 0.001 s"):
        cases.validate_case(servo, cases.reduced_model(servo, 5e-3))


# ---------------------------------------------------------------------------------------------
# 5. the skyhook design's channels
# ---------------------------------------------------------------------------------------------
def test_skyhook_design_refuses_other_channels(car, car_model):
    with pytest.raises(OptionError, match="drives i, controls d"):
        DESIGNS["skyhook"](car_model, car, DesignRequest(("vr",), ("a_s",), ("a_s",)))
    c = DESIGNS["skyhook"](car_model, car, DesignRequest(("i",), ("d",), ("d",)))
    assert c.kind == "skyhook" and c.inputs == ("i",) and c.controlled == ("d",)


# ---------------------------------------------------------------------------------------------
# 6. design_skyhook's grid and model, skyhook_controller's velocity source
# ---------------------------------------------------------------------------------------------
def test_design_skyhook_grid_defaults_missing_keys(car, car_model):
    des = sk.design_skyhook(car_model, car, grid={"kp": (5.0,)})
    assert des.gains.kp == 5.0
    assert len(des.candidates) == len(sk.GRID["td"]) * len(sk.GRID["kpf"])


@pytest.mark.parametrize(
    "grid, match",
    [
        ({"kp": 5.0}, "non-empty sequence"),
        ({"kp": ()}, "non-empty sequence"),
        ({"kp": (5.0,), "foo": (1.0,)}, "unknown grid key"),
        ({"kp": (math.nan,)}, "finite"),
    ],
)
def test_design_skyhook_refuses_bad_grids(car, car_model, grid, match):
    with pytest.raises(OptionError, match=match):
        sk.design_skyhook(car_model, car, grid=grid)


@pytest.mark.parametrize("drop, match", [("vr", "lacks \\['vr'\\]"), ("a_s", "lacks \\['a_s'\\]")])
def test_design_skyhook_needs_vr_and_a_s(car, car_model, drop, match):
    sys = car_model.sys
    ins, outs = list(sys.input_labels), list(sys.output_labels)
    iu = [j for j, n in enumerate(ins) if n != drop]
    io = [j for j, n in enumerate(outs) if n != drop]
    A, B, C, D = (np.asarray(M) for M in (sys.A, sys.B, sys.C, sys.D))
    m = statespace(A, B[:, iu], C[io], D[np.ix_(io, iu)], sys.dt, input_names=[ins[j] for j in iu],
                   output_names=[outs[j] for j in io])  # fmt: skip
    with pytest.raises(OptionError, match=match):
        sk.design_skyhook(m, car)


@pytest.mark.parametrize("velocity", [(-1.0, 0.0), (math.nan, 10.0), "ab", (1.0,), (0.1, -5.0)])
def test_skyhook_controller_refuses_bad_velocity_sources(car, car_model, velocity):
    with pytest.raises(OptionError, match="velocity"):
        sk.skyhook_controller(car_model, car, sk.SkyhookGains(5.0, 0.0, 1e-8), velocity=velocity)


# ---------------------------------------------------------------------------------------------
# 7. flatness: channels without dynamics, durations, trajectories, the flat inverse
# ---------------------------------------------------------------------------------------------
def test_channel_without_dynamics(vane, vane_model):
    # the reduced vane's U -> p is pure feedthrough: no state to design for
    dm = design_model(vane_model, inputs="U", controlled="p")
    assert dm.nx == 0 and dm.A.shape == (0, 0) and dm.B.shape == (0, 1) and dm.C.shape == (1, 0)
    with pytest.raises(OptionError, match="dynamic model"):
        place(vane_model, inputs="U", controlled="p", bandwidth=10.0)
    with pytest.raises(OptionError, match="no dynamics"):
        integrator_gain(vane_model, inputs="U", controlled="p", omega=1.0)
    with pytest.raises(OptionError, match="no dynamics"):
        flatness_control(vane_model, vane, Trajectory(0.0, (), (), 1.0, 1.0), friction=None, leakage=None,
                         controlled="p")  # type: ignore[arg-type]  # fmt: skip


def test_feedforward_refuses_negative_lengths(vane, vane_model, curves):
    fr, lk = curves
    law = flatness_control(vane_model, vane, Trajectory(0.0, (), (), 1.0, 1.0), friction=fr, leakage=lk)
    for n in (-1, 2.5, math.nan):
        with pytest.raises(OptionError, match="number of samples"):
            law.feedforward(n)  # type: ignore[arg-type]
    assert law.feedforward(3).shape == (3,)


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: Trajectory(0.0, (), (), 0.1, 1.0, sine=(1.0,)), "pair"),  # type: ignore[arg-type]
        (lambda: Trajectory.staircase(0.0, ["a"], 1.0, transition=0.5), "level"),  # type: ignore[list-item]
        (lambda: Trajectory.staircase(0.0, None, 1.0, transition=0.5), "levels"),  # type: ignore[arg-type]
        (lambda: Trajectory(0.0, (), (), 0.1, 1.0).derivatives([math.nan]), "non-finite"),
    ],
)
def test_trajectory_refuses_bad_input(make, match):
    with pytest.raises(OptionError, match=match):
        make()


def test_flat_inputs_checks_the_actuator_and_the_data(vane, curves):
    act = VaneActuator.of_plant(vane, *curves)
    with pytest.raises(OptionError, match="VaneActuator"):
        flat_inputs(np.zeros((2, 4)), None)  # type: ignore[arg-type]
    with pytest.raises(DataError, match="non-finite"):
        flat_inputs(np.full((2, 4), np.nan), act)


# ---------------------------------------------------------------------------------------------
# 8. force/position analyses
# ---------------------------------------------------------------------------------------------
def test_force_position_on_a_system_without_states():
    import control

    static = control.ss([], [], [], [[2.0]])
    assert fp.transmission_zeros(static, "u[0]", "y[0]").size == 0
    N, D = fp.channel_polynomials(static, "u[0]", "y[0]")
    np.testing.assert_allclose(N, [2.0])
    np.testing.assert_allclose(D, [1.0])
    assert fp.breakaway(static, "u[0]", "y[0]") == ()


@pytest.mark.parametrize("fn", [fp.transmission_zeros, fp.breakaway, fp.channel_polynomials])
def test_force_position_refuses_nan_systems(fn):
    import control

    with pytest.raises(DataError, match="non-finite"):
        fn(control.ss([[np.nan]], [[1.0]], [[1.0]], [[0.0]]), "u[0]", "y[0]")


@pytest.mark.parametrize("rtol", [-1.0, math.nan])
def test_transmission_zeros_refuses_bad_rtol(servo, rtol):
    lin = servo.linearize(servo.operating_point())
    with pytest.raises(OptionError, match="rtol"):
        fp.transmission_zeros(lin, "i", "F", rtol=rtol)


@pytest.mark.parametrize(
    "num, error",
    [([[1.0, 2.0]], DimensionError), ("ab", OptionError), ([1j], OptionError)],
)
def test_pid_equations_refuses_bad_numerators(num, error):
    with pytest.raises(error, match="num"):
        fp.pid_equations(num, [1.0, 1.0, 0.0], [-3.0, -1.0, -2.0])


def test_start_state_refuses_a_string_level(servo):
    with pytest.raises(OptionError, match="level"):
        cases.start_state(servo, "a")  # type: ignore[arg-type]


def test_skyhook_records_refuse_a_negative_seed():
    from plants import get_plant
    from sysid.closedloop.skyhook import skyhook_records

    with pytest.raises(OptionError, match="seed=-1"):
        skyhook_records(get_plant("quarter_car"), seed=-1)
