"""Filters built from the rig plants: EKF and UKF on the rotary vane from its encoder alone, the input
noise, measured-output selection and smoothers they use, the plant builders, and bad input."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import warnings
from pathlib import Path

import control
import numpy as np
import pytest
import scipy.linalg
from numpy.testing import assert_allclose

from estimators.consistency import from_statistic
from estimators.kalman import LinearGaussianModel, kalman_filter
from estimators.nonlinear import NonlinearModel, _Maps, extended_kalman_filter, unscented_kalman_filter
from estimators.plants import (
    fit_state_map,
    plant_initial_state,
    plant_linear_model,
    plant_model,
    rig_noise,
    sample_and_hold,
    tune_process_noise,
)
from plants import get_plant
from plants.rig import Excitation, Sensor, experiment
from plants.standard import standard_excitation
from sysid.cli import main
from sysid.data import Experiment, select
from sysid.errors import (
    ConsistencyWarning,
    DataError,
    DimensionError,
    OptionError,
    SolverError,
)
from sysid.io import load_experiment, write_dataset

ROOT = Path(__file__).resolve().parents[2]

#: 16-bit incremental encoder (the rig's, plants.rotary_vane.ENCODER): 9.6e-5 rad per count
COUNT = 2.0 * math.pi / 2**16
#: electrical and interpolation noise of two counts ahead of the quantiser: with sigma >= q the
#: quantisation error is white and uniform (PQN model), so R = sigma^2 + q^2/12 is the truth
SIGMA_PSI = 2e-4
#: the rig's process disturbance: white noise of 0.01 on the valve command, held per sample
#: (6.7 % of the PRBS amplitude 0.15); the filters are told exactly this as their input noise
DIST = {"U": 0.01}
ENCODER = Sensor(noise_std=SIGMA_PSI, resolution=COUNT)


def vane_record(exc: Excitation) -> Experiment:
    """The rotary vane under ``exc`` with its centring loop, measured by the encoder only."""
    plant = get_plant("rotary_vane")
    exp = experiment(
        plant, exc, sensors={"psi": ENCODER}, centering=dict(plant.rig_defaults.centering), disturbance=DIST
    )
    return select(exp, outputs=["psi"])


def vane_model(exp: Experiment, **changes) -> NonlinearModel:
    plant = get_plant("rotary_vane")
    noise = rig_noise(exp)
    kw = {"R": noise.R(["psi"]), "disturbance": noise.disturbance, "outputs": ["psi"], **changes}
    return plant_model(plant, exp.dt, **kw)


def prior(exp: Experiment) -> tuple[np.ndarray, np.ndarray]:
    """What the filter knows at the start: the steady state for the first input, with the squared
    state scales as variances (0.1 rad, 0.5 rad/s, 1 MPa); never the true state."""
    plant = get_plant("rotary_vane")
    return plant_initial_state(plant, exp.u[0]), np.diag(plant.state_scale**2)


# --------------------------------------------------------------------------------------------
# acceptance: rotary vane from noisy, quantised angle measurements only
# --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def vane():
    """The rig PRBS of the rotary vane (PLANTS.md section 2: U = U0 +/- 0.15, clock 50 ms, centring
    U -= 0.3 psi) for a third of its 30 s, at 1 kHz, and both filters (with smoothing) on it.

    What it covers: 10 s with about 120 velocity reversals through the Stribeck region (omega
    within +/- 0.15 rad/s on 12 % of the samples, within the 1e-3 rad/s friction-sign smoothing on
    1 %), pressures of +/- 4.7 MPa with the valve's flow gain varying by 1.7, and the hydraulic
    mode (145 rad/s) excited at every switch. What it does not: the sustained stick-slip limit
    cycle, which needs the valve held near U = 0.01 for seconds (PLANTS.md); the record passes
    through zero velocity, it does not dwell there.
    """
    plant = get_plant("rotary_vane")
    exp = vane_record(standard_excitation(plant, "prbs", quick=True))
    m = vane_model(exp)
    x0, P0 = prior(exp)
    kw = {"x0": x0, "P0": P0, "x_true": exp.x_true, "smooth": True}
    with warnings.catch_warnings(record=True) as ekf_warnings:
        warnings.simplefilter("always", ConsistencyWarning)
        ekf = extended_kalman_filter(exp, m, **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConsistencyWarning)  # the UKF passes every consistency test
        ukf = unscented_kalman_filter(exp, m, **kw)
    return exp, {"ekf": ekf, "ukf": ukf}, [str(w.message) for w in ekf_warnings]


def rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(a**2)))


@pytest.mark.parametrize("kind", ["ekf", "ukf"])
def test_velocity_and_pressure_from_the_encoder(vane, kind):
    exp, results, _ = vane
    res, X = results[kind], exp.x_true
    y = exp.y[:, 0]
    fd = (y[2:] - y[:-2]) / (2 * exp.dt)  # central difference of the same measurements
    rms_fd = rms(fd - X[1:-1, 1])
    rms_w = rms(res.x_filt[1:-1, 1] - X[1:-1, 1])
    # measured: 0.143 rad/s for the difference (its noise sqrt(2) sigma / (2 dt) = 0.14 rad/s),
    # 0.012 rad/s for both filters, a factor 12; the acceptance asks for 5
    assert 5 * rms_w <= rms_fd, (rms_w, rms_fd)
    span = float(np.ptp(X[:, 2]))  # 9.4 MPa
    e_p = res.x_filt[:, 2] - X[:, 2]
    # the pressure is seen only through the angle's second derivative (J domega/dt = D p - M_F):
    # RMS 0.07 MPa (0.7 % of the range) and at most 2.6 % once the prior is forgotten (after
    # 0.1 s, fifteen periods of the hydraulic mode); the acceptance is 5 % of the range
    assert rms(e_p) < 0.05 * span
    assert float(np.max(np.abs(e_p[100:]))) < 0.05 * span
    # NEES inside its 95 % per-sample band (chi-square, 3 degrees of freedom) on at least 90 % of
    # the samples (measured 93.7 % EKF, 94.5 % UKF)
    assert res.nees_test.fraction_inside >= 0.90
    assert res.nis_test.passed
    assert res.spd_repairs == 0 and res.repair_steps == ()
    # the smoother uses the whole record: the rate error halves and the pressure error falls by a
    # quarter (measured ratios 0.46 and 0.76 for both filters)
    for j, bound in ((1, 0.7), (2, 0.9)):
        assert rms(res.x_smooth[:, j] - X[:, j]) < bound * rms(res.x_filt[:, j] - X[:, j])


def test_ekf_is_overconfident_only_at_velocity_reversals(vane):
    exp, results, msgs = vane
    ekf, ukf = results["ekf"], results["ukf"]
    # The EKF linearises the friction sign tanh(omega / 1e-3 rad/s): where |omega| is within its
    # velocity uncertainty of zero, the local slope (up to 1.7e4 1/s) is not the map's behaviour
    # across the uncertainty, the covariance collapses and the NEES of those samples is in the
    # hundreds. The time-averaged test sees it, and the EKF warns (the UKF does not: its
    # sigma points straddle the kink).
    assert any("EKF: time-averaged NEES" in m and "overconfident" in m for m in msgs), msgs
    assert not any("NIS" in m for m in msgs), msgs
    # "at a reversal": the true rate within three of the filters' RMS rate errors of zero, where
    # the sign of the rate is uncertain to them (3 x 0.012 rad/s; 5 % of the samples)
    width = 3.0 * rms(ukf.x_filt[:, 1] - exp.x_true[:, 1])
    away = np.abs(exp.x_true[:, 1]) >= width
    assert 0.9 < away.mean() < 1.0
    for res in (ekf, ukf):
        # away from the reversals both filters are consistent: the time average of the NEES on
        # those samples lies in its 99.9 % band (the band of the warnings)
        t = from_statistic("NEES", res.nees[away], 3, level=0.999, correlated=True)
        assert t.passed, (res.kind, t.mean, t.band)
    # and the two filters agree there to a fraction of their error
    d = ekf.x_filt[away, 1] - ukf.x_filt[away, 1]
    assert rms(d) < 0.1 * rms(ukf.x_filt[:, 1] - exp.x_true[:, 1])


# --------------------------------------------------------------------------------------------
# the plant builders
# --------------------------------------------------------------------------------------------
def test_compiled_plant_model_is_the_plants_own_integration():
    plant = get_plant("rotary_vane")
    noise_R = [[SIGMA_PSI**2 + COUNT**2 / 12]]
    m = plant_model(plant, 1e-3, R=noise_R, disturbance=DIST, outputs=["psi"])
    assert m.time == "continuous" and m.compiled
    assert m.nsub == 40  # dt / max_step = 1e-3 / 2.5e-5
    assert m.output_names == ("psi",) and m.measured == (0,) and m.h_outputs == 3
    assert m.noisy_inputs == (0,) and m.input_noise[0, 0] == pytest.approx(1e-4)
    assert_allclose(m.state_scale, plant.state_scale)
    maps = _Maps(m, plant.operating_point().x, plant.nominal_input)
    for x, u in (([0.1, 0.5, 1e6], [0.2, 0.0]), ([0.0, -1e-4, -2e6], [-0.1, 50.0])):
        x, u = np.array(x), np.array(u)
        # the same RK4 in the same order of operations as plants._integrate: equal to the last bit
        # up to the compiler's freedom, 1e-15 relative
        assert_allclose(maps.f(x, u, False)[0], plant.step(x, u, 1e-3), rtol=1e-15, atol=0)
        assert_allclose(maps.h(x, u, False)[0], plant.output(x, u)[:1], rtol=0, atol=0)
        # points: the batched sigma-point map gives the same images
        P = np.vstack([x, 1.01 * x])
        assert_allclose(maps.points(P, u), np.vstack([maps.f(r, u, False)[0] for r in P]), rtol=1e-15)


def test_python_plant_model_differentiates_its_own_map():
    """The VCC's map F is one LSODA interval; its Jacobians are central differences of F. At rest
    they are the zero-order hold of the linearisation (to 0.5 % of the largest entry in the states'
    scales: measured 0.30 %, the differences' noise on LSODA's 1e-7 tolerance). On the rig's PRBS
    (sample 50) they match central differences of F integrated at rtol 1e-11 to 1e-3 of the largest
    entry (measured 4e-4): spectral radius 0.959, where expm(A(x_k) dt), the plant linearised at the
    start of the sample, has 1.81 (it made the EKF's NEES 546 for 11 states over 100 samples)."""
    plant = get_plant("vapor_compression")
    op = plant.operating_point()
    s = plant.state_scale
    R = np.diag(plant.output_scale**2) * 1e-4
    m = plant_model(plant, 1.0, R=R, disturbance={"N": 0.5})
    assert m.time == "discrete" and not m.compiled and m.nsub == 1
    assert m.f_jacobian is None and m.f_input_jacobian is None  # central differences of F
    maps = _Maps(m, op.x, op.u)
    assert not maps.fast
    out, Phi = maps.f(op.x, op.u, True)
    assert_allclose(out, plant.step(op.x, op.u, 1.0), rtol=1e-12)
    G = maps.input_gain(op.x, op.u)
    sysd = control.sample_system(plant.linearize(op), 1.0, "zoh")

    def scaled_error(J, ref, right):
        E, N = (M / s[:, None] * right[None, :] for M in (J - ref, ref))
        return float(np.abs(E).max() / np.abs(N).max())

    assert scaled_error(Phi, np.asarray(sysd.A), s) < 5e-3
    assert scaled_error(G[:, :1], np.asarray(sysd.B)[:, :1], np.ones(1)) < 5e-3  # the noisy input N
    # a transient state of the rig's PRBS
    exp = load_experiment(ROOT / "datasets" / "vapor_compression_prbs", samples=slice(0, 100))
    x, u = exp.x_true[50].copy(), exp.u[50].copy()
    Phi = _Maps(m, x, u).f(x, u, True)[1]
    tight = dataclasses.replace(plant.integrator, rtol=1e-11, atol_scale=1e-11)
    ref = np.empty((plant.nx, plant.nx))
    for j in range(plant.nx):
        h = 1e-4 * max(abs(x[j]), s[j])
        hi, lo = x.copy(), x.copy()
        hi[j], lo[j] = x[j] + h, x[j] - h
        ref[:, j] = (plant.step(hi, u, 1.0, integrator=tight) - plant.step(lo, u, 1.0, integrator=tight)) / (2 * h)
    assert scaled_error(Phi, ref, s) < 1e-3
    rho = float(np.max(np.abs(np.linalg.eigvals(Phi))))
    assert rho == pytest.approx(float(np.max(np.abs(np.linalg.eigvals(ref)))), rel=1e-4) and rho < 1.0
    A = np.asarray(plant.jacobians(x, u)[0])
    assert np.max(np.abs(np.linalg.eigvals(scipy.linalg.expm(A)))) > 1.5  # the start-point linearisation
    with pytest.raises(OptionError, match="nsub applies to compiled plants"):
        plant_model(plant, 1.0, R=R, nsub=4)


def test_linear_plant_model_maps_the_held_input_noise_through_gamma():
    plant = get_plant("rotary_vane")
    op = plant.operating_point()
    dt = 1e-3
    m = plant_linear_model(plant, dt, R=[[1e-8]], disturbance={"U": 0.01, "M_L": 2.0}, outputs=["psi"], op=op)
    Phi, Gam = sample_and_hold(plant.linearize(op).A, plant.linearize(op).B, dt)
    # the held input noise enters the sampled system exactly through the ZOH input matrix
    Qu = np.diag([0.01**2, 2.0**2])
    assert_allclose(m.Q, Gam @ Qu @ Gam.T, rtol=1e-10, atol=1e-10 * np.max(np.abs(m.Q)))
    assert_allclose(m.A, Phi, rtol=1e-10, atol=1e-12)
    assert_allclose(m.u0, op.u) and assert_allclose(m.y0, op.y[:1])
    assert m.state_names == plant.state_names and m.output_names == ("psi",)


def test_rig_noise_reads_the_sensors_and_the_disturbance():
    plant = get_plant("rotary_vane")
    exc = Excitation("prbs", 0.5, 1e-3, {"U": 0.1}, clock=0.05, seed=4)
    sensors = {
        "psi": Sensor(resolution=COUNT),  # quantised without noise: flagged
        "omega": Sensor(snr_db=30.0),
        "p": Sensor(noise_std=1e4, bias=5e3),
    }
    exp = experiment(plant, exc, sensors=sensors, disturbance={"M_L": 3.0})
    n = rig_noise(exp)
    assert n.measurement["psi"] == pytest.approx(COUNT**2 / 12, rel=1e-12)
    assert n.measurement["p"] == pytest.approx(1e8, rel=1e-12)
    # the SNR sensor: sigma^2 = var(y) / (1 + 10^(SNR/10)) with var(y) from the record; the rig set
    # sigma from var(y_true) exactly, and var(y) = var(y_true) + sigma^2 up to the sample
    # covariance of signal and noise, relative 2 / sqrt(N) = 9 % at N = 500
    true = float(np.std(exp.x_true[:, 1])) ** 2 * 10 ** (-3.0)
    assert n.measurement["omega"] == pytest.approx(true, rel=0.1)
    assert n.disturbance == {"M_L": 3.0}
    assert any("psi" in s and "not white" in s for s in n.notes)
    assert any(s.startswith("p: bias") for s in n.notes)
    assert_allclose(np.diag(n.R(["p", "psi"])), [1e8, COUNT**2 / 12])
    with pytest.raises(DataError, match="no sensor model"):
        n.R(["torque"])
    ideal = rig_noise(experiment(plant, exc))
    with pytest.raises(DataError, match="ideal"):
        ideal.R(["psi"])


# --------------------------------------------------------------------------------------------
# input noise, measured outputs and smoothers on a linear model (exact references)
# --------------------------------------------------------------------------------------------
RNG = np.random.default_rng(11)
LIN_A = 0.9 * np.linalg.qr(RNG.normal(size=(3, 3)))[0]
LIN_B = RNG.normal(size=(3, 2))
LIN_C = RNG.normal(size=(4, 3))  # h computes four outputs; two of them are measured
MEAS = (3, 1)
QU = np.diag([0.04, 0.0])  # noise on the first input only
Q0 = 1e-3 * np.eye(3)
R2 = np.diag([0.05, 0.02])


def lin_f(x, u, p, out):
    out[:] = LIN_A @ x + LIN_B @ u


def lin_h(x, u, p, out):
    out[:] = LIN_C @ x


def lin_g(x, u, p, G):
    G[:, :] = LIN_B


def linear_nonlinear(**changes) -> NonlinearModel:
    kw = {
        "f": lin_f,
        "h": lin_h,
        "nx": 3,
        "nu": 2,
        "ny": 2,
        "Q": Q0,
        "R": R2,
        "dt": 0.1,
        "input_noise": QU,
        "h_outputs": 4,
        "measured": MEAS,
        "input_names": ("a", "b"),
        "output_names": ("y3", "y1"),
    }
    return NonlinearModel(**{**kw, **changes})


@pytest.fixture(scope="module")
def linear_record():
    """A record of the linear model with the input noise held on input a, and its KF reference."""
    rng = np.random.default_rng(5)
    N = 400
    u = rng.normal(size=(N, 2))
    x, X, Y = np.zeros(3), np.empty((N, 3)), np.empty((N, 2))
    for k in range(N):
        X[k] = x
        Y[k] = LIN_C[list(MEAS)] @ x + rng.multivariate_normal(np.zeros(2), R2)
        d = np.array([0.2 * rng.normal(), 0.0])
        x = LIN_A @ x + LIN_B @ (u[k] + d) + rng.multivariate_normal(np.zeros(3), Q0)
    exp = Experiment(u=u, y=Y, dt=0.1, input_names=["a", "b"], output_names=["y3", "y1"])
    ref = LinearGaussianModel(
        A=LIN_A, B=LIN_B, C=LIN_C[list(MEAS)], Q=Q0 + LIN_B @ QU @ LIN_B.T, R=R2, dt=0.1,
        input_names=["a", "b"], output_names=["y3", "y1"],
    )  # fmt: skip
    return exp, X, ref


FIELDS = ("x_filt", "P_filt", "x_pred", "P_pred", "innovations", "S", "nis", "x_smooth", "P_smooth")


def close(a, b, rtol):
    assert_allclose(a, b, rtol=rtol, atol=rtol * float(np.max(np.abs(b))))


@pytest.mark.parametrize(
    "changes, rtol",
    [
        # dF/du given: filterpy's EKF performs the Kalman filter's operations in another summation
        # order, with Q_k = Q + G Qu G^T formed anew each sample; the differences reach 5e-11 of
        # the NIS (whose innovations pass near zero) after 400 samples: 1e-10
        ({"f_input_jacobian": lin_g}, 1e-10),
        # by central differences of a linear map: exact up to rounding / step, eps^(2/3) ~ 4e-11
        # relative to the map, amplified a little through the recursion: 1e-8
        ({}, 1e-8),
    ],
)
def test_ekf_input_noise_and_measured_outputs_are_the_kalman_filter(linear_record, changes, rtol):
    exp, X, ref = linear_record
    m = linear_nonlinear(**changes)
    x0, P0 = np.zeros(3), np.eye(3)
    kf = kalman_filter(exp, ref, x0=x0, P0=P0, smooth=True)
    ekf = extended_kalman_filter(exp, m, x0=x0, P0=P0, smooth=True)
    assert ekf.backend == "filterpy"
    for key in FIELDS:
        close(getattr(ekf, key), getattr(kf, key), rtol)


def test_ukf_input_noise_and_its_smoother_are_the_kalman_filters(linear_record):
    exp, X, ref = linear_record
    x0, P0 = np.zeros(3), np.eye(3)
    kf = kalman_filter(exp, ref, x0=x0, P0=P0, smooth=True)
    ukf = unscented_kalman_filter(exp, linear_nonlinear(f_input_jacobian=lin_g), x0=x0, P0=P0, smooth=True)
    # the unscented transform and its cross-covariance are exact for a linear map; sums over
    # sigma points and the P - K S K^T update differ from the Joseph form by rounding (measured
    # 5e-15 of each quantity's scale): 1e-12
    for key in FIELDS:
        close(getattr(ukf, key), getattr(kf, key), 1e-12)


def test_fast_and_filterpy_ekf_agree_on_the_plant():
    plant = get_plant("rotary_vane")
    exp = vane_record(Excitation("prbs", 0.3, 1e-3, {"U": 0.15}, clock=0.05, seed=2))
    m = vane_model(exp)
    x0, P0 = prior(exp)
    kw = {"x0": x0, "P0": P0, "smooth": True}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConsistencyWarning)  # 300 samples from a wide prior
        fast = extended_kalman_filter(exp, m, backend="fast", **kw)
        ref = extended_kalman_filter(exp, m, backend="filterpy", **kw)
    # the same compiled map; the recursion's arithmetic differs in summation order, amplified by
    # the finite-difference Jacobians' 1/step (about 2e5): 1e-6 of each quantity's scale
    for key in FIELDS:
        close(getattr(fast, key), getattr(ref, key), 1e-6)
    assert plant.nx == fast.nx


