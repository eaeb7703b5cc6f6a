"""The structure of a several-setting search, and the basins it finds.

Settings share the geometry and the frames but not their rings, and the cost is a sum over
settings: with the shared parameters held, each setting's rings are a search of their own.
A start that draws every setting's rings at once finds all of them right together only as
often as each is right, to the power of the settings (a third of starts finds one setting's
basin on a three-segment sweep, so (1/3)^4 with four); a search per setting needs a third of
its own starts. The joint fit then polishes what the settings found.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Dict, List, Tuple

import numpy as np

from .._results import Result
from ._problem import Block, FitProblem

#: Two fits are the same basin where their whitened residuals differ by less than this RMS
#: (in sigmas per residual): fits along a symmetry of the data (a direction the data do not
#: see) predict the same and are one basin, however far apart their parameters are.
SAME_BASIN = 0.05
#: A screened start counts towards a basin where its loose fit is within this RMS of it.
NEAR_BASIN = 0.5
#: Another basin is as good as the best where twice its cost excess is within the 95% point
#: of chi-square with one degree of freedom, ``1.959964^2`` (the normal's 97.5% point
#: squared): the data cannot reject it at 5%.
AMBIGUITY_THRESHOLD = 1.959963984540054**2


def ambiguity_threshold() -> float:
    """``2 (cost - best cost)`` below which another basin is not rejected by the data."""
    return AMBIGUITY_THRESHOLD


@dataclass(frozen=True, repr=False, eq=False)
class Basin(Result):
    """One local optimum of a calibration (from :attr:`Calibration.basins`).

    Attributes:
        cost: the fit's cost there (whitened, as :attr:`Calibration.cost`).
        excess: ``2 (cost - best cost)``: 0 for the best; below
            :func:`ambiguity_threshold` (3.84, chi-square's 95% point with one degree of
            freedom) the data cannot reject this basin in favour of the best.
        stiffness: the rings there, N/mm, shaped as :attr:`Calibration.stiffness`.
        parameters: the parameters there by name, as in :attr:`Calibration.parameters`.
        starts: how many starts ended in it: the finished ones (the best screened starts
            and the per-setting assemblies) that converged to it, and the other screened
            starts whose loose fits ended near it (whitened residuals within 0.5 sigma RMS
            of its).
        ambiguous: whether it is another basin the data cannot reject.
    """

    cost: float
    excess: float
    stiffness: np.ndarray
    parameters: Dict[str, Any]
    starts: int
    ambiguous: bool

    def _headline(self) -> str:
        return f"cost {self.cost:.6g}, excess {self.excess:.3g}, {self.starts} starts"


def setting_problem(problem: FitProblem, setting: int) -> FitProblem:
    """Setting ``setting`` fitted alone: its data, its rings and the shared parameters (the
    frames, the geometry, the law) free as in the whole fit, starting from their current
    values. A setting alone is a calibration of its own, whose basins do not depend on
    whether the other settings' rings are right (with the shared parameters held at a start
    where one setting is wrong, the frames are off for every setting, and a wrong basin can
    hold itself there)."""
    blocks: Dict[str, Block] = {}
    for name, block in problem.blocks.items():
        if name == "stiffness":
            count = block.value[setting].size
            blocks[name] = Block(
                name,
                block.value[setting : setting + 1].copy(),
                block.free[setting : setting + 1].copy(),
                block.lower[setting : setting + 1],
                block.upper[setting : setting + 1],
                block.scale[setting : setting + 1],
                block.labels[setting * count : (setting + 1) * count],
            )
        else:
            blocks[name] = replace(block, value=block.value.copy(), free=block.free.copy())
    one = FitProblem(
        problem.arm,
        [problem.settings[setting]],
        blocks,
        problem.free,
        problem.sigma,
        problem.model,
        problem.gravity,
        (problem.registration0.copy(), problem.marker0.copy()),
    )
    one.law_given = problem.law_given or "spring_law" in problem.free
    one.priors = problem.priors
    return one


def distance(a: np.ndarray, b: np.ndarray) -> float:
    """RMS difference of two whitened residual vectors, in sigmas per residual."""
    return float(np.sqrt(np.mean(np.square(a - b))))


def cluster(
    residuals: List[np.ndarray], costs: List[float], tolerance: float = SAME_BASIN
) -> List[List[int]]:
    """Indices grouped into basins, best cost first: each joins the first basin whose best
    member's residuals are within ``tolerance`` of its own."""
    order = sorted(range(len(costs)), key=lambda i: (costs[i], i))
    groups: List[List[int]] = []
    for i in order:
        for group in groups:
            if distance(residuals[group[0]], residuals[i]) < tolerance:
                group.append(i)
                break
        else:
            groups.append([i])
    return groups


def describe(basins: List[Basin]) -> Tuple[bool, str]:
    """Whether another basin is as good as the best, and a sentence saying so."""
    others = [b for b in basins[1:] if b.ambiguous]
    if not others:
        return False, ""
    words = ", ".join(f"cost {b.cost:.6g} (excess {b.excess:.2f})" for b in others)
    return True, (
        f"{len(others)} other basin{'s' if len(others) > 1 else ''} fit the data as well as the "
        f"best (cost {basins[0].cost:.6g}): {words}, within chi-square's 95% point "
        f"{ambiguity_threshold():.2f} of twice the cost; the data cannot choose between them "
        "(see Calibration.basins: measure where their predictions differ, reach the plate "
        "limits, apply known tip loads, or give the rings as initial)"
    )
