"""Formulas of reduction.compare and of balanced residualisation that the other tests leave loose.

Each test pins one figure against an independent reference (python-control's frequency response,
numpy's matrix 2-norm, closed forms of first- and second-order systems and of partial fractions),
so that a change of the formula, not just of its accuracy, is caught:

* the relative frequency-response error is normalised by ``sigma_max(G)`` (not ``sigma_min``),
  which only a MIMO model distinguishes;
* the bandwidth crossing is interpolated in ``log w`` (the docstring's promise), checked on a
  three-point grid where linear and logarithmic interpolation differ by a factor 6.6;
* the grid H-infinity norm used for models with an integrator is refined by a golden-section
  search for the *maximum* between the coarse grid points around the grid peak;
* the default step horizon leaves out near-integrators (modes slower than 1e-3 of the fastest);
* balanced residualisation down to the kept unstable modes of a discrete model keeps the
  steady-state gain ``G(1)`` (``(I - A_s)^-1``, not ``(-A_s)^-1``).
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from reduction import balanced_reduction, compare
from reduction.compare import _difference, _grid_norm
from sysid.models import statespace


def siso(A, B, C, D, dt=0.0):
    return statespace(A, B, C, D, dt, input_names=["u"], output_names=["y"])


# ---------------------------------------------------------------------------------------------
# relative error: sigma_max(G - Gr) / sigma_max(G)
# ---------------------------------------------------------------------------------------------
def test_relative_error_is_normalised_by_the_largest_singular_value(mk):
    G = mk.random_stable(3, 4, 2, 2)
    red = balanced_reduction(G, 2)
    c = compare(G, red.sys)
    # reference: python-control's frequency responses, (ny, nu, nw), and numpy's matrix 2-norm
    F = np.asarray(control.frequency_response(G, c.omega).complex)
    Fr = np.asarray(control.frequency_response(red.sys, c.omega).complex)
    ref = np.linalg.norm(F - Fr, 2, axis=(0, 1)) / np.linalg.norm(F, 2, axis=(0, 1))
    np.testing.assert_allclose(c.rel_error, ref, rtol=1e-9)  # measured: 4.0e-14 relative
    # the test has teeth: normalised by sigma_min instead, the figure is 1.8 to 8.7 times as large
    alt = np.linalg.norm(F - Fr, 2, axis=(0, 1)) / np.linalg.norm(F, -2, axis=(0, 1))
    assert np.min(alt / ref) > 1.5  # measured: 1.79
    assert c.peak_rel_error == pytest.approx(ref.max(), rel=1e-9)


# ---------------------------------------------------------------------------------------------
# bandwidth: the first crossing of rel_tol, interpolated in log w
# ---------------------------------------------------------------------------------------------
def test_bandwidth_crossing_is_interpolated_in_log_frequency():
    # G = 1/(s + 1) against the static Gr = 1: |G - Gr| / |G| = |1 - (1 + jw)| = w exactly
    G = siso([[-1.0]], [[1.0]], [[1.0]], [[0.0]])
    Gr = siso(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[1.0]])
    c = compare(G, Gr, omega=[0.01, 1.0, 10.0], t_final=5.0)
    np.testing.assert_allclose(c.rel_error, [0.01, 1.0, 10.0], rtol=1e-12)  # measured: exact
    # 0.1 is crossed between (w, rel) = (0.01, 0.01) and (1, 1): fraction f = 0.09 / 0.99 = 1/11 of
    # the way in log w, bw = 0.01 * (1 / 0.01)^(1/11) = 10^(-2 + 2/11) = 0.015199 rad/s (interpolated
    # in w instead, the same fraction gives 0.01 + 0.99/11 = 0.1 rad/s)
    assert c.bandwidth == pytest.approx(10 ** (-2 + 2 / 11), rel=1e-12)  # measured: 0.0151991108295


# ---------------------------------------------------------------------------------------------
# grid H-infinity norm (a model with an integrator): golden-section refinement of the maximum
# ---------------------------------------------------------------------------------------------
W0, ZETA = 1.05, 0.01


def integrator_and_resonance(k):
    """1/s + k w0^2 / (s^2 + 2 zeta w0 s + w0^2) + 3/(s + 3); states (integral, x, v, lag)."""
    A = np.zeros((4, 4))
    A[1:3, 1:3] = [[0.0, 1.0], [-(W0**2), -2.0 * ZETA * W0]]
    A[3, 3] = -3.0
    return siso(A, [[1.0], [0.0], [W0**2], [3.0]], [[1.0, k, 0.0, 1.0]], [[0.0]])


def test_grid_hinf_error_is_refined_to_the_peak_between_grid_points():
    # full and reduced share the integrator, the lag and the resonance's poles, so that both are
    # "unstable" (grid method) while G - Gr = 0.2 w0^2 / (s^2 + 2 zeta w0 s + w0^2) exactly: a peak
    # of 0.2 / (2 zeta sqrt(1 - zeta^2)) at w0 sqrt(1 - 2 zeta^2), 0.02 rad/s wide, between the
    # points of a grid spaced by a factor 1.26
    G, Gr = integrator_and_resonance(1.0), integrator_and_resonance(0.8)
    grid = np.logspace(-2, 2, 41)
    # compare() sees that the unstable parts are equal and takes the Hamiltonian norm of the stable
    # parts; the grid method is what it falls back on otherwise, tested here on the same difference
    exact = compare(G, Gr, omega=grid, t_final=10.0)
    assert exact.hinf_method == "hamiltonian (stable parts; the unstable parts are equal)"
    hinf, w_hinf = _grid_norm(*_difference(G, Gr), 0.0, grid)
    peak = 0.2 / (2 * ZETA * math.sqrt(1 - ZETA**2))
    w_peak = W0 * math.sqrt(1 - 2 * ZETA**2)
    E = control.frequency_response(G - Gr, grid)  # python-control's parallel model and evaluation
    coarse = np.abs(np.asarray(E.complex)).max()
    assert coarse < 0.25 * peak  # measured: 2.107 against 10.0005: the grid alone misses the peak
    # reference: a 1e5-point grid, +- 5 resonance widths around the peak (spacing 2e-6 rad/s,
    # relative sag of sigma_max between its points ~ (1e-6 / (zeta w0))^2 / 2 = 5e-9)
    wd = np.linspace(w_peak - 5 * 2 * ZETA * W0, w_peak + 5 * 2 * ZETA * W0, 100_000)
    dense = np.abs(np.asarray(control.frequency_response(G - Gr, wd).complex)).max()
    assert dense == pytest.approx(peak, rel=1e-8)  # measured: 5.0e-9 below the closed form (the sag)
    assert hinf == pytest.approx(dense, rel=1e-6)  # measured: 5.0e-9 above it
    assert hinf == pytest.approx(peak, rel=1e-10)  # measured: 10.0005000375031, 6e-15 relative
    assert w_hinf == pytest.approx(w_peak, rel=1e-6)  # measured: 1.04989499 rad/s, 9e-11 relative
    assert exact.hinf_error == pytest.approx(peak, rel=1e-9) and exact.hinf_error_omega == pytest.approx(w_peak)


# ---------------------------------------------------------------------------------------------
# default step horizon
# ---------------------------------------------------------------------------------------------
def test_default_step_horizon_leaves_out_near_integrators():
    # the servo-cylinder case of _default_t_final's docstring: 0.0038 rad/s beside 5060 rad/s;
    # 0.0038 < 1e-3 * 5060 = 5.06, so the horizon is 6 / 5060 s (with the slow mode, 1579 s)
    G = siso(np.diag([-0.0038, -5060.0]), [[1.0], [5060.0]], [[1.0, 1.0]], [[0.0]])
    c = compare(G, G)
    assert c.t[-1] == pytest.approx(6.0 / 5060.0, rel=1e-12)  # measured: 0.00118577075099
    # a slow mode above the 1e-3 threshold is not left out: 6 / 10 s
    G2 = siso(np.diag([-10.0, -5060.0]), [[1.0], [5060.0]], [[1.0, 1.0]], [[0.0]])
    assert compare(G2, G2).t[-1] == pytest.approx(0.6, rel=1e-12)  # measured: 0.6


# ---------------------------------------------------------------------------------------------
# balanced residualisation down to the unstable part (discrete): DC gain G(1) kept
# ---------------------------------------------------------------------------------------------
def test_residualising_all_stable_states_of_a_discrete_model_keeps_its_dc_gain():
    # G(z) = D + sum_i c_i b_i / (z - p_i), poles 1.2 (unstable, kept) and 0.6, -0.4, in a random basis
    p = np.array([1.2, 0.6, -0.4])
    b = np.array([0.7, 1.3, -0.9])
    cc = np.array([1.1, 0.8, 1.5])
    D = 0.25
    T = np.random.default_rng(5).standard_normal((3, 3))
    A = T @ np.diag(p) @ np.linalg.inv(T)
    G = siso(A, T @ b[:, None], cc[None, :] @ np.linalg.inv(T), [[D]], dt=0.1)
    red = balanced_reduction(G, 1, method="residualize", unstable="keep")
    assert red.n_unstable == 1 and red.sys.nstates == 1
    np.testing.assert_allclose(red.sys.A, [[1.2]], rtol=1e-12)  # measured: 1.2 to rounding
    # the stable part collapses to its steady-state gain Gs(1) = D + sum_stable c_i b_i / (1 - p_i)
    # = 1.885714 (with (-A_s)^-1, Gs(0) = -4.858333 instead); the unstable part stays 0.77 / (z - 1.2)
    gs1 = D + np.sum((cc * b / (1 - p))[1:])
    np.testing.assert_allclose(red.sys.D, [[gs1]], rtol=1e-10)  # measured: 1.88571428571
    # reference: python-control's dcgain (G(z = 1)) of both and the closed form of G(1)
    g1 = D + np.sum(cc * b / (1 - p))
    assert control.dcgain(red.sys) == pytest.approx(g1, rel=1e-10)  # measured: -1.96428571429
    assert control.dcgain(G) == pytest.approx(g1, rel=1e-10)
    # and on the unit circle the reduced model is Gs(1) + 0.77 / (z - 1.2)
    z = np.exp(1j * np.array([0.3, 1.0, math.pi]))
    np.testing.assert_allclose(red.sys(z).ravel(), gs1 + cc[0] * b[0] / (z - p[0]), rtol=1e-10)