# --------------------------------------------------------------------------------------------
# the UKF's Cholesky recovery and a diverging filter on the plant
# --------------------------------------------------------------------------------------------
def test_ukf_repairs_a_singular_prior_on_the_plant():
    exp = vane_record(Excitation("prbs", 0.3, 1e-3, {"U": 0.15}, clock=0.05, seed=6))
    x0, P0 = prior(exp)
    P0[2, 2] = 0.0  # the pressure taken as known: a singular prior, which has no Cholesky factor
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConsistencyWarning)
        res = unscented_kalman_filter(exp, vane_model(exp), x0=x0, P0=P0, x_true=exp.x_true)
    # repaired (nearest positive definite) and reported, not raised
    assert res.spd_repairs >= 1 and res.repair_steps[0] == 0
    assert np.all(np.isfinite(res.x_filt)) and np.all(np.isfinite(res.P_filt))


def test_a_wrong_plant_makes_the_filter_warn():
    exp = vane_record(Excitation("prbs", 0.5, 1e-3, {"U": 0.15}, clock=0.05, seed=8))
    plant = get_plant("rotary_vane")
    wrong = get_plant("rotary_vane", plant.params.replace(J=3 * plant.params.J, M_C=0.0))
    noise = rig_noise(exp)
    m = plant_model(wrong, exp.dt, R=noise.R(["psi"]), disturbance=noise.disturbance, outputs=["psi"])
    x0, P0 = prior(exp)
    with pytest.warns(ConsistencyWarning, match="EKF: time-averaged NIS .* overconfident or diverging"):
        extended_kalman_filter(exp, m, x0=x0, P0=P0)


