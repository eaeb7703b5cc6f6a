"""Whether measured orientations are in the right component order: the fitted arm compared
with the same data reordered from ``[x, y, z, w]``, refitted (a body turned on its plate
hides the order from any check that holds the body's axes fixed)."""

from __future__ import annotations

import warnings
from dataclasses import replace
from typing import Dict, Iterator, List, Optional, Tuple

import numpy as np

from .. import _rotations as rot
from .._errors import StiffarmError
from ._inputs import _by_setting, _PointPairs, _unit
from ._measurements import Measurements
from ._problem import FitProblem
from ._search import _solve
from ._trf import robust

#: Samples the comparison refits at most (every k-th of each setting), and the evaluations a
#: refit may take (None: until it converges, which a fresh start needs): its cost is that
#: of a small fit, whatever the data's size and settings. (A wrong order's gain in chi^2
#: was 10-20 a sample on a three-segment sweep, over the 25 it needs.)
_SAMPLES: int = 256
_EVALUATIONS: Optional[int] = None
#: The reordered fit must lower chi^2 by this much and by this share of the given order's:
#: 25 is a likelihood ratio of e^12.5 between the orders; the share keeps a model that
#: misses something from reading its own misfit as a wrong order.
_MIN_GAIN, _MIN_SHARE = 25.0, 0.1
#: First the reordered orientations are refitted with the frames alone free (the tracker's
#: and the body's), the rings held where the positions put them: where that stays above this
#: many times the given order's chi^2, no refit of everything is tried. (On four
#: three-segment sweeps a right order's frames-only refit ended at 2.8-6x the given's, its
#: refit of everything at 1.5-4x after 400-640 evaluations; a wrong order's frames-only
#: refit at 0.9-1.04x.)
_FRAMES_ONLY = 1.5
_FRAMES = ("registration", "marker_offset", "marker_rotation")


def _plate_poses(
    problem: FitProblem, values: Dict[str, np.ndarray]
) -> Iterator[Tuple[Measurements, np.ndarray, np.ndarray]]:
    """Each piece's samples with the model's tracked point (base frame, mm) and top-plate
    orientation at ``values``, taken back out of the tracker's view of them."""
    q_reg, t = problem.registration(values)
    q_m = rot.conjugate(problem.marker_axes(values))
    for s, data in _by_setting(problem):
        seen = problem.predict(
            values, values["stiffness"][s], data.tendon_length, data.tip_force, False
        )
        point = (seen["position"] - t) @ rot.to_matrix(q_reg)
        plate = rot.multiply(rot.multiply(rot.conjugate(q_reg), seen["quaternion"]), q_m)
        yield data, point, plate


def _copy(
    problem: FitProblem,
    settings: List[Measurements],
    values: Dict[str, np.ndarray],
    free: Optional[Tuple[str, ...]] = None,
) -> FitProblem:
    """``problem`` over other ``settings``, its parameters at ``values`` (only ``free`` of
    its free ones free, where given)."""
    out = FitProblem(
        problem.arm,
        settings,
        {name: replace(block, value=values[name].copy()) for name, block in problem.blocks.items()},
        problem.free if free is None else free,
        problem.sigma,
        problem.model,
        problem.gravity,
        (problem.registration0, problem.marker0),
    )
    out.law_given = problem.law_given
    out.priors = problem.priors
    return out


def _fresh_start(problem: FitProblem, values: Dict[str, np.ndarray]) -> Tuple:
    """A start for a fit of ``problem``'s orientations: the registration from the positions
    alone (the fitted arm's points turned onto the measured ones; the fit's where positions
    cannot fix it), so that orientations in a wrong order cannot have pulled it, and the
    body's axes on its plate that best explain the orientations."""
    pairs = _PointPairs()
    for data, point, _ in _plate_poses(problem, values):
        if data.position is not None:
            pairs.add(point, data.position)
    registration, translation = problem.registration(values)
    if pairs.spans_a_plane():
        turn = pairs.rotation()
        registration = rot.from_matrix(turn)
        translation = pairs.measured_mean - turn @ pairs.point_mean
    moment = np.zeros((4, 4))
    for data, _, plate in _plate_poses(problem, values):
        if data.quaternion is not None:
            axes = rot.multiply(rot.conjugate(rot.multiply(registration, plate)), data.quaternion)
            moment += axes.T @ axes
    return registration, translation, np.linalg.eigh(moment)[1][:, -1]  # the chordal mean


