"""Quarter car (PLANTS.md sec. 5): deflection loops that validate, and the skyhook emulation (the hard case).

The emulation recasts the inertial damper as deflection tracking, ``d_ref = G_ref(s) a_u``, with an
inner loop designed on the identified actuator model, and is judged on the nonlinear plant by the
emulated damper's transmissibility ``Zs/Zu`` against the ideal ``ks / (ms s^2 + b s + ks)``.

What it reaches, measured (ideal sensors; 6 periods of a 4 s, 0.25-20 Hz road-velocity multisine
of +/- 2 cm/s): within 10 % of the ideal up to 1 Hz (1.4 / 4.3 / 9.2 % at 0.25 / 0.5 / 1 Hz),
13 % at 1.5 Hz, 21 % at 2 Hz, 90 % at 3 Hz and 561 % at 15 Hz. The issue's acceptance, 10 % over
0-15 Hz, is out of this linear design's reach, and :func:`test_why_15_hz_is_out_of_reach` shows
why: at 15 Hz the ideal body moves 0.65 % of the wheel, so a 10 % emulation needs the deflection
to track its reference to 0.065 %. The acceptance is met by a predictive inner loop on the car's
physics identified grey-box from the same records (``test_skyhook_mpc.py``: 0.9 % to 15 Hz with
ideal sensors; it does not work with the rig's noisy ones).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from plants import get_plant
from sysid.closedloop import Controller, cases, simulate_plant
from sysid.closedloop import skyhook as sk
from sysid.errors import OptionError, StabilityWarning


@pytest.fixture(scope="module")
def car():
    return get_plant("quarter_car")


@pytest.fixture(scope="module")
def actuator(car):
    with warnings.catch_warnings():
        # the identified model carries the road-height integrator (zr = int vr) at z = 1
        warnings.simplefilter("ignore", StabilityWarning)
        return sk.identify_actuator(car, seed=0)


@pytest.fixture(scope="module")
def design(car, actuator):
    return sk.design_skyhook(actuator, car)


@pytest.fixture(scope="module")
def road():
    return sk.road_multisine(periods=6, seed=0)


@pytest.fixture(scope="module")
def emulated(car, design, road):
    run = sk.emulation_run(car, design.controller, road)
    return run, sk.transmissibility(run, road, car)


@pytest.mark.parametrize("which", ["identified", "reduced"])
def test_deflection_loop_validates_on_the_plant(car, which):
    case = cases.loop_case(car)
    model = cases.identify(car) if which == "identified" else cases.reduced_model(car, case.dt)
    res = cases.validate_case(car, model)
    # LQG, 2 mm deflection steps; measured 99.1 % (N4SID order 6) and 99.9 % (R4)
    assert res.validated, res.reasons


def test_sensors_see_the_road_at_the_sampling_instants(car, design, road):
    """The runner measures exogenous inputs with this sample's values, at the instants when given."""
    N = 400
    dist, at = road.disturbance()
    dist = {k: v[:N] for k, v in dist.items()}
    at = {k: v[:N] for k, v in at.items()}
    ref = np.zeros((N, 1))
    kw = {"x0": car.operating_point().x, "disturbance": dist}
    runs = {e: simulate_plant(car, design.controller, ref, disturbance_at_samples=at, engine=e, **kw)
            for e in ("python", "compiled")}  # fmt: skip
    # the compiled kernel is the Python loop's computation, sample for sample (rounding: 1e-12 of
    # the accelerations' scale)
    np.testing.assert_allclose(runs["compiled"].y_measured, runs["python"].y_measured, rtol=0, atol=1e-9)
    plain = simulate_plant(car, design.controller, ref, **kw)
    p = car.params
    j = design.controller.measured.index("a_u")
    # the held height is the interval mean; measured with it, the wheel accelerometer reads the
    # tyre force of zr(t_k) + vr dt/2: kt vr dt / (2 mu) more at the first sample (same state)
    bias = p.kt * road.vr[0] * road.dt / (2.0 * p.mu)
    assert plain.y_measured[0, j] - runs["python"].y_measured[0, j] == pytest.approx(bias, rel=1e-9)


def test_inner_loop_design_on_the_identified_model(actuator, design):
    Kv, a = sk.velocity_source(actuator)
    # the velocity source of PLANTS.md R4: Kv = c_v Kxi = 10.66 (m/s)/A and a = 154 1/s; the
    # identified model gives 10.96 and 147 (the fit spans 3-120 rad/s around the car's modes)
    assert Kv == pytest.approx(10.66, rel=0.05) and a == pytest.approx(154.0, rel=0.08)
    # the chosen gains keep the emulation loop damped for actuator gains 0.8-1.2 on the model
    assert min(design.damping.values()) >= sk.MIN_DAMPING
    assert design.band >= 0.5  # predicted on the model: 1.0 Hz (1.7 / 4.2 / 6.1 % to 1 Hz)


def test_emulation_on_the_plant_is_stable_and_matches_the_ideal_at_low_frequency(car, emulated):
    run, tr = emulated
    assert run.completed
    assert np.max(np.abs(run.output("d"))) < 5e-3  # deflection within +/- 5 mm (measured 1.8 mm)
    # within 10 % of the ideal inertial damper up to 1 Hz (measured 1.4, 4.3, 9.2 % at 0.25,
    # 0.5, 1 Hz); the body mode (1.2 Hz) and the ride band below it are emulated
    assert tr.band(0.10) >= 1.0
    assert tr.max_error(0.5) < 0.06