# --------------------------------------------------------------------------------------------
# process noise from the NIS equation, and the state map
# --------------------------------------------------------------------------------------------
def test_tune_process_noise_finds_the_level_of_a_gaussian_model(cases):
    base = cases.random_gaussian_model(3, 1, 2, 21)
    shape = np.diag([1.0, 0.5, 2.0])
    true = base.with_noise(Q=0.04 * shape, R=base.R)
    exp, _ = cases.simulate(true, 3000, 21)
    tuned = tune_process_noise(exp, base.with_noise(Q=np.zeros((3, 3)), R=base.R), shape)
    assert tuned.nis_mean == pytest.approx(2.0, abs=1e-3)
    # the mean NIS of N = 3000 samples scatters by sqrt(2 ny / N) = 3.7 % of ny; its slope in log
    # s is below one, so the level is found within about 25 % (measured: 0.042)
    assert tuned.scale == pytest.approx(0.04, rel=0.25)
    with pytest.raises(SolverError, match="does not cross"):
        tune_process_noise(exp, true.with_noise(Q=100 * shape, R=base.R), shape)


def test_fit_state_map_recovers_an_affine_map():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(200, 3))
    T = rng.normal(size=(2, 3))
    c = np.array([300.0, 280.0])
    z = x @ T.T + c
    smap = fit_state_map(x, z, names=["Ta", "Tb"])
    assert_allclose(smap.T, T, atol=1e-12) and assert_allclose(smap.c, c, rtol=1e-13)
    assert_allclose(smap.r2, 1.0, atol=1e-12)
    P = np.broadcast_to(np.eye(3), (200, 3, 3))
    zz, Pz = smap.apply(x, P)
    assert_allclose(zz, z, rtol=1e-12) and assert_allclose(Pz[0], T @ T.T + smap.residual_cov, rtol=1e-12)
    with pytest.raises(DimensionError, match="should be"):
        smap.apply(x[:, :2])
    with pytest.raises(DimensionError, match="cannot fit"):
        fit_state_map(x[:4], z[:4])


