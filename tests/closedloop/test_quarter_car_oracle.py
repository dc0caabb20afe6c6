"""What the quarter-car emulation could reach with an exact actuator model: an oracle bound (issue 8).

The acceptance asks for the emulated damper within 10 % of the ideal inertial damper over 0-15 Hz;
the workbench's design, on the identified actuator model, holds it to 1 Hz only
(``test_plant_quarter_car.py``). This file bounds the problem from the other side, with a control
law that knows the plant exactly: its equations (``plants.quarter_car._rhs``), its parameters and
its integrator. It is a measuring instrument for the note, not a design: no rig gives a model
this exact.

The law (:class:`OracleLaw`) rebuilds the full state at every sample from the five outputs and the
body and wheel equations, keeps its own spool position and body velocity, and chooses the current
by one Gauss-Newton step on the predicted skyhook force error ``F - (bs d' - b vs)`` over the next
two sample intervals (two current moves, three prediction points per interval). With the plant's
exact parameters it meets the acceptance with room to spare; with its valve flow gain ``gamma``
1 % off, the force error that one sample of delay leaves, about ``1 % * alpha A^2 * dt * d'``,
puts it far outside at 15 Hz. That is the measured form of ``test_why_15_hz_is_out_of_reach``:
the target needs the valve's flow known to about 0.3 % (at 1 ms sampling), which identification
on this rig does not give (the identified velocity source is 2.8 % off).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest
from numba import njit

from plants import get_plant
from plants.quarter_car import _FIELDS, _rhs
from sysid.closedloop import skyhook as sk

_IA, _IMS, _IMU, _IKS, _IKT, _IBS, _IBT = (_FIELDS[n] for n in ("A", "ms", "mu", "ks", "kt", "bs", "bt"))


@njit(cache=True)
def _predict(x0, ivals, vr, p, h, m, b, e_out, x1_out):  # pragma: no cover - compiled
    """RK4 over ``len(ivals)`` held intervals from ``x0`` (road from height 0 with velocity ``vr``,
    held at interval means as the runner holds it): the skyhook force error at each of the ``m``
    substeps of every interval into ``e_out``, the state after the first interval into ``x1_out``."""
    x = x0.copy()
    k1, k2, k3, k4, xt = np.empty(6), np.empty(6), np.empty(6), np.empty(6), np.empty(6)
    u = np.empty(3)
    hs = h / m
    for j in range(ivals.size):
        u[0] = ivals[j]
        u[1] = vr * h * (j + 0.5)
        u[2] = vr
        for s in range(m):
            _rhs(x, u, p, k1)
            for q in range(6):
                xt[q] = x[q] + 0.5 * hs * k1[q]
            _rhs(xt, u, p, k2)
            for q in range(6):
                xt[q] = x[q] + 0.5 * hs * k2[q]
            _rhs(xt, u, p, k3)
            for q in range(6):
                xt[q] = x[q] + hs * k3[q]
            _rhs(xt, u, p, k4)
            for q in range(6):
                x[q] += hs / 6.0 * (k1[q] + 2.0 * k2[q] + 2.0 * k3[q] + k4[q])
            e_out[j * m + s] = p[_IA] * x[4] - p[_IBS] * (x[1] - x[3]) + b * x[1]
        if j == 0:
            for q in range(6):
                x1_out[q] = x[q]


@dataclass(frozen=True, eq=False)
class OracleLaw:
    """An exact-model predictive skyhook law, in the runner's ControlLaw protocol."""

    dt: float
    p_model: np.ndarray  # the law's parameter vector (QuarterCarParams.vector(), perturbed at will)
    m: int  # prediction points (RK4 substeps) per interval
    zeta: float = 0.7
    inputs: tuple[str, ...] = ("i",)
    measured: tuple[str, ...] = ("d", "a_s", "a_u", "tyre", "F")
    controlled: tuple[str, ...] = ("d",)
    kind: str = "oracle"
    design: dict = field(default_factory=dict)
    u0: np.ndarray = field(default_factory=lambda: np.zeros(1))
    y0: np.ndarray = field(default_factory=lambda: np.zeros(1))
    r0: np.ndarray = field(default_factory=lambda: np.zeros(1))
    u_limits: np.ndarray = field(default_factory=lambda: np.array([[-0.02, 0.02]]))
    strictly_proper: bool = False

    def start(self) -> _OracleState:
        return _OracleState(self)

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "dt": self.dt, "zeta": self.zeta, "m": self.m}