def _subsample(problem: FitProblem, order: List[int]) -> List[Measurements]:
    out = []
    every = -(-sum(len(data) for data in problem.settings) // _SAMPLES)
    for data in problem.settings:
        piece = data._rows(slice(None, None, every))
        if piece.quaternion is not None:
            piece = replace(piece, quaternion=_unit(piece.quaternion[:, order]))
        out.append(piece)
    return out


def _refit(
    problem: FitProblem,
    order: List[int],
    values: Dict[str, np.ndarray],
    options: dict,
    free: Optional[Tuple[str, ...]] = None,
) -> float:
    """chi^2 of the subsample's orientations in ``order`` refitted from a fresh start (only
    ``free`` free, where given)."""
    sub = _copy(problem, _subsample(problem, order), values, free)
    registration, translation, axes = _fresh_start(sub, values)
    sub.registration0, sub.marker0 = registration, axes
    sub.blocks["registration"].value[3:] = translation
    start = sub.theta()
    return 2.0 * float(_solve(sub, start, start, options).cost)


def check_orientation_order(problem: FitProblem, theta: np.ndarray, loss: str) -> None:
    """Warn where the measured orientations, reordered from ``[x, y, z, w]``, fit the arm
    far better than as given.

    On a subsample (at most :data:`_SAMPLES` in all) the reordered orientations are
    fitted again with everything the calibration fits, from a registration taken from the
    positions and the body's axes that best explain them, and compared with the given
    order at the calibration's fit; where the reordered fit is lower in chi^2 by
    :data:`_MIN_GAIN` and by :data:`_MIN_SHARE` of the given's, the given order is refitted
    from a start made alike too (a fit in a local minimum is no wrong order), and if the
    reordered still wins it is reported. A turned body is no sign of a wrong order (its axes
    are fitted either way). Orientations alone cannot tell the orders apart on a
    one-segment arm (the reordered quaternions are ``A' q B'`` for other constant ``A'``,
    ``B'``: a swap of four components is a reflection of R^4, and a segment's ``q`` lie in a
    hyperplane a reflection keeps): both fit alike and nothing is reported."""
    if not any(data.quaternion is not None for data in problem.settings):
        return
    values = problem.unpack(theta)
    options = dict(loss=loss, f_scale=3.0, max_nfev=_EVALUATIONS)
    given_order, reordered_order = [0, 1, 2, 3], [3, 0, 1, 2]
    try:
        sub = _copy(problem, _subsample(problem, given_order), values)
        given = robust(loss, sub.residuals(sub.theta()), None, 3.0)[0]
        frames = tuple(name for name in problem.free if name in _FRAMES)
        if frames and frames != problem.free:
            if _refit(problem, reordered_order, values, options, frames) > _FRAMES_ONLY * given:
                return
        reordered = _refit(problem, reordered_order, values, options)
        if given - reordered > max(_MIN_GAIN, _MIN_SHARE * given):
            # The given order too from a start made alike, so that a fit that stopped in a
            # local minimum does not read as a wrong order.
            given = min(given, _refit(problem, given_order, values, options))
    except StiffarmError:
        return
    if given - reordered > max(_MIN_GAIN, _MIN_SHARE * given):
        warnings.warn(
            "data: quaternion: reordered from [x, y, z, w], the measured orientations fit the "
            f"arm far better (chi^2 {reordered:.4g} against {given:.4g} as given, refitted on "
            f"up to {_SAMPLES} samples, the tracked body's axes free either way): "
            "they look like [x, y, z, w] (Motive's and ROS's order); Measurements takes "
            "[w, x, y, z]: pass quaternion=q[:, [3, 0, 1, 2]] and calibrate again",
            UserWarning,
            stacklevel=4,
        )