# --------------------------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------------------------
VANE = {"R": [[1e-8]], "outputs": ["psi"], "disturbance": {"U": 0.01}}


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"R": [[-1e-8]]}, DataError, "R has a negative variance"),
        ({"R": np.eye(2)}, DimensionError, r"R has shape \(2, 2\) but should be \(1, 1\)"),
        ({"Q": [[1, 2, 0], [2, 1, 0], [0, 0, 1]]}, DataError, "Q is not positive semidefinite"),
        ({"Q": np.eye(2)}, DimensionError, r"Q has shape \(2, 2\) but should be \(3, 3\)"),
        ({"outputs": ["torque"]}, DataError, "has no output"),
        ({"outputs": []}, DimensionError, "outputs is empty"),
        ({"outputs": ["psi", "psi"]}, DataError, "not unique"),
        ({"disturbance": {"valve": 0.1}}, DataError, "has no input 'valve'"),
        ({"disturbance": {"U": -0.1}}, DataError, "finite and >= 0"),
        ({"nsub": 0}, OptionError, "nsub=0"),
    ],
)
def test_bad_plant_model_is_refused(kwargs, exc, match):
    plant = get_plant("rotary_vane")
    with pytest.raises(exc, match=match):
        plant_model(plant, 1e-3, **{**VANE, **kwargs})


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"R": [[0.0]]}, DataError, "R has a zero variance"),
        ({"dt": 0.0}, DataError, "positive sample time"),
        ({"op": "trim"}, OptionError, "OperatingPoint"),
        ({"disturbance": {"U": float("nan")}}, DataError, "finite"),
    ],
)
def test_bad_linear_plant_model_is_refused(kwargs, exc, match):
    plant = get_plant("rotary_vane")
    args = {**VANE, "dt": 1e-3, **kwargs}
    dt = args.pop("dt")
    with pytest.raises(exc, match=match):
        plant_linear_model(plant, dt, **args)


