"""The compiled small-matrix routines of reduction._linalg against numpy."""

from __future__ import annotations

import numpy as np
import pytest

from reduction._linalg import is_hurwitz, lu_factor, lu_solve, scaled_inverse


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 7])
def test_lu_solves_like_numpy(n):
    rng = np.random.default_rng(n)
    A = rng.standard_normal((n, n))
    b = rng.standard_normal(n)
    LU, piv = A.copy(), np.empty(n, dtype=np.int64)
    assert lu_factor(LU, piv)
    x = b.copy()
    lu_solve(LU, piv, x)
    np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-12, atol=1e-12)


def test_lu_reports_a_singular_matrix():
    A = np.array([[1.0, 2.0], [2.0, 4.0]])
    assert not lu_factor(A, np.empty(2, dtype=np.int64))


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_scaled_inverse_and_condition_number(n):
    rng = np.random.default_rng(10 + n)
    M = rng.standard_normal((n, n)) * 10.0 ** rng.uniform(-6, 6, (n, 1))  # rows in wildly different units
    cs = 10.0 ** rng.uniform(-4, 4, n)
    out = np.empty((n, n))
    cond = scaled_inverse(M, cs, out)
    np.testing.assert_allclose(out @ M, np.eye(n), atol=1e-10)
    Ms = M * cs
    Ms = Ms / np.abs(Ms).max(axis=1, keepdims=True)
    assert cond == pytest.approx(np.linalg.cond(Ms, 1), rel=1e-8)


def test_scaled_inverse_of_singular_zero_row_and_non_finite_matrices_is_infinite():
    out = np.empty((2, 2))
    assert scaled_inverse(np.array([[1.0, 2.0], [2.0, 4.0]]), np.ones(2), out) == np.inf
    assert scaled_inverse(np.array([[1.0, 2.0], [0.0, 0.0]]), np.ones(2), out) == np.inf
    for bad in (np.nan, np.inf):
        M = np.eye(3)
        M[1, 2] = bad
        assert scaled_inverse(M, np.ones(3), np.empty((3, 3))) == np.inf


def test_hurwitz_test_agrees_with_eigenvalues_on_random_matrices():
    rng = np.random.default_rng(0)
    checked = 0
    for n in range(1, 8):
        for _ in range(400):
            M = rng.standard_normal((n, n)) * 10.0 ** rng.uniform(-3, 3, (n, 1))
            M = M @ np.diag(10.0 ** rng.uniform(-3, 3, n))
            M -= rng.uniform(0.0, 2.0) * np.abs(M).max() * np.eye(n) * rng.integers(0, 2)
            lam = np.linalg.eigvals(M)
            margin = lam.real.max()
            if abs(margin) < 1e-6 * np.abs(lam).max():
                continue  # too close to the imaginary axis for either answer to be meaningful
            checked += 1
            assert is_hurwitz(M) == (margin < 0.0), (n, lam)
    assert checked > 2000


def test_hurwitz_test_on_stiff_spectra_and_one_unstable_mode():
    """Boundary layers of hydraulic plants: eigenvalues from -1 to -1e5 in a non-normal basis."""
    rng = np.random.default_rng(1)
    for _ in range(300):
        n = int(rng.integers(3, 6))
        lam = -(10.0 ** rng.uniform(0, 5, n))
        V = rng.standard_normal((n, n))
        if np.linalg.cond(V) > 1e4:
            continue
        assert is_hurwitz(V @ np.diag(lam) @ np.linalg.inv(V))
        lam[int(rng.integers(n))] *= -1.0
        assert not is_hurwitz(V @ np.diag(lam) @ np.linalg.inv(V))


def test_hurwitz_test_edge_cases():
    assert is_hurwitz(np.zeros((0, 0)))
    assert not is_hurwitz(np.zeros((3, 3)))  # all eigenvalues at 0
    assert not is_hurwitz(np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]))  # +/- j
    assert not is_hurwitz(np.full((3, 3), np.nan))
    M = -np.eye(3)
    M[0, 2] = np.nan
    assert not is_hurwitz(M)
    assert is_hurwitz(np.diag([-1.0, -2.0, -3.0, -4.0]))
