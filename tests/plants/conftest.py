"""Fixtures of the plant tests: a toy compiled plant for testing the Plant machinery, and the
finite zeros of a SISO model.

The toy is a mass on a nonlinear spring with Coulomb friction:

    m dv/dt = u - k x - c x**3 - b v - Fc tanh(v / v_eps),   dx/dt = v
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest
from numba import njit

from plants._integrate import RHS_SIG
from plants.base import Channel, CompiledPlant, Parameters, param
from sysid.closedloop.force_position import transmission_zeros


@pytest.fixture(scope="session")
def siso_zeros():
    """Finite zeros of a SISO model's channel, from its zero dynamics (:func:`transmission_zeros`;
    control.zeros without slycot finds spurious ones)."""
    return lambda siso: transmission_zeros(siso, siso.input_labels[0], siso.output_labels[0])


@dataclass(frozen=True)
class ToyParams(Parameters):
    m: float = param(2.0, "kg", "chosen")
    k: float = param(50.0, "N/m", "chosen")
    c: float = param(500.0, "N/m^3", "chosen")
    b: float = param(3.0, "N s/m", "chosen")
    Fc: float = param(0.5, "N", "chosen")
    v_eps: float = param(1e-3, "m/s", "chosen")


@njit(RHS_SIG, cache=True)
def _rhs(x, u, p, dx):
    m, k, c, b, Fc, ve = p[0], p[1], p[2], p[3], p[4], p[5]
    dx[0] = x[1]
    dx[1] = (u[0] - k * x[0] - c * x[0] ** 3 - b * x[1] - Fc * math.tanh(x[1] / ve)) / m


@njit(RHS_SIG, cache=True)
def _out(x, u, p, y):
    y[0] = x[0]
    y[1] = p[1] * x[0]


class Toy(CompiledPlant):
    name = "toy"
    title = "mass on a hardening spring"
    Params = ToyParams
    states = (
        Channel("x", "m", scale=0.01, limits=(-1.0, 1.0)),
        Channel("v", "m/s", scale=0.1),
    )
    inputs = (Channel("F", "N", scale=1.0, limits=(-10.0, 10.0), nominal=1.0),)
    outputs = (Channel("x", "m", scale=0.01), Channel("Fs", "N", scale=1.0))
    fast_states = ("v",)
    kernels = (_rhs, _out)


@pytest.fixture(scope="session")
def toy_cls():
    """The toy plant class (for tests that subclass it)."""
    return Toy


@pytest.fixture(scope="session")
def toy():
    """A toy plant instance with default parameters."""
    return Toy()
