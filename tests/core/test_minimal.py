"""sysid.models.minimal_realization against control.minreal (SLICOT TB01PD) and by construction."""

from __future__ import annotations

import control
import numpy as np
import pytest

from sysid.models import minimal_realization, statespace, tf_to_ss


def _with_hidden_modes(seed: int, n_min: int, n_unreach: int, n_unobs: int, dt: float):
    """A minimal random system padded with unreachable and unobservable modes, in a random basis."""
    rng = np.random.default_rng(seed)  # (control.rss draws from numpy's global state: not reproducible)
    poles = rng.uniform(-0.9, 0.9, n_min) if dt else -rng.uniform(0.5, 5, n_min)
    T1 = rng.standard_normal((n_min, n_min))
    A1 = T1 @ np.diag(poles) @ np.linalg.inv(T1)
    B1, C1, D = rng.standard_normal((n_min, 2)), rng.standard_normal((2, n_min)), rng.standard_normal((2, 2))
    core = statespace(A1, B1, C1, D, dt)
    nu, nr = n_unreach, n_unobs
    n = n_min + nu + nr
    A = np.zeros((n, n))
    A[:n_min, :n_min] = A1
    A[n_min : n_min + nu, n_min : n_min + nu] = np.diag(rng.uniform(-0.9, 0.9, nu) if dt else -rng.uniform(0.5, 5, nu))
    A[n_min + nu :, n_min + nu :] = np.diag(rng.uniform(-0.9, 0.9, nr) if dt else -rng.uniform(0.5, 5, nr))
    B = np.zeros((n, 2))
    B[:n_min] = B1
    B[n_min + nu :] = rng.standard_normal((nr, 2))  # reachable but not observable
    C = np.zeros((2, n))
    C[:, :n_min] = C1
    C[:, n_min : n_min + nu] = rng.standard_normal((2, nu))  # observable but not reachable
    T = rng.standard_normal((n, n))
    Ti = np.linalg.inv(T)
    return statespace(Ti @ A @ T, Ti @ B, C @ T, D, dt), core


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("dt", [0.0, 0.1])
def test_removes_exactly_the_hidden_modes(seed, dt):
    sys, core = _with_hidden_modes(seed, 3, 2, 2, dt)
    m = minimal_realization(sys)
    assert m.nstates == 3
    w = np.logspace(-1, 1, 20)
    pts = np.exp(1j * w * dt) if dt else 1j * w
    g, gm = (np.stack([np.asarray(s(z)) for z in pts]) for s in (sys, m))
    np.testing.assert_allclose(gm, g, rtol=1e-7, atol=1e-9)  # the transfer function is unchanged
    assert m.dt == sys.dt and m.input_labels == sys.input_labels


def test_agrees_with_slicot():
    pytest.importorskip("slycot", reason="control.minreal of a state-space model needs slycot")
    w = np.logspace(-1, 1, 20)
    for seed in range(5):
        sys, _ = _with_hidden_modes(seed, 4, 1, 2, 0.0)
        ours, theirs = minimal_realization(sys), control.minreal(sys, verbose=False)
        # TB01PD's default tolerance sometimes keeps a nearly hidden mode (5 of 7 states where 4
        # are minimal, seed 1); both realise the same transfer function
        assert ours.nstates == 4 <= theirs.nstates
        g1, g2 = (np.stack([np.asarray(m(1j * wk)) for wk in w]) for m in (ours, theirs))
        np.testing.assert_allclose(g1, g2, rtol=1e-7, atol=1e-9)


def test_minimal_system_is_returned_unchanged():
    sys = statespace([[-1.0, 0.0], [0.0, -2.0]], [[1.0], [1.0]], [[1.0, 1.0]], [[0.0]], 0)
    assert minimal_realization(sys) is sys


def test_mixed_units_do_not_decide_the_rank():
    # a pressure state in Pa (1e6) beside a position in m (1e-3): balancing keeps both
    A = np.array([[-1.0, 1e-9], [1e9, -50.0]])
    sys = statespace(A, [[0.0], [1e6]], [[1.0, 0.0]], [[0.0]], 0)
    assert minimal_realization(sys).nstates == 2


def test_keeps_a_double_integrator_of_one_channel():
    # a controller shape of the skyhook design: a channel with a double integrator beside fast and
    # slow ones, realised by tf2ss (ill-conditioned); removing a near-zero mode would change the
    # low-frequency gain by orders of magnitude
    K = control.tf([[[1.0], [1.0, 0.5, 1.0e-2], [1.0e-4]]], [[[1.0, 2.0], [1.0, 0.0, 0.0], [1.0, 500.0]]])
    m = tf_to_ss(K)  # (control.tf2ss needs slycot for a MIMO transfer function)
    for w in (0.01, 1.0, 100.0):
        np.testing.assert_allclose(np.abs(np.asarray(m(1j * w))), np.abs(np.asarray(K(1j * w))), rtol=1e-6)
    assert m.nstates == 4  # each element's own poles, s + 2, s^2 and s + 500, and no more


def test_tf_to_ss_drops_rounding_residue_in_leading_coefficients():
    # the skyhook design's K_ref G element: 1e-18 s^5 + ... over a quartic (control.tf2ss: "non-proper")
    num = [1.1e-18, -6.2e-4, -9.8e-2, -5.97, -55.9, -26.7]
    den = [1.0, 10.68, 58.19, 1.159, 0.0]
    K = control.tf([[num]], [[den]])
    m = tf_to_ss(K)
    assert m.nstates == 4
    for w in (0.1, 10.0):
        np.testing.assert_allclose(np.asarray(m(1j * w)), np.asarray(K(1j * w)), rtol=1e-9)