class _OracleState:
    def __init__(self, law: OracleLaw) -> None:
        self.law, self.p, self.h = law, law.p_model, law.dt
        idx = (_IA, _IMS, _IMU, _IKS, _IKT, _IBS, _IBT)
        self.A, self.ms, self.mu, self.ks, self.kt, self.bs, self.bt = (float(self.p[j]) for j in idx)
        self.b = 2.0 * law.zeta * math.sqrt(self.ms * self.ks)
        self.vs = self.xv = self.i_prev = self.vr = 0.0
        self.as_pred: float | None = None
        self.x = np.zeros(6)
        self.e = np.empty(2 * law.m)
        self.x1 = np.empty(6)

    def _state(self, y: np.ndarray) -> None:
        """The full state from the outputs, the body and wheel equations and the law's own memory."""
        d, a_s, a_u, tyre, F = (float(v) for v in y)
        if self.as_pred is not None:  # trapezoid correction of the predicted body-velocity increment
            self.vs += 0.5 * self.h * (a_s - self.as_pred)
        d_dot = (-self.ks * d + F - self.ms * a_s) / self.bs  # body equation
        w = (self.ks * d + self.bs * d_dot - F - self.kt * tyre - self.mu * a_u) / self.bt  # wheel: vu - vr
        vu = self.vs - d_dot
        self.x = np.array([d + tyre, self.vs, tyre, vu, F / self.A, self.xv])  # zr(t_k) = 0 as the origin
        self.vr = vu - w

    def command(self, t: float, r: np.ndarray, y: np.ndarray | None) -> np.ndarray:
        self._state(y)
        z0 = np.full(2, self.i_prev)

        def errors(z: np.ndarray) -> np.ndarray:
            _predict(self.x, z, self.vr, self.p, self.h, self.law.m, self.b, self.e, self.x1)
            return self.e.copy()

        e0 = errors(z0)
        G = np.column_stack([(errors(z0 + 1e-4 * np.eye(2)[j]) - e0) / 1e-4 for j in range(2)])
        return np.array([self.i_prev + np.linalg.lstsq(G, -e0, rcond=None)[0][0]])

    def update(self, t: float, r: np.ndarray, y: np.ndarray, u_applied: np.ndarray) -> None:
        i = float(u_applied[0])
        _predict(self.x, np.array([i]), self.vr, self.p, self.h, self.law.m, self.b, self.e[: self.law.m], self.x1)
        x1 = self.x1
        self.as_pred = (-self.ks * (x1[0] - x1[2]) - self.bs * (x1[1] - x1[3]) + self.A * x1[4]) / self.ms
        self.vs, self.xv, self.i_prev = x1[1], x1[5], i


@pytest.fixture(scope="module")
def setting():
    car = get_plant("quarter_car")
    road = sk.road_multisine(periods=6, seed=0)  # as the acceptance test: 0.25-20 Hz, 1 ms
    m = max(1, math.ceil(road.dt / car.integrator.max_step - 1e-9))  # the plant's own substeps
    return car, road, m


def _emulate(car, road, m, **changes):
    p = dataclasses.replace(car.params, **{k: getattr(car.params, k) * f for k, f in changes.items()})
    law = OracleLaw(dt=road.dt, p_model=np.ascontiguousarray(p.vector(), dtype=float), m=m)
    run = sk.emulation_run(car, law, road)
    assert run.completed, run.failure
    return sk.transmissibility(run, road, car), run


def test_an_exact_actuator_model_would_meet_the_acceptance(setting):
    car, road, m = setting
    tr, run = _emulate(car, road, m)
    # measured: 0.23 % at most to 15 Hz (at 0.25 Hz; an ideal skyhook car scored by the same
    # transmissibility estimate gives the same 0.23 %), 0.036 % at 15 Hz, peak current 7.3 mA
    assert tr.max_error(15.0) < 0.01 and tr.band(0.1) == pytest.approx(20.0)
    assert np.max(np.abs(run.u_applied[:, 0])) < 0.015 and not np.any(run.saturated)


def test_a_one_percent_flow_gain_error_puts_15_hz_out_of_reach(setting):
    car, road, m = setting
    tr, _ = _emulate(car, road, m, gamma=1.01)
    err15 = float(tr.error[tr.frequencies == 15.0][0])
    # measured: 29.6 % at 15 Hz, the 10 % band down to 4.75 Hz; the estimate alpha A^2 dt
    # omega / ks = 5.07e6 * 1e-3 * 94.2 / 16812 = 28 % per 1 % of flow gain
    p = car.params
    assert err15 == pytest.approx(0.01 * p.alpha * p.A**2 * road.dt * 2 * math.pi * 15.0 / p.ks, rel=0.25)
    assert tr.max_error(15.0) > 0.2 and 3.0 <= tr.band(0.1) <= 6.0