@pytest.mark.parametrize(
    "changes, exc, match",
    [
        ({"measured": (0, 4)}, DataError, "distinct indices into h's 4 outputs"),
        ({"measured": (1,)}, DimensionError, "measured has 1 indices but ny=2"),
        ({"measured": None}, DimensionError, "h writes 4 outputs but ny=2"),
        ({"h_outputs": 0}, DimensionError, "h_outputs=0"),
        ({"input_noise": np.diag([-1.0, 0.0])}, DataError, "input_noise has a negative variance"),
        ({"input_noise": np.eye(3)}, DimensionError, "input_noise has shape"),
        ({"input_scale": [1.0, 0.0]}, DataError, "input_scale must be positive"),
        ({"f_input_jacobian": lin_g, "time": "continuous"}, OptionError, "f_input_jacobian is for discrete"),
        ({"f_input_jacobian": "B"}, DataError, "not a function"),
    ],
)
def test_bad_nonlinear_model_fields_are_refused(changes, exc, match):
    with pytest.raises(exc, match=match):
        linear_nonlinear(**changes)


def test_bad_filter_input_on_a_plant_model(linear_record):
    exp, X, _ = linear_record
    m = linear_nonlinear()
    with pytest.raises(DataError, match="lack the model's input"):
        extended_kalman_filter(select(exp, inputs=["a"]), m, x0=np.zeros(3), P0=np.eye(3))
    with pytest.raises(DimensionError, match=r"x_true has shape \(400, 2\)"):
        extended_kalman_filter(exp, m, x0=np.zeros(3), P0=np.eye(3), x_true=X[:, :2])
    with pytest.raises(OptionError, match="smooth"):
        unscented_kalman_filter(exp, m, x0=np.zeros(3), P0=np.eye(3), smooth="yes")  # type: ignore[arg-type]
    with pytest.raises(DataError, match="plants.base.Plant"):
        plant_model("rotary_vane", 1e-3, R=[[1.0]])  # type: ignore[arg-type]


