"""Servo-cylinder (PLANTS.md sec. 1): models that validate in the position loop, and force versus position.

The lesson of Alleyne & Liu (1999): the force loop's open-loop zeros are the load's poles, so P
force control breaks away near Kp = 9e-5 A/N and a PID cannot place the force loop's poles (five
coefficient equations, four unknowns), while a PID places the position loop's poles where asked.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from plants import get_plant
from sysid.closedloop import bessel_poles, cases, closed_loop, pid, pid_place
from sysid.closedloop import force_position as fp
from sysid.errors import OptionError


@pytest.fixture(scope="module")
def servo():
    return get_plant("servo_cylinder")


@pytest.fixture(scope="module")
def linear(servo):
    return servo.linearize(servo.operating_point())


@pytest.fixture(scope="module")
def r2(servo, linear):
    """PLANTS.md's R2 (velocity source, eq. 2.2 form), continuous: x/i = Kv a / (s (s + a))."""
    import reduction

    op = servo.operating_point()
    coords = {k: dict(v) for k, v in servo.fast_coordinates("R2", op).items()}
    return reduction.residualize(linear, servo.split("R2").fast, coordinates=coords).sys


@pytest.mark.parametrize("which", ["identified", "reduced"])
def test_position_loop_validates_on_the_plant(servo, which):
    case = cases.loop_case(servo)
    model = cases.identify(servo) if which == "identified" else cases.reduced_model(servo, case.dt)
    res = cases.validate_case(servo, model)
    # pole placement at 30 rad/s, 5 mm steps, rig sensors; measured 96.7 % (N4SID order 4 on the
    # standard PRBS) and 97.8 % (R4): the 90 % threshold is the issue's
    assert res.validated, res.reasons
    assert res.closed_loop_fit["x"] >= 90.0
    assert res.stable and res.design_stable


def test_force_loop_zeros_are_the_load_poles(servo, linear, r2):
    p = servo.params
    load = fp.load_poles(p.m, p.b, p.k)
    np.testing.assert_allclose(load.real, -p.b / (2 * p.m), rtol=1e-12)
    np.testing.assert_allclose(np.abs(load.imag), math.sqrt(4 * p.m * p.k - p.b**2) / (2 * p.m), rtol=1e-12)
    for sys in (linear, r2):
        z = fp.transmission_zeros(sys, "i", "F")
        # PLANTS.md: exactly the load poles (-6.458 +/- 25.007j); the zero dynamics of the balanced
        # 6-state model are accurate to about 1e-9 of the largest pole (5060 1/s)
        assert z.size == 2
        np.testing.assert_allclose(np.sort_complex(z), np.sort_complex(load), rtol=1e-7)
    # the position channel has no finite zeros: the load poles cancel (PLANTS.md)
    assert fp.transmission_zeros(linear, "i", "x").size == 0


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("r", [1, 2, 3, 4])
def test_transmission_zeros_of_badly_scaled_channels(seed, r):
    """Known zeros of relative degree 1..4, realised in states scaled 1e-5..1e5 (metres beside
    pascals): as many zeros as the channel has and no spurious ones from the infinite structure."""
    import control
    import scipy.signal

    rng = np.random.default_rng(seed)
    n = 6
    zeros = -rng.uniform(1.0, 50.0, n - r)
    poles = -rng.uniform(1.0, 5000.0, n)
    a, b, c, d = scipy.signal.tf2ss(3.7 * np.poly(zeros), np.poly(poles))
    t = np.logspace(-5, 5, n)
    sys = control.ss(a * (t[None, :] / t[:, None]), b / t[:, None], c * t[None, :], d, inputs=["u"], outputs=["y"])
    z = fp.transmission_zeros(sys, "u", "y")
    assert z.size == n - r
    np.testing.assert_allclose(np.sort(z.real), np.sort(zeros), rtol=1e-6)
    # a feedthrough channel: the zeros of A - B C / D
    sys_d = control.ss(a, b, c, [[2.0]], inputs=["u"], outputs=["y"])
    expected = np.roots(np.polyadd(3.7 * np.poly(zeros), 2.0 * np.poly(poles)))
    np.testing.assert_allclose(np.sort_complex(fp.transmission_zeros(sys_d, "u", "y")), np.sort_complex(expected),
                               rtol=1e-6)  # fmt: skip


def test_p_force_control_breaks_away_near_9e_5(linear, r2):
    for sys in (r2, linear):
        (b,) = fp.breakaway(sys, "i", "F")
        # the loci of the near-integrator and the spool pole meet on the real axis between them
        # (measured: 1.009e-4 A/N at -22.7 1/s on R2, 1.014e-4 on the 6-state model); the paper
        # reads about 9e-5 off its root locus: within the 20 %
        assert b.segment[0] < b.point < b.segment[1] < 0
        assert abs(b.gain / 9e-5 - 1.0) <= 0.20, b
    # the definition checked directly: below the gain the two slow closed-loop poles are real,
    # above it they are a complex pair (1 % either side: far above the solver's 1e-12)
    A, B, C = (np.asarray(m) for m in (r2.A, r2.B, r2.C))
    iF = list(r2.output_labels).index("F")
    D = float(np.asarray(r2.D)[iF, 0])

    def slow_poles(K: float) -> np.ndarray:
        # u = -K y with y = C x + D u  =>  u = -K/(1 + K D) C x
        Acl = A - B @ (K / (1.0 + K * D) * C[[iF]])
        ev = np.linalg.eigvals(Acl)
        return ev[np.argsort(np.abs(ev))][:2]

    assert np.all(np.abs(slow_poles(0.99 * b.gain).imag) < 1e-9)
    assert np.all(np.abs(slow_poles(1.01 * b.gain).imag) > 1.0)


