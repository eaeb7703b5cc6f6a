"""The reachable end-effector positions at one tendon length (beyond the paper)."""

from __future__ import annotations

from typing import Optional

import numpy as np
from numpy.typing import ArrayLike

from .. import _progress
from .._arm import DEFAULT_MODEL, Arm
from .._arrays import Seed, as_count, as_float_array, random_generator
from .._bounds import spring_bounds
from .._core import Model
from .._errors import TendonTooShortError, invalid
from .._results import Reachable, ReachableBoundary, ReachableSample


def _positions(arm: Arm, stiffness: np.ndarray, length: float, model: Model) -> np.ndarray:
    """End-effector positions of the sampled stiffnesses that have a pose at this tendon
    (Eq. 18 admits the tendon); the others are left out of the sample."""
    try:
        return np.asarray(arm.forward(stiffness, length, model=model).position)
    except TendonTooShortError:
        kept = []
        for ring in stiffness:
            try:
                kept.append(arm.forward(ring, length, model=model).position)
            except TendonTooShortError:
                continue
        return np.array(kept).reshape(-1, 3)


#: Work between progress updates (about 50 ms each on one core).
_SAMPLES_AT_ONCE = 100_000
_DIRECTIONS_AT_ONCE = 128


def reachable(
    arm: Arm,
    k_min: ArrayLike,
    k_max: ArrayLike,
    tendon_length: float,
    *,
    model: Model = DEFAULT_MODEL,
    n_directions: int = 180,
    n_samples: int = 20000,
    seed: Seed = None,
    progress: Optional[bool] = None,
) -> Reachable:
    """The end-effector positions reachable with stiffness in ``[k_min, k_max]`` at a tendon
    length (mm).

    One segment (a :class:`ReachableBoundary`): the exact boundary, azimuth by azimuth: the
    largest lean ``|xi|`` whose free equilibrium some ring within the bounds holds (the
    feasibility of ``M(xi) K = 0``, bisected to 1e-9 of the length), capped at the
    plate-collision limit. One segment's length is the tendon's and its free equilibrium
    Eq. 14's in every model, so ``model`` does not change it. Several segments (a
    :class:`ReachableSample`): a Monte-Carlo sample of ``n_samples`` random stiffnesses (uniform
    within the bounds) through the batched ``forward`` in ``model`` (a :class:`Model`,
    keyword-only, default ``Model.exact()``).

    ``progress``: a progress bar over the directions or samples (tqdm): ``None`` shows one in
    Jupyter or a terminal when tqdm is installed and the work runs over half a second,
    ``False`` never, ``True`` always.
    """
    show = _progress.check(progress)
    low, high = spring_bounds(arm, k_min, k_max)
    arm._check_model(model)
    given = as_float_array("tendon_length", tendon_length)
    if given.ndim != 0 or not (np.isfinite(given) and given > 0):
        raise invalid("tendon_length", f"got {tendon_length!r}, allowed: one finite length > 0 mm")
    length = float(given)
    if arm.n_segments > 1:
        count = as_count("n_samples", n_samples, 1)
        rng = random_generator("seed", seed)
        shape = (count, arm.n_segments, arm.n_springs)
        stiffness = rng.uniform(low.reshape(shape[1:]), high.reshape(shape[1:]), size=shape)
        positions = []
        with _progress.Bar(show, count, "reachable", "pose") as bar:
            for part in range(0, count, _SAMPLES_AT_ONCE):
                rings = stiffness[part : part + _SAMPLES_AT_ONCE]
                positions.append(_positions(arm, rings, length, model))
                bar.update(len(rings))
        return ReachableSample(length, np.concatenate(positions))
    angles = np.linspace(0.0, 2 * np.pi, as_count("n_directions", n_directions, 3), endpoint=False)
    if length >= arm.rest_length[0]:  # a slack tendon: the segment rests straight
        rest = float(arm.rest_length[0])
        boundary = np.tile([0.0, 0.0, rest + float(arm.plate_thickness[0])], (angles.size, 1))
        return ReachableBoundary(rest, boundary, angles, np.zeros(angles.size), arm)
    radius = np.empty(angles.size)
    with _progress.Bar(show, angles.size, "reachable", "direction") as bar:
        for part in range(0, angles.size, _DIRECTIONS_AT_ONCE):
            some = angles[part : part + _DIRECTIONS_AT_ONCE]
            radius[part : part + some.size] = arm._core.reach_boundary(
                0, some, length, low.tolist(), high.tolist()
            )
            bar.update(some.size)
    z = np.sqrt(np.maximum(length**2 - radius**2, 0.0))
    boundary = np.stack([radius * np.cos(angles), radius * np.sin(angles), z], axis=1)
    if arm.plate_thickness[0] > 0:  # the top plate's outer face, not the chord
        boundary = np.array([arm._core.face_for_chord(0, p.tolist()) for p in boundary])
    return ReachableBoundary(length, boundary, angles, radius, arm)
