"""Closed-loop validation: controllers designed on linear models, run on the nonlinear plants.

- :mod:`sysid.closedloop.controllers`: the discrete :class:`Controller` (state space on
  ``[reference; measurement] -> command`` with anti-windup), :func:`design_model`,
  :func:`closed_loop` (the loop with the design model).
- :mod:`sysid.closedloop.pid`: :func:`pid` with :func:`pid_place` / :func:`pid_tune`.
- :mod:`sysid.closedloop.statefeedback`: :func:`place`, :func:`lqg`, :func:`two_dof`,
  :func:`bessel_poles`.
- :mod:`sysid.closedloop.reference`: :class:`Reference` (steps, sine, PRBS).
- :mod:`sysid.closedloop.runner`: :func:`simulate_plant` (the nonlinear plant, integrated between
  samples, actuator limits, sensors, disturbances) and :func:`simulate_model` (the linear model),
  returning :class:`LoopRun`; any :class:`ControlLaw` can be run.
- :mod:`sysid.closedloop.scores`: :func:`validate` (both loops, then :func:`score`) returning a
  :class:`ClosedLoopResult` with the closed-loop fit, tracking and step figures, effort,
  saturation, stability and the ``validated`` verdict.
- :mod:`sysid.closedloop.designs`: the table of designs the command line offers
  (``sysid validate --controller``), to which plant-specific designs are added.

The rig plants and the source papers' lessons:

- :mod:`sysid.closedloop.cases`: the loop that validates a model of each PLANTS.md plant, the
  identification helper (:func:`~sysid.closedloop.cases.identify`), the reduced models, the
  start states;
- :mod:`sysid.closedloop.force_position`: servo force versus position control (load poles as
  force-loop zeros, the P breakaway gain, the PID coefficient equations);
- :mod:`sysid.closedloop.flatness`: the rotary vane's flatness-based feedforward;
- :mod:`sysid.closedloop.skyhook`: the quarter car's skyhook emulation and its transmissibility;
- :mod:`sysid.closedloop.skyhook_mpc`: the same emulation to 15 Hz, a predictive inner loop with a
  Kalman filter on the car's physics identified grey-box (:func:`~sysid.closedloop.skyhook_mpc.fit_car`);
- :mod:`sysid.closedloop.de_tuning`: the pump's PID tuned by differential evolution;
- :mod:`sysid.closedloop.plant_designs`: registers ``flatness``, ``skyhook`` and ``pid-de``.
"""

from __future__ import annotations

from sysid.closedloop import plant_designs as _plant_designs  # noqa: E402,F401  (registers the papers' designs)
from sysid.closedloop.controllers import Controller, DesignModel, closed_loop, design_model
from sysid.closedloop.designs import DESIGNS, Design, DesignRequest, register_design
from sysid.closedloop.pid import PIDGains, pid, pid_place, pid_tune
from sysid.closedloop.reference import REFERENCE_KINDS, Reference
from sysid.closedloop.runner import ControlLaw, LawState, LoopRun, simulate_model, simulate_plant
from sysid.closedloop.scores import ClosedLoopResult, StepMetrics, check_channels, score, step_metrics, validate
from sysid.closedloop.statefeedback import bessel_poles, lqg, place, two_dof

__all__ = [
    "Controller",
    "DesignModel",
    "PIDGains",
    "bessel_poles",
    "closed_loop",
    "design_model",
    "lqg",
    "pid",
    "pid_place",
    "pid_tune",
    "place",
    "two_dof",
    "DESIGNS",
    "Design",
    "DesignRequest",
    "register_design",
    "REFERENCE_KINDS",
    "Reference",
    "ControlLaw",
    "LawState",
    "LoopRun",
    "simulate_model",
    "simulate_plant",
    "ClosedLoopResult",
    "StepMetrics",
    "check_channels",
    "score",
    "step_metrics",
    "validate",
]