# --------------------------------------------------------------------------------------------
# the command line: sysid estimate DATA --plant NAME --filter ekf|ukf|kf
# --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def vane_files(tmp_path_factory):
    """A 1 s rig record of the rotary vane (encoder only, with the disturbance in its provenance)."""
    d = tmp_path_factory.mktemp("vane")
    exp = vane_record(Excitation("prbs", 1.0, 1e-3, {"U": 0.15}, clock=0.05, seed=9))
    write_dataset(exp, d / "vane")
    return d, load_experiment(d / "vane")


def cli(capsys, argv):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def read_csv(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


@pytest.mark.parametrize("filt", ["ekf", "ukf"])
def test_cli_filters_a_plant_record(capsys, vane_files, filt):
    d, exp = vane_files
    out = d / f"{filt}.csv"
    code, stdout, err = cli(
        capsys,
        ["estimate", str(d / "vane"), "--plant", "rotary_vane", "--filter", filt, "--smooth", "--truth",
         "--json", "-o", str(out)],
    )  # fmt: skip
    assert code == 0, err
    header, table = read_csv(out)
    assert header == ["t", "psi", "omega", "p", "psi_std", "omega_std", "p_std", "psi_innovation", "nis"]
    # the defaults are the record's sensors and disturbance and the steady-state prior: the same
    # filter as the library call with them, to the last bit (repr floats read back exactly)
    x0, P0 = prior(exp)
    fn = extended_kalman_filter if filt == "ekf" else unscented_kalman_filter
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConsistencyWarning)
        ref = fn(exp, vane_model(exp), x0=x0, P0=P0, smooth=True)
    assert np.array_equal(table[:, 1:4], ref.x_smooth)
    assert np.array_equal(table[:, 4:7], ref.std("smoothed"))
    assert np.array_equal(table[:, 0], exp.t)
    fig = json.loads(stdout)
    assert fig["plant"] == "rotary_vane" and fig["measured"] == ["psi"] and fig["kind"] == filt
    assert fig["disturbance_std"] == {"U": 0.01} and fig["smoothed"] is True
    assert fig["R"] == pytest.approx([SIGMA_PSI**2 + COUNT**2 / 12], rel=1e-12)
    assert "nees" in fig and fig["nees"]["dof"] == 3


