"""The rig plants' closed loops: which loop, the model identified for it, the reduced model, the start.

One :class:`LoopCase` per PLANTS.md plant says which loop the workbench closes to validate a
model of that plant (driven input, controlled and measured outputs, sample time, the design and
its bandwidth, the reference steps) and how the nonlinear loop starts. Three functions make the
models a controller is designed on:

- :func:`identify`: the one identification call of the closed-loop work (the identification
  recipes are still being tuned per plant; swap this function, nothing else calls the
  identification routines);
- :func:`reduced_model`: PLANTS.md's singular perturbation of the plant's linearisation on its
  recommended split (:meth:`plants.base.Plant.split`, :meth:`plants.base.Plant.fast_coordinates`,
  :func:`reduction.residualize`), discretised with a zero-order hold;
- :func:`linear_model`: the plant's linearisation itself, discretised (the reference the reduced
  and identified models are measured against).

:func:`start_state` gives the nonlinear loop's initial state: the steady state that holds the
controlled output at the reference's starting level, so that the plant loop and the model loop
(which starts at zero deviation) start from the same place.

The choices, per plant (PLANTS.md's "Excitation and verification" and each plant's section):

=================  =========  ============  ======  ========================================================
plant              input      controlled    dt [s]  why
=================  =========  ============  ======  ========================================================
servo_cylinder     i          x             1e-3    the P position loop of PLANTS.md sec. 1 (crossover about
                                                    30 rad/s), here pole placement at 30 rad/s
rotary_vane        U          psi           1e-3    position about rest; bandwidth 10 rad/s, a fifteenth of
                                                    the 145 rad/s hydraulic mode the reduced model drops
swashplate_pump    V          theta         1e-3    the swashplate angle (the paper's loop), 40 rad/s
quarter_car        i          d             1e-3    suspension deflection, the inner loop of the skyhook
                                                    emulation; LQG with Bryson weights
vapor_compression  a_v        SH            1.0     superheat by the expansion valve; LQG (the loop the
                                                    article controls), a tenth of Bryson's input weight
=================  =========  ============  ======  ========================================================

Identification recipe (:data:`RECIPES`): the plant's standard estimation record
(:func:`plants.standard.standard_experiment`, PRBS at the rig clock through the rig's sensors and
centring loops), the excited inputs only, the loop's outputs, N4SID (MOESP weighting) at an order
chosen here from the plants' dynamics (the automatic BIC choice overfits the servo's 10 s record:
order 8 with a 50 % gain error at 30 rad/s). The servo's and the vane's records are about the
operating point with a centring loop on; PLANTS.md's 5 ms clocks cover the loop bandwidths above.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Literal

import control
import numpy as np
import scipy.signal
from numpy.typing import NDArray

from plants.base import OperatingPoint, Plant
from sysid.closedloop import _checks as chk
from sysid.closedloop.controllers import Controller
from sysid.closedloop.reference import Reference
from sysid.closedloop.scores import ClosedLoopResult
from sysid.data import Experiment, select
from sysid.errors import OptionError
from sysid.models import IdentifiedModel, statespace

__all__ = [
    "LoopCase",
    "CASES",
    "Recipe",
    "RECIPES",
    "loop_case",
    "identify",
    "reduced_model",
    "linear_model",
    "operating_point",
    "start_state",
    "design",
    "reference",
    "validate_case",
]

Array = NDArray[np.float64]
DesignName = Literal["pole", "lqg", "pid"]


@dataclass(frozen=True)
class LoopCase:
    """The loop that validates a model of one plant.

    Attributes
    ----------
    plant : str
        Registry name.
    input : str
        Driven input.
    controlled : str
        Controlled (and measured) output.
    dt : float
        Controller sample time [s].
    design : {"pole", "lqg", "pid"}
        The generic design of :data:`sysid.closedloop.designs.DESIGNS` used on identified and
        reduced models.
    bandwidth : float, optional
        [rad/s] of the pole placement.
    amplitude : float
        Reference step [output unit].
    hold : float
        Time per reference level [s].
    rest : mapping state name -> value
        States held in the start steady state besides the controlled output (the vane at rest).
    operating_trim : mapping state name -> value
        The operating point of the linearisations, where it is not the plant's own (the vane's
        is a 0.5 rad/s trim; its position loop works about rest).
    input_weight : float
        LQG input weight (Bryson's rule scaled by it, :func:`sysid.closedloop.lqg`).
    note : str
    """

    plant: str
    input: str
    controlled: str
    dt: float
    design: DesignName
    amplitude: float
    hold: float
    bandwidth: float | None = None
    rest: Mapping[str, float] = field(default_factory=dict)
    operating_trim: Mapping[str, float] = field(default_factory=dict)
    input_weight: float = 1.0
    note: str = ""

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for n in ("plant", "input", "controlled"):
            v = getattr(self, n)
            if not isinstance(v, str) or not v:
                raise OptionError(f"{n}={v!r} must be a non-empty name")
        set_(self, "dt", chk.number("dt", self.dt, lo=0.0, lo_open=True))
        chk.choice("design", self.design, ("pole", "lqg", "pid"))
        set_(self, "amplitude", chk.number("amplitude", self.amplitude, lo=0.0, lo_open=True))
        set_(self, "hold", chk.number("hold", self.hold, lo=0.0, lo_open=True))
        if self.bandwidth is not None:
            set_(self, "bandwidth", chk.number("bandwidth", self.bandwidth, lo=0.0, lo_open=True))
        for n in ("rest", "operating_trim"):
            m = getattr(self, n)
            if not isinstance(m, Mapping) or not all(isinstance(k, str) for k in m):
                raise OptionError(f"{n} must be a mapping state name -> value, got {m!r}")
            set_(self, n, MappingProxyType({k: chk.number(f"{n}[{k!r}]", v) for k, v in m.items()}))
        set_(self, "input_weight", chk.number("input_weight", self.input_weight, lo=0.0, lo_open=True))
        if not isinstance(self.note, str):
            raise OptionError(f"note must be a string, got {type(self.note).__name__}")

    @property
    def duration(self) -> float:
        """Four reference levels (rest, up, rest, down) of :attr:`hold` [s]."""
        return 4.0 * self.hold


#: one loop per PLANTS.md plant (module docstring)
CASES: Mapping[str, LoopCase] = MappingProxyType(
    {
        "servo_cylinder": LoopCase(
            "servo_cylinder", "i", "x", 1e-3, "pole", amplitude=5e-3, hold=0.5, bandwidth=30.0,
            note="position loop of PLANTS.md sec. 1; steps of 5 mm",
        ),
        "rotary_vane": LoopCase(
            "rotary_vane", "U", "psi", 1e-3, "pole", amplitude=0.2, hold=1.0, bandwidth=10.0,
            rest={"omega": 0.0}, operating_trim={"omega": 0.0},
            note="vane position about rest; 0.2 rad steps cross the stick-slip band twice each",
        ),
        "swashplate_pump": LoopCase(
            "swashplate_pump", "V", "theta", 1e-3, "pole", amplitude=math.radians(2.0), hold=0.25, bandwidth=40.0,
            note="swashplate angle at 7 MPa; steps of 2 deg",
        ),
        "quarter_car": LoopCase(
            "quarter_car", "i", "d", 1e-3, "lqg", amplitude=2e-3, hold=1.0,
            note="suspension deflection, valve current; steps of 2 mm (LQG: a pole placement on the reduced "
            "model, which has no oil column, excites it on the plant)",
        ),
        "vapor_compression": LoopCase(
            "vapor_compression", "a_v", "SH", 1.0, "lqg", amplitude=1.0, hold=75.0, input_weight=0.1,
            note="superheat by the expansion valve; steps of 1 K; LQG with a tenth of Bryson's input weight",
        ),
    }
)  # fmt: skip


def loop_case(plant: Plant | str) -> LoopCase:
    """The :class:`LoopCase` of a plant (by object or registry name)."""
    name = plant.name if isinstance(plant, Plant) else plant
    if not isinstance(name, str) or name not in CASES:
        raise OptionError(f"no closed-loop case for plant {name!r}; cases exist for {', '.join(CASES)}")
    return CASES[name]


# ---------------------------------------------------------------------------------------------
# identification
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Recipe:
    """How :func:`identify` identifies a plant: inputs and outputs kept, N4SID order."""

    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    order: int
    note: str = ""


#: per plant (module docstring); the orders: servo 4 (integrator, spool, oil column pair), vane 3
#: (integrator and the hydraulic pair), pump 3 (electrical pole and the mechanical pair), quarter
#: car 6 (the six states), VCC 5 (PLANTS.md's 5-6 state reductions; order 5 is the BIC choice)
RECIPES: Mapping[str, Recipe] = MappingProxyType(
    {
        "servo_cylinder": Recipe(("i",), ("x",), 4),
        "rotary_vane": Recipe(("U",), ("psi",), 3),
        "swashplate_pump": Recipe(("V",), ("theta",), 3),
        "quarter_car": Recipe(("i",), ("d",), 6),
        "vapor_compression": Recipe(("N", "a_v", "m_ae", "m_ac"), ("SH",), 5),
    }
)


def identify(
    plant: Plant,
    *,
    inputs: Sequence[str] | None = None,
    outputs: Sequence[str] | None = None,
    order: int | None = None,
    record: Experiment | Sequence[Experiment] | None = None,
    seed: int = 0,
) -> IdentifiedModel:
    """Identify the model a controller of ``plant`` is designed on (the swappable helper).

    Parameters
    ----------
    plant : Plant
        One of :data:`RECIPES`.
    inputs, outputs : sequence of str, optional
        Channels to identify (default the recipe's).
    order : int, optional
        Model order (default the recipe's).
    record : Experiment or sequence of Experiment, optional
        The estimation record(s) (default the plant's standard PRBS record,
        :func:`plants.standard.standard_experiment`, with ``seed`` added to its fixed seed).
    seed : int

    Returns
    -------
    IdentifiedModel
        N4SID (MOESP), discrete at the records' sample time, with their operating point.
    """
    from plants.standard import standard_experiment
    from sysid.subspace import n4sid

    if not isinstance(plant, Plant):
        raise OptionError(f"plant must be a plants.base.Plant, got {type(plant).__name__}")
    if plant.name not in RECIPES:
        raise OptionError(f"no identification recipe for {plant.name}; recipes exist for {', '.join(RECIPES)}")
    rec = RECIPES[plant.name]
    ins = rec.inputs if inputs is None else tuple(inputs)
    outs = rec.outputs if outputs is None else tuple(outputs)
    n = rec.order if order is None else order
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise OptionError(f"order={order!r} must be a positive integer")
    if record is None:
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise OptionError(f"seed={seed!r} must be a non-negative integer")
        record = standard_experiment(plant, "prbs", seed=seed)
    records = [record] if isinstance(record, Experiment) else list(record)
    if not records or not all(isinstance(r, Experiment) for r in records):
        raise OptionError("record must be a sysid.data.Experiment or a non-empty sequence of them")
    est = [select(r, inputs=list(ins), outputs=list(outs), states=[]) for r in records]
    return n4sid(est if len(est) > 1 else est[0], n)


# ---------------------------------------------------------------------------------------------
# linearisations and reductions
# ---------------------------------------------------------------------------------------------
def operating_point(plant: Plant, case: LoopCase | None = None) -> OperatingPoint:
    """The operating point of the loop's linearisations: the plant's own, or the case's trim.

    A case with :attr:`LoopCase.operating_trim` (the vane at rest) fixes those states and frees the
    loop's input (leakage make-up: the vane at rest needs ``U = 8e-5`` to hold ``M_off / D``).
    """
    case = loop_case(plant) if case is None else case
    if not case.operating_trim:
        return plant.operating_point()
    u0 = plant.nominal_input.copy()
    u0[plant.index("input", case.input)] = 0.0
    return plant.operating_point(u0, fix_states=dict(case.operating_trim), free_inputs=(case.input,))


def _discrete(
    sys: control.StateSpace, op: OperatingPoint, dt: float, method: str, names: Sequence[str]
) -> IdentifiedModel:
    A, B, C, D, _ = scipy.signal.cont2discrete(
        (np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C), np.asarray(sys.D)), dt, method="zoh"
    )
    return IdentifiedModel(
        sys=statespace(A, B, C, D, dt, input_names=sys.input_labels, output_names=sys.output_labels,
                       state_names=list(names), name=f"{sys.name}_{method}"),
        u0=op.u,
        y0=op.y,
        method=method,
    )  # fmt: skip


def linear_model(plant: Plant, dt: float, *, op: OperatingPoint | None = None) -> IdentifiedModel:
    """The plant's linearisation at ``op`` (default :func:`operating_point`), ZOH-discretised at ``dt``.

    Every input and output of the plant; the operating point is the model's ``u0, y0``.
    """
    op = operating_point(plant) if op is None else op
    sys = plant.linearize(op)
    return _discrete(sys, op, _positive("dt", dt), "linearize", sys.state_labels)


def reduced_model(
    plant: Plant, dt: float, *, split: str | None = None, op: OperatingPoint | None = None
) -> IdentifiedModel:
    """PLANTS.md's singular perturbation of the linearisation, ZOH-discretised at ``dt``.

    ``reduction.residualize(plant.linearize(op), plant.split(split).fast,
    coordinates=plant.fast_coordinates(split, op))``: the fast coordinates set quasi-steady
    (PLANTS.md sec. 0: ``A_r = A11 - A12 A22^-1 A21``, ...), the slow physical states kept.

    Parameters
    ----------
    plant : Plant
    dt : float
        Sample time [s].
    split : str, optional
        The split (default the plant's recommended one); a non-recommended split (PLANTS.md's
        negative cases: the servo's R3, the quarter car's naive split, the VCC's walls-only
        SP5) gives the deliberately poor models of the tests.
    op : OperatingPoint, optional
        Default :func:`operating_point`.

    Returns
    -------
    IdentifiedModel
        ``method="spa:<split>"``, states named after the kept states, every input and output.
    """
    import reduction

    op = operating_point(plant) if op is None else op
    sys = plant.linearize(op)
    sp = plant.split(split)
    coords = {k: dict(v) for k, v in plant.fast_coordinates(split, op).items()}
    red = reduction.residualize(sys, sp.fast, coordinates=coords or None)
    name = split if split is not None else (plant.default_split or "fast_states")
    return _discrete(red.sys, op, _positive("dt", dt), f"spa:{name}", red.kept)


def _positive(name: str, v: float) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and v > 0):
        raise OptionError(f"{name}={v!r} must be a positive number")
    return float(v)


def start_state(plant: Plant, level: float, case: LoopCase | None = None) -> Array:
    """The steady state that holds the controlled output at ``level``, shape (nx,).

    When the controlled output is a state (``x``, ``psi``, ``theta``; and the quarter car's ``d``,
    ``zs - zu``, for which ``zs`` is fixed with the wheel at rest), that state is fixed at
    ``level`` (with the case's :attr:`LoopCase.rest` states) and the loop's input solved; a cyclic
    controlled state (the vane angle) is simply set. Otherwise the plant's operating point.
    """
    case = loop_case(plant) if case is None else case
    level = chk.number("level", level)
    op = operating_point(plant, case)
    name = case.controlled
    if name in plant.cyclic_states:
        x = op.x.copy()
        x[plant.index("state", name)] = level
        return x
    state = "zs" if plant.name == "quarter_car" and name == "d" else name
    if state not in plant.state_names:
        return op.x.copy()
    fix = {**dict(case.rest), state: level}
    return plant.operating_point(op.u, x_guess=op.x, fix_states=fix, free_inputs=(case.input,)).x


# ---------------------------------------------------------------------------------------------
# the case's loop
# ---------------------------------------------------------------------------------------------
def design(case: LoopCase, model: IdentifiedModel, plant: Plant) -> Controller:
    """The case's generic design on ``model``, limited to the plant's range of the driven input."""
    from sysid.closedloop.pid import pid, pid_tune
    from sysid.closedloop.statefeedback import lqg, place

    if not isinstance(case, LoopCase):
        raise OptionError(f"case must be a LoopCase, got {type(case).__name__}")
    lim = plant.input_limits[[plant.index("input", case.input)]]
    kw = {"inputs": case.input, "controlled": case.controlled, "u_limits": lim}
    if case.design == "pole":
        return place(model, bandwidth=case.bandwidth, **kw)
    if case.design == "lqg":
        return lqg(model, input_weight=case.input_weight, **kw)
    gains = pid_tune(model, inputs=case.input, controlled=case.controlled)
    return pid(model, gains, **kw)


def reference(case: LoopCase) -> Reference:
    """The case's reference: rest, up, rest, down by :attr:`LoopCase.amplitude`, :attr:`LoopCase.hold` each."""
    return Reference("steps", case.duration, case.amplitude, hold=case.hold)


def validate_case(
    plant: Plant,
    model: IdentifiedModel,
    *,
    case: LoopCase | None = None,
    law: Any = None,
    sensors: Literal["rig", "ideal"] = "rig",
    seed: int = 0,
    threshold: float = 90.0,
) -> ClosedLoopResult:
    """Design the case's controller on ``model`` (or take ``law``) and validate it on ``plant``.

    The reference is :func:`reference`, the plant starts in :func:`start_state` at the
    controller's ``r0``, the sensors are the rig's (or ideal), the verdict is
    :func:`sysid.closedloop.validate`'s.
    """
    from sysid.closedloop.controllers import _sys_of
    from sysid.closedloop.runner import _check_law
    from sysid.closedloop.scores import validate

    if not isinstance(plant, Plant):
        raise OptionError(
            f"plant must be a plants.base.Plant, got {type(plant).__name__} (plants.get_plant(name) gives one)"
        )
    case = loop_case(plant) if case is None else loop_case(case) if isinstance(case, str) else case
    if not isinstance(case, LoopCase):
        raise OptionError(f"case must be a LoopCase or a plant name, got {type(case).__name__}")
    if case.plant != plant.name:
        raise OptionError(f"the case is the {case.plant} loop, not a loop of {plant.name}")
    chk.choice("sensors", sensors, ("rig", "ideal"))
    mdt = chk.sample_time(_sys_of(model)[0])
    if mdt > 0 and not math.isclose(mdt, case.dt, rel_tol=1e-9):
        raise OptionError(
            f"the model is sampled at {mdt:g} s but the {case.plant} loop at {case.dt:g} s; give a model at the "
            "loop's rate (or a case with dt equal to the model's)"
        )
    if law is not None:
        _check_law(law)
        if not math.isclose(float(law.dt), case.dt, rel_tol=1e-9):
            raise OptionError(f"the law runs at {float(law.dt):g} s but the {case.plant} loop at {case.dt:g} s")
    law = design(case, model, plant) if law is None else law
    sens = dict(plant.rig_defaults.sensors) if sensors == "rig" and plant.rig_defaults is not None else None
    x0 = start_state(plant, float(law.r0[0]), case)
    return validate(model, plant, law, reference(case), sensors=sens, seed=seed, threshold=threshold, x0=x0)