def test_emulation_improves_on_the_passive_car(car, road, emulated):
    _, tr = emulated
    c = Controller(Ac=np.zeros((0, 0)), Bc=np.zeros((0, 4)), Cc=np.zeros((1, 0)), Dc=np.zeros((1, 4)),
                   Aw=np.zeros((0, 1)), dt=road.dt, inputs=("i",), measured=sk.MEASURED, controlled=("d",),
                   u0=[0.0], y0=[0.0, 0.0, 0.0], u_limits=[[-0.02, 0.02]])  # fmt: skip
    passive = sk.transmissibility(sk.emulation_run(car, c, road), road, car)
    sel = (tr.frequencies >= 0.5) & (tr.frequencies <= 2.0)
    # the passive car (valve centred: a hydraulically locked actuator, the body rides the wheel)
    # is 60-360 % off the ideal damper over 0.5-2 Hz (measured); the emulation about a fifteenth of
    # that (4-21 %)
    assert np.all(tr.error[sel] < 0.5 * passive.error[sel])


def test_emulation_with_the_rig_sensors_stays_stable(car, design):
    road = sk.road_multisine(periods=11, seed=1)
    run = sk.emulation_run(car, design.controller, road, sensors=dict(car.rig_defaults.sensors))
    tr = sk.transmissibility(run, road, car)
    # stable with the rig's accelerometer noise (0.05 m/s^2, integrated by G_ref into a wandering
    # reference); the estimate at the road's lines is noisier: measured 10-18 % up to 1 Hz (11
    # periods; with 41 periods 5-15 %: part of it is the estimate's variance)
    assert run.completed and np.max(np.abs(run.output("d"))) < 5e-3
    assert tr.max_error(1.0) < 0.3


def test_why_15_hz_is_out_of_reach(car):
    """A 10 % emulation needs |T_d - 1| < 0.1 |T_ideal| / |s^2 G_ref|: 6.5e-4 at 15 Hz."""
    from plants.quarter_car import skyhook_reference

    g = skyhook_reference(car.params)
    f = np.array([1.0, 2.0, 15.0])
    s = 2j * math.pi * f
    A, B, C = (np.asarray(m) for m in (g.A, g.B, g.C))
    G = np.array([(C @ np.linalg.solve(sk_ * np.eye(3) - A, B))[0, 0] for sk_ in s])
    need = 0.1 * np.abs(sk.ideal_transmissibility(car, f)) / np.abs(s**2 * G)
    # the ideal body barely moves at 15 Hz (0.65 % of the wheel), so the deflection, which is
    # nearly the whole wheel motion, must track its reference to 0.065 %; at 1 Hz 5 % would do
    assert need[2] == pytest.approx(6.5e-4, rel=0.05)
    assert need[0] > 0.04
    # the same in force terms: the actuator force the ideal emulation needs at 15 Hz,
    # F_ref = [ms s^2 T + (bs s + ks)(T - 1)] z_u, may err by 0.1 |T| |ms s^2 + bs s + ks| / |F_ref|
    # = 1.8 %; and that force is the oil's compressibility flow s F / (alpha A), 1.8 % of the
    # displacement flow A s (T - 1) z_u that the valve must also deliver. A flow-gain error delta
    # of the valve (sqrt(Ps - pL) moves by +/-20 % over the road's +/-4 MPa) errs the force by
    # delta / 1.8 %, so feedback must cut it by |S| <= 1.8 % x 1.8 % / 0.2 = 1.6e-3 at 94 rad/s,
    # a loop gain of about 600 behind the 154 rad/s spool pole
    p = car.params
    sk_ = s[2]
    T = sk.ideal_transmissibility(car, [15.0])[0]
    F_ref = p.ms * sk_**2 * T + (p.bs * sk_ + p.ks) * (T - 1)
    force_tol = 0.1 * abs(T) * abs(p.ms * sk_**2 + p.bs * sk_ + p.ks) / abs(F_ref)
    flow_share = abs(sk_ * F_ref / (p.alpha * p.A)) / abs(p.A * sk_ * (T - 1))
    assert force_tol == pytest.approx(0.018, rel=0.02) and flow_share == pytest.approx(0.018, rel=0.02)
    gain_swing = math.sqrt(1 + 4e6 / p.Ps) - 1
    assert gain_swing > 0.17 and force_tol * flow_share / 0.2 < 2e-3


def test_the_linear_inner_loop_does_not_reach_15_hz(emulated):
    """The design on the identified linear model stays far from the acceptance at 15 Hz (measured
    561 %); the acceptance is met by the predictive loop on the identified physics
    (``test_skyhook_mpc.py``)."""
    _, tr = emulated
    assert tr.max_error(15.0) > 1.0


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda car, m: sk.road_multisine(periods=1), "periods"),
        (lambda car, m: sk.road_multisine(f_max=600.0), "Nyquist"),
        (lambda car, m: sk.design_skyhook(cases.identify(car), car), "lacks \\[.a_u., .F.\\]"),
        (lambda car, m: sk.ideal_transmissibility(get_plant("servo_cylinder"), [1.0]), "quarter car"),
        (lambda car, m: sk.SkyhookGains(-1.0, 0.0, 0.0), "kp"),
    ],
)
def test_skyhook_rejects(car, actuator, call, match):
    with pytest.raises(OptionError, match=match):
        call(car, actuator)