def test_pid_cannot_place_the_force_loop_poles_but_places_the_position_loop_poles(r2):
    N, D = fp.channel_polynomials(r2, "i", "F")
    force = fp.pid_equations(N, D, bessel_poles(4, 30.0))
    # eq. 3.14: a quartic, five coefficient equations in Kp, Ki, Kd and the leading coefficient
    assert (force.n_equations, force.n_unknowns, force.rank, force.rank_augmented) == (5, 4, 4, 5)
    assert not force.placeable
    # the best the gains can do misses the requested poles (least squares: one pole lands at
    # +35.7 1/s, unstable), by far more than rounding
    assert force.residual > 1e-4
    assert np.max(force.achieved.real) > 0
    Nx, Dx = fp.channel_polynomials(r2, "i", "x")
    asked = bessel_poles(3, 30.0)
    pos = fp.pid_equations(Nx, Dx, asked)
    # eq. 4.4: s^3 + (a + Kv a Kd) s^2 + Kv a Kp s + Kv a Ki, four equations, four unknowns
    assert (pos.n_equations, pos.rank, pos.rank_augmented) == (4, 4, 4) and pos.placeable
    # exact solution: rounding-level residual; the roots of the closed-loop cubic agree to 1e-8
    assert pos.residual < 1e-10
    np.testing.assert_allclose(np.sort_complex(pos.achieved), np.sort_complex(asked), rtol=1e-8)


def test_position_pid_places_the_poles_and_validates(servo, r2):
    case = cases.loop_case(servo)
    model = cases.reduced_model(servo, case.dt, split="R2")
    asked = bessel_poles(3, 50.0)
    gains = pid_place(model, asked, controlled="x")
    # the continuous loop of the gains and R2 has the requested poles; pid_place works on the
    # inverse ZOH (a matrix logarithm) of the 1 ms model, which near its z = 0.999996 creep pole
    # recovers the continuous model to about 2e-4 (measured 1.6e-4 on the poles)
    N, D = fp.channel_polynomials(r2, "i", "x")
    char = np.polyadd(np.polymul([1.0, 0.0], D), np.polymul(N, [gains.Kd, gains.Kp, gains.Ki]))
    np.testing.assert_allclose(np.sort_complex(np.roots(char)), np.sort_complex(asked), rtol=1e-3)
    c = pid(model, gains, controlled="x", u_limits=servo.input_limits)
    # the discrete loop (backward Euler PID, 1 ms): its three slow poles within 12 % of exp(p dt)
    # in the s-plane (measured 4-11 %: the discretisation at |p| dt = 0.05), plus the PID's own
    z = np.linalg.eigvals(np.asarray(closed_loop(model, c).A))
    s = np.log(z[np.abs(z) > 0.5].astype(complex)) / case.dt
    assert s.size == 3
    err = np.abs(np.sort_complex(s) - np.sort_complex(asked)) / np.abs(np.sort_complex(asked))
    assert np.all(err < 0.12), err
    res = cases.validate_case(servo, model, law=c)
    # measured 96.8 %, 5.5 % overshoot (Bessel poles at 50 rad/s: a small positive Kd)
    assert res.validated, res.reasons


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda sys: fp.breakaway(sys, "i", "F", grid=5), "grid"),
        (lambda sys: fp.transmission_zeros(sys, "q", "F"), "unknown input 'q'"),
        (lambda sys: fp.transmission_zeros(sys, "i", "G"), "unknown output 'G'"),
        (lambda sys: fp.pid_equations([1.0, 2.0, 3.0], [1.0, 1.0], [-1.0]), "proper"),
        (lambda sys: fp.pid_equations([1.0], [1.0, 1.0, 0.0], [-1.0, -2.0]), "3 closed-loop poles"),
        (lambda sys: fp.load_poles(0.0, 1.0, 1.0), "m=0.0"),
    ],
)
def test_force_position_rejects(r2, call, match):
    with pytest.raises(OptionError, match=match):
        call(r2)


def test_zeros_of_a_zero_channel_are_refused():
    import control

    from sysid.errors import SolverError

    sys = control.ss([[-1.0, 0.0], [0.0, -2.0]], [[1.0], [0.0]], [[0.0, 1.0]], [[0.0]], inputs=["u"], outputs=["y"])
    with pytest.raises(SolverError, match="identically zero"):
        fp.transmission_zeros(sys, "u", "y")


def test_discrete_models_are_refused(servo):
    with pytest.raises(OptionError, match="continuous time"):
        fp.transmission_zeros(cases.reduced_model(servo, 1e-3).sys, "i", "F")
