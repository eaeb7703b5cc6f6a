"""The reachable end-effector positions at one tendon length (beyond the paper)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
from numpy.typing import ArrayLike

from . import _display, _progress
from ._arm import DEFAULT_MODEL, Arm
from ._arrays import Seed, as_count, as_float_array, random_generator
from ._bounds import spring_bounds
from ._core import Model
from ._errors import TendonTooShortError, invalid
from ._results import Result


def distance_to_polygon(point: np.ndarray, polygon: np.ndarray) -> float:
    """Distance from ``point`` to the closed polygon's edges (the target lies outside)."""
    a = polygon
    b = np.roll(polygon, -1, axis=0)
    edge = b - a
    squared = np.einsum("ij,ij->i", edge, edge)
    # A degenerate edge (a boundary shrunk to a point, k_min == k_max) is its end point.
    safe = np.where(squared > 0, squared, 1.0)
    t = np.where(squared > 0, np.clip(np.einsum("ij,ij->i", point - a, edge) / safe, 0, 1), 0.0)
    return float(np.min(np.linalg.norm(a + t[:, None] * edge - point, axis=1)))


@dataclass(frozen=True, repr=False, eq=False)
class Reachable(Result):
    """Reachable end-effector positions at one tendon length (from :func:`reachable`): a
    :class:`ReachableBoundary` (one segment) or a :class:`ReachableSample` (several).

    Attributes:
        tendon_length: mm.
    """

    tendon_length: float


@dataclass(frozen=True, repr=False, eq=False)
class ReachableBoundary(Reachable):
    """One segment's reachable end-effector positions, exactly: the boundary azimuth by
    azimuth.

    Attributes:
        boundary: ``(n_directions, 3)`` points of the boundary of the reachable end-effector
            positions (a closed curve; on the sphere ``|p| = tendon_length`` for a thin plate,
            the top plate's outer face otherwise), mm.
        angles: ``(n_directions,)`` their azimuths, rad.
        radius: ``(n_directions,)`` the reach ``|xi|`` of the segment's chord (where its
            springs end) along each azimuth, mm.
        arm: the arm it was computed for.
    """

    boundary: np.ndarray
    angles: np.ndarray
    radius: np.ndarray
    arm: Arm

    def _headline(self) -> str:
        return f"tendon {self.tendon_length:.6g} mm, {len(self.angles)} directions"

    def to_dataframe(self):
        """A pandas DataFrame with one row per direction: ``x, y, z`` of the boundary (mm),
        ``angles`` (rad) and ``radius`` (mm). Needs pandas."""
        names = ("boundary", "angles", "radius")
        return _display.dataframe(
            [(name, getattr(self, name)) for name in names],
            (len(self.angles),),
            "ReachableBoundary",
        )

    def contains(self, points: ArrayLike) -> np.ndarray:
        """Whether each ``(..., 3)`` point is reachable: its chord (the point itself for a thin
        plate) at the tendon length from the base (to 1e-9 relative) and within the
        boundary's lean at its azimuth."""
        p = as_float_array("points", points)
        if p.ndim == 0 or p.shape[-1] != 3:
            raise invalid("points", f"expected shape (..., 3) in mm, got {p.shape}")
        if self.arm.plate_thickness[0] > 0:
            flat = p.reshape(-1, 3)
            chords = [self.arm._core.chord_for_face(0, q.tolist()) for q in flat]
            p = np.array([c if c is not None else [np.nan] * 3 for c in chords]).reshape(p.shape)
        azimuth = np.mod(np.arctan2(p[..., 1], p[..., 0]), 2 * np.pi)
        reach = np.interp(
            azimuth, np.append(self.angles, 2 * np.pi), np.append(self.radius, self.radius[0])
        )
        on_sphere = np.abs(np.linalg.norm(p, axis=-1) - self.tendon_length) <= (
            1e-9 * self.tendon_length
        )
        return np.asarray(
            on_sphere
            & (p[..., 2] > 0)
            & (np.hypot(p[..., 0], p[..., 1]) <= reach * (1 + 1e-12) + 1e-300)
        )


@dataclass(frozen=True, repr=False, eq=False)
class ReachableSample(Reachable):
    """Several segments' reachable end-effector positions, sampled.

    Attributes:
        samples: ``(n_samples, 3)`` end-effector positions of random stiffnesses within the
            bounds (a Monte-Carlo sample of the reachable set), mm.
    """

    samples: np.ndarray

    def _headline(self) -> str:
        return f"tendon {self.tendon_length:.6g} mm, {len(self.samples)} samples"

    def to_dataframe(self):
        """A pandas DataFrame of the sampled positions ``x, y, z`` (mm). Needs pandas."""
        return _display.dataframe(
            [("samples", self.samples)], (len(self.samples),), "ReachableSample"
        )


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