def test_cli_kalman_filter_on_the_linearised_plant(capsys, vane_files):
    d, exp = vane_files
    out = d / "kf.csv"
    code, stdout, err = cli(
        capsys, ["estimate", str(d / "vane"), "--plant", "rotary_vane", "--filter", "kf", "-o", str(out)]
    )
    assert code == 0, err
    # a linear model of the 0.5 rad/s trim cannot follow the friction reversals of the PRBS: the
    # consistency check says so on stderr (a warning, not an error: the estimates are written)
    assert "warning: Kalman filter: time-averaged NIS" in err
    assert "INCONSISTENT" in stdout
    plant = get_plant("rotary_vane")
    op = plant.operating_point()
    _, table = read_csv(out)
    model = plant_linear_model(plant, exp.dt, R=rig_noise(exp).R(["psi"]), disturbance=DIST, outputs=["psi"], op=op)
    x0, P0 = prior(exp)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConsistencyWarning)
        ref = kalman_filter(exp, model, x0=x0 - op.x, P0=P0)
    # written as absolute states: the operating point plus the deviations
    assert np.array_equal(table[:, 1:4], ref.x_filt + op.x)


def test_cli_warns_on_a_diverging_plant_filter(capsys, vane_files):
    d, _ = vane_files
    out = d / "tight.csv"
    # measurement noise claimed 1e6 times smaller than the encoder's: NIS far outside its band
    code, stdout, err = cli(
        capsys, ["estimate", str(d / "vane"), "--plant", "rotary_vane", "--r", "4e-14", "-o", str(out)]
    )
    assert code == 0 and out.exists()
    assert "warning: EKF: time-averaged NIS" in err and "overconfident or diverging" in err


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--plant", "nope"], "unknown plant 'nope'"),
        (["--plant", "servo_cylinder"], "are not outputs of servo_cylinder"),
        (["--plant", "rotary_vane", "--r", "1e-8,1e-8"], "--r has 2 values but 1 are needed"),
        (["--plant", "rotary_vane", "--r=-1e-8"], "R has a negative variance"),
        (["--plant", "rotary_vane", "--q", "1,-1,1"], "Q has a negative variance"),
        (["--plant", "rotary_vane", "--input-noise", "1,2,3"], "--input-noise has 3 values but 2"),
        (["--plant", "rotary_vane", "--input-noise=-1,0"], "--input-noise variances must be >= 0"),
        (["--plant", "rotary_vane", "--input-noise", "0"], "no process noise"),
        (["--plant", "rotary_vane", "--x0", "1,2"], "--x0 has 2 values but 3"),
        (["--plant", "rotary_vane", "--p0", "0.1,-1,1"], "P0 has a negative variance"),
        (["--plant", "rotary_vane", "--filter", "ukf", "--backend", "fast"], "--backend applies to kf"),
        (["--plant", "rotary_vane", "--filter", "ss", "--p0", "1"], "--p0 applies to --filter kf"),
        (["--plant", "rotary_vane", "--filter", "ekf", "--q", "x"], "--q 'x' must be a number"),
    ],
)
def test_cli_bad_plant_options(capsys, vane_files, extra, match):
    d, _ = vane_files
    out = d / "bad.csv"
    code, stdout, err = cli(capsys, ["estimate", str(d / "vane"), *extra, "-o", str(out)])
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and match in lines[0], err
    assert not out.exists()


