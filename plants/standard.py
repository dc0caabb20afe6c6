"""The standard records of each plant: an estimation PRBS and two validation records.

These are what ``datasets/`` ships (``sysid datasets``) and what the workbench run generates. Each
record is an :class:`~plants.rig.Excitation` built from the plant's :class:`~plants.rig.RigDefaults`
with a fixed seed, so the files are byte-identical on every machine:

===============  ==============================================================================
``prbs``         estimation: PRBS at the rig clock, the rig amplitudes, ``duration`` long
``multisine``    validation: a random-phase-free (minimised crest factor) multisine over the band
                 the PRBS excites (``0 .. dt/clock`` of Nyquist), same peak amplitudes
``steps``        validation: a staircase of random levels within the amplitudes, held 5 to 25
                 clock periods
===============  ==============================================================================
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

from plants.base import Plant
from plants.rig import Excitation, RigDefaults, experiment
from sysid.data import Experiment
from sysid.errors import OptionError

__all__ = ["RECORDS", "StandardRecord", "standard_excitation", "standard_records", "standard_experiment"]

RECORDS: tuple[str, ...] = ("prbs", "multisine", "steps")


@dataclass(frozen=True)
class StandardRecord:
    """One standard record: the plant, the record name (``"prbs"``, ...) and its excitation."""

    plant: str
    record: str
    excitation: Excitation

    @property
    def filename(self) -> str:
        """``<plant>_<record>`` (the dataset name in ``datasets/``)."""
        return f"{self.plant}_{self.record}"


def _seed(plant: str, record: str) -> int:
    """A fixed seed per (plant, record): CRC32 of the names (stable across Python versions)."""
    return zlib.crc32(f"{plant}/{record}".encode()) % 2**31


def standard_excitation(plant: Plant, record: str, *, quick: bool = False, seed: int = 0) -> Excitation:
    """The excitation of a standard record.

    ``quick`` shortens it to a third, but to no fewer than 200 clock periods (tests, ``--quick``);
    ``seed`` is added to the record's fixed seed (0 for the shipped datasets).
    """
    rd: RigDefaults | None = plant.rig_defaults
    if rd is None:
        raise OptionError(f"{plant.name} has no rig defaults")
    if record not in RECORDS:
        raise OptionError(f"unknown standard record {record!r}; use one of {', '.join(RECORDS)}")
    duration = rd.duration if record == "prbs" else (rd.validation_duration or rd.duration)
    if quick:
        # a third of the record, but no fewer than 200 clock periods of the slowest input
        slowest = max(rd.clock_of(n) for n in rd.amplitude)
        duration = max(duration / 3, min(duration, 200 * slowest))
    clocks = {n: max(rd.clock_of(n), rd.dt) for n in rd.amplitude}
    fastest = min(clocks.values())
    seed = (_seed(plant.name, record) + seed) % 2**31
    if record == "prbs":
        return Excitation("prbs", duration, rd.dt, rd.amplitude, clock=clocks, order=rd.order, seed=seed)
    if record == "multisine":
        return Excitation("multisine", duration, rd.dt, rd.amplitude, band=(0.0, min(1.0, rd.dt / fastest)), seed=seed)
    return Excitation("steps", duration, rd.dt, rd.amplitude, clock={n: 5 * c for n, c in clocks.items()}, seed=seed)


def standard_records(plant: Plant, *, quick: bool = False, seed: int = 0) -> list[StandardRecord]:
    """All standard records of a plant."""
    return [StandardRecord(plant.name, r, standard_excitation(plant, r, quick=quick, seed=seed)) for r in RECORDS]


def standard_experiment(plant: Plant, record: str, *, quick: bool = False, seed: int = 0) -> Experiment:
    """Simulate one standard record through the plant's rig sensors (and centring loops).

    Parameters
    ----------
    plant : Plant
        A plant with :attr:`~plants.base.Plant.rig_defaults` (its sample time, amplitudes, clocks,
        sensors, centring loops and operating inputs ``u0``).
    record : {"prbs", "multisine", "steps"}
        Which standard record (:data:`RECORDS`, module docstring).
    quick : bool
        Shorten the record to a third, but to no fewer than 200 clock periods of the slowest input
        (:func:`standard_excitation`; tests, ``--quick``).
    seed : int
        Added to the record's fixed seed (0 for the shipped datasets).

    Returns
    -------
    Experiment
        As :func:`plants.rig.experiment`, excited about the rig's operating inputs (the plant's
        operating point where the rig defaults give none), with ``meta["record"]`` and
        ``meta["quick"]``.

    Raises
    ------
    OptionError
        A plant without rig defaults, an unknown record.
    """
    rd: RigDefaults = plant.rig_defaults
    exc = standard_excitation(plant, record, quick=quick, seed=seed)
    u0 = rd.operating_input(plant) if rd.u0 else None
    exp = experiment(plant, exc, u0=u0, sensors=dict(rd.sensors), centering=dict(rd.centering) or None)
    return exp.replace(meta={**dict(exp.meta), "record": record, "quick": quick})
