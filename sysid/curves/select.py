"""Model selection among candidate curve fits: AIC, BIC or k-fold cross-validation.

AIC and BIC come from each candidate's fit on all the data (:mod:`sysid.curves.result`). k-fold
cross-validation (Hastie, Tibshirani & Friedman, *The Elements of Statistical Learning*, 2nd ed.,
2009, sec. 7.10) splits the points into ``folds`` groups by a seeded permutation, fits each candidate
on all groups but one and scores the mean squared prediction error on the held-out group; the score
is the mean over all points. The lowest score wins; ties keep the earlier candidate.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sysid.curves._base import as_abscissa
from sysid.curves.result import CurveFit
from sysid.data import _freeze
from sysid.errors import DimensionError, IdentificationError, OptionError

__all__ = ["ModelSelection", "select_model"]

Fitter = Callable[[NDArray[np.float64], NDArray[np.float64]], CurveFit]


@dataclass(frozen=True, slots=True, eq=False)
class ModelSelection:
    """Result of :func:`select_model`.

    Attributes
    ----------
    best : str
        Name of the winning candidate.
    fit : CurveFit
        The winner fitted on all the data.
    scores : mapping str -> float
        Criterion value of each candidate (lower is better): AIC, BIC, or the cross-validated mean
        squared error [y units^2].
    criterion : str
        ``"aic"``, ``"bic"`` or ``"cv"``.
    fits : mapping str -> CurveFit
        Every candidate fitted on all the data.
    """

    best: str
    fit: CurveFit
    scores: Mapping[str, float]
    criterion: str
    fits: Mapping[str, CurveFit]

    def __post_init__(self) -> None:
        object.__setattr__(self, "scores", _freeze(dict(self.scores)))
        object.__setattr__(self, "fits", dict(self.fits))


def select_model(
    x: ArrayLike,
    y: ArrayLike,
    candidates: Mapping[str, Fitter],
    *,
    criterion: Literal["aic", "bic", "cv"] = "bic",
    folds: int = 5,
    seed: int = 0,
) -> ModelSelection:
    """Choose among candidate fits by AIC, BIC or k-fold cross-validation.

    Parameters
    ----------
    x, y : array_like, shape (N,)
        The curve data (velocity and torque, or pressure and flow).
    candidates : mapping name -> callable
        ``fitter(x, y) -> CurveFit`` for each candidate, e.g.
        ``{"deg 3": lambda p, q: fit_leakage(p, q, degree=3), ...}``.
    criterion : {"aic", "bic", "cv"}
        Selection rule.
    folds : int
        Number of cross-validation folds, 2..N.
    seed : int
        Seed of the fold assignment.

    Returns
    -------
    ModelSelection

    Raises
    ------
    OptionError
        No candidates, an unknown criterion, a bad number of folds.
    IdentificationError
        A candidate cannot be fitted on a training fold (too few points left: use fewer folds).
    DimensionError
        ``x`` and ``y`` not equally long.
    """
    if not candidates:
        raise OptionError("select_model needs at least one candidate fitter")
    if criterion not in ("aic", "bic", "cv"):
        raise OptionError(f"criterion={criterion!r} must be 'aic', 'bic' or 'cv'")
    x = as_abscissa(x, "x").ravel()
    y = as_abscissa(y, "y").ravel()
    if x.shape != y.shape:
        raise DimensionError(f"x has {x.size} points but y has {y.size}; pass equally long arrays")
    if isinstance(folds, bool) or not isinstance(folds, int) or not 2 <= folds <= x.size:
        raise OptionError(f"folds={folds!r} must be an integer from 2 to the number of points ({x.size})")
    fits = {name: fitter(x, y) for name, fitter in candidates.items()}
    if criterion in ("aic", "bic"):
        scores = {name: float(getattr(f, criterion)) for name, f in fits.items()}
    else:
        group = np.random.default_rng(seed).permutation(x.size) % folds
        scores = {}
        for name, fitter in candidates.items():
            sse = 0.0
            for g in range(folds):
                train, test = group != g, group == g
                try:
                    f = fitter(x[train], y[train])
                except IdentificationError as exc:
                    raise IdentificationError(
                        f"cross-validation: candidate {name!r} cannot be fitted on fold {g + 1} of {folds} "
                        f"({exc}); "
                        "use fewer folds"
                    ) from None
                e = f.predict(x[test]) - y[test]
                sse += float(e @ e)
            scores[name] = sse / x.size
    best = min(scores, key=lambda n: (scores[n], list(candidates).index(n)))
    return ModelSelection(best=best, fit=fits[best], scores=scores, criterion=criterion, fits=fits)