@pytest.mark.parametrize("name", ["swashplate_pump", "rotary_vane", "servo_cylinder"])
def test_steady_state_filter_does_not_depend_on_the_state_units(name):
    """A plant's linearised model in SI units (Pa beside rad) and with its states in their typical
    scales: the same filter. The pump's was refused in SI units (Riccati residual 1.05e-8 of the
    largest entry, the tolerance 1e-8) before the equation was solved and checked balanced."""
    from estimators.kalman import steady_state

    p = get_plant(name)
    dt, t = p.rig_defaults.dt, p.state_scale
    R = np.diag((1e-2 * p.output_scale) ** 2)
    dist = {k: 0.02 * a for k, a in p.rig_defaults.amplitude.items() if a > 0}
    m = plant_linear_model(p, dt, R=R, Q=np.diag((1e-4 * t) ** 2), disturbance=dist)
    A, B, C = (np.asarray(a) for a in (m.A, m.B, m.C))
    ms = LinearGaussianModel(A=A * (t[None, :] / t[:, None]), B=B / t[:, None], C=C * t[None, :], D=m.D,
                             Q=np.asarray(m.Q) / np.outer(t, t), R=m.R, dt=dt)  # fmt: skip
    s0, s1 = steady_state(m), steady_state(ms)
    # rel 1e-8: the pump's P agrees to 6e-10 of its largest entry (the DARE's own accuracy)
    P0 = np.asarray(s0.P_pred) / np.outer(t, t)
    assert_allclose(P0, s1.P_pred, rtol=0, atol=1e-8 * np.abs(s1.P_pred).max())
    assert_allclose(np.sort_complex(s0.poles), np.sort_complex(s1.poles), rtol=0, atol=1e-8)


@pytest.fixture(scope="module")
def servo_record():
    p = get_plant("servo_cylinder")
    exp = experiment(
        p, Excitation("prbs", 0.5, 1e-3, {"i": 2e-3}, clock=5e-3, seed=1),
        sensors={k: Sensor(snr_db=40.0) for k in ("x", "F", "v", "pL")},
    )  # fmt: skip
    return p, exp, plant_model(p, 1e-3, R=np.diag((exp.y.std(0) * 1e-2) ** 2))  # Q = 0


def test_a_collapsed_covariance_makes_the_nees_an_error_that_names_the_fix(servo_record):
    """With Q = 0 the EKF's covariance becomes singular within a few samples (its correlation
    matrix too, so this is not a scaling artefact): the filter runs, and its NEES is refused with
    the reason and the fix instead of a bare linear-algebra message."""
    p, exp, nm = servo_record
    x0, P0 = exp.x_true[0], np.diag((0.01 * p.state_scale) ** 2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConsistencyWarning)
        res = extended_kalman_filter(exp, nm, x0=x0, P0=P0)
        assert np.all(np.isfinite(res.x_filt))
        with pytest.raises(DataError, match=r"NEES is undefined: .*give the model process noise Q > 0"):
            extended_kalman_filter(exp, nm, x0=x0, P0=P0, x_true=exp.x_true)


def test_a_diverging_ukf_is_a_solver_error(servo_record):
    """A prior scaled by the state values (0 for a centred spool) sends the sigma points far
    outside the plant's domain; the covariance becomes non-finite, which is reported with the
    sample, not as scipy's 'array must not contain infs or NaNs'."""
    _, exp, nm = servo_record
    x0 = exp.x_true[0]
    P0 = np.diag((np.abs(x0) * 0.01 + 1e-9) ** 2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(SolverError, match=r"the UKF failed at sample \d+"):
            unscented_kalman_filter(exp, nm, x0=x0, P0=P0)


def test_plant_filter_helpers_refuse_bad_input(servo_record):
    p, exp, _ = servo_record
    with pytest.raises(DataError, match="non-finite"):
        sample_and_hold([[np.nan]], [[1.0]], 1.0)
    with pytest.raises(DataError, match="not numeric"):
        plant_initial_state(p, ["a"])
    lin = plant_linear_model(p, exp.dt, R=np.diag((exp.y.std(0) * 1e-2) ** 2))
    with pytest.raises(DataError, match="pass one sysid.data.Experiment"):
        tune_process_noise([exp], lin, np.eye(p.nx))
    with pytest.raises(OptionError, match="two numbers"):
        tune_process_noise(exp, lin, np.eye(p.nx), bracket=(1e-9, "x"))
    rng = np.random.default_rng(0)
    x, z = rng.standard_normal((50, 2)), rng.standard_normal((50, 2))
    with pytest.raises(OptionError, match="not a string"):
        fit_state_map(x, z, names="ab")
    with pytest.raises(OptionError, match="repeat a name"):
        fit_state_map(x, z, names=["a", "a"])
    with pytest.raises(DataError, match="numeric"):
        fit_state_map("a", "b")
    m = fit_state_map(x, z)
    with pytest.raises(DataError, match="x has non-finite"):
        m.apply(np.full((3, 2), np.nan))
