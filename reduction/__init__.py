"""Model reduction: singular perturbation on physical states, balanced truncation, comparisons.

Linear, plant-independent part (continuous and discrete time); every reduced model keeps the
inputs' and outputs' names and the model's ``dt``:

- :func:`residualize` (singular perturbation of named states or linear fast coordinates on the
  quasi-steady, corrected or invariant slow manifold, with a time-scale diagnostic),
  :func:`participation_factors`, :func:`suggest_fast`;
- :func:`balanced_reduction` (square-root balanced truncation and DC-matching balanced
  residualisation, unstable modes kept on request), :func:`hankel_singular_values`,
  :func:`gramian_factors`, :func:`lyapunov_factor`, :func:`stable_unstable_split`;
- :func:`compare` (step, PRBS and frequency responses; H-infinity error; bandwidth of the
  relative error), :func:`freqresp`, :func:`hinf_norm`.

Plant level (nonlinear and linear): :class:`QSSPlant` (fast states on their quasi-steady-state
manifold, a Plant itself), :func:`reduce_plant` / :func:`qss_plant` / :func:`plant_splits` (a
plant's PLANTS.md splits), :func:`discretize` (zero-order hold with names).

Results are frozen: :class:`Reduction`, :class:`TimeScale`, :class:`Participation`,
:class:`FastSuggestion`, :class:`AdditiveSplit`, :class:`Comparison`.
"""

from reduction._common import Reduction
from reduction.balanced import (
    AdditiveSplit,
    balanced_reduction,
    gramian_factors,
    hankel_singular_values,
    lyapunov_factor,
    stable_unstable_split,
)
from reduction.compare import Comparison, compare, freqresp, hinf_norm
from reduction.plants import (
    PlantReduction,
    PlantSplit,
    discretize,
    plant_splits,
    qss_plant,
    rate_coordinates,
    reduce_plant,
)
from reduction.qss import QSSPlant, RateCoordinate
from reduction.singular_perturbation import (
    FastSuggestion,
    Manifold,
    Participation,
    TimeScale,
    participation_factors,
    residualize,
    suggest_fast,
)

__all__ = [
    "QSSPlant",
    "RateCoordinate",
    "PlantReduction",
    "PlantSplit",
    "reduce_plant",
    "qss_plant",
    "plant_splits",
    "rate_coordinates",
    "discretize",
    "Reduction",
    "TimeScale",
    "Participation",
    "FastSuggestion",
    "AdditiveSplit",
    "Comparison",
    "residualize",
    "Manifold",
    "participation_factors",
    "suggest_fast",
    "balanced_reduction",
    "hankel_singular_values",
    "gramian_factors",
    "lyapunov_factor",
    "stable_unstable_split",
    "compare",
    "freqresp",
    "hinf_norm",
]
