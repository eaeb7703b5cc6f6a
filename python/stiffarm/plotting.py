"""Plotting helpers (matplotlib, imported only when a helper runs).

Every helper takes ``ax=None`` (a new figure when omitted) and returns the Axes it drew on.
Artists carry a ``gid`` naming what they show (``"plate"``, ``"spring"``, ``"tendon"``,
``"tip"``, ``"trajectory"``, ``"measured"``, ``"landscape"``, ``"minimum"``, ``"path"``,
``"limit"``, ``"stiffness"``, ``"error"``, ``"tolerance"``, ``"payload"``, ``"tangent"``,
``"ellipsoid"``, ``"principal"``), so
figures can be inspected.
Lengths in mm, stiffness in N/mm, time in s.
"""

from __future__ import annotations

from typing import Any, Optional, Sequence, Tuple, Union

import numpy as np
from numpy.typing import ArrayLike

from ._arm import DEFAULT_MODEL, Arm
from ._arrays import require
from ._core import Model
from ._errors import invalid
from ._results import ControlResult, ReachableBoundary, ReachableSample

__all__ = [
    "plot_arm",
    "plot_trajectory",
    "plot_energy_landscape",
    "plot_stiffness_history",
    "plot_control_error",
    "plot_reachable",
    "plot_payload_sweep",
    "plot_stiffness_ellipsoid",
    "plot_stiffness_range",
]


def _axes(ax: Any, three_d: bool) -> Any:
    if ax is not None:
        return ax
    plt: Any = require("matplotlib.pyplot", "plot", "stiffarm.plotting")

    figure = plt.figure(figsize=(6.0, 5.5) if three_d else (6.0, 4.5))
    return figure.add_subplot(projection="3d") if three_d else figure.add_subplot()


def _equal_3d(ax: Any, points: np.ndarray) -> None:
    """Equal scaling on all three axes around ``points`` (k, 3)."""
    low, high = points.min(axis=0), points.max(axis=0)
    centre, half = 0.5 * (low + high), 0.5 * max(float(np.max(high - low)), 1e-9)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1.0, 1.0, 1.0))
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")


def _apply(transform: np.ndarray, local: np.ndarray) -> np.ndarray:
    return local @ transform[:3, :3].T + transform[:3, 3]


#: What ``plot_arm`` draws of the plates.
_PLATES = ("full", "outline", "none")

#: One segment's energy pictures (Fig. 3b) compare the paper's projection with the exact disc
#: minimum and the free closed form, all at the paper's lengths (one segment's is the tendon's).
_PAPER = Model.paper()
_PAPER_ON_THE_DISC = Model(lengths="paper", collisions="exact")
_PAPER_WITHOUT_PLATES = Model(lengths="paper", collisions="none")


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """The rotation by ``angle`` (rad) about the unit ``axis`` (Rodrigues)."""
    x, y, z = axis
    skew = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + np.sin(angle) * skew + (1.0 - np.cos(angle)) * (skew @ skew)


def _exaggerated(arm: Arm, transforms: np.ndarray, factor: float) -> np.ndarray:
    """Plate frames ``(configs, n_segments + 1, 4, 4)`` with every segment's bend drawn
    ``factor`` times larger: in the frame of the plate below, the sideways part of the
    segment's chord is scaled by ``factor`` (its axial part kept) and the top plate's tilt
    grows with the chord's inclination as it does in the pose (twice it, Eq. 32-33), about the
    same axis. Only a picture: lengths and contacts are no longer the model's."""
    if factor == 1.0:
        return transforms
    out = transforms.copy()
    for frames, drawn in zip(transforms, out):
        for segment in range(arm.n_segments):
            relative = np.linalg.solve(frames[segment], frames[segment + 1])
            turn = relative[:3, :3]
            thickness = float(arm.plate_thickness[segment])
            chord = relative[:3, 3] - thickness * turn[:, 2]
            sideways = float(np.hypot(chord[0], chord[1]))
            new_chord = np.array([factor * chord[0], factor * chord[1], chord[2]])
            angle = float(np.arccos(np.clip((np.trace(turn) - 1.0) / 2.0, -1.0, 1.0)))
            new_turn = turn
            if sideways > 0.0 and angle > 0.0:
                axis = np.array(
                    [turn[2, 1] - turn[1, 2], turn[0, 2] - turn[2, 0], turn[1, 0] - turn[0, 1]]
                )
                axis /= np.linalg.norm(axis)
                inclination = np.arctan2(sideways, chord[2])
                grown = np.arctan2(factor * sideways, chord[2])
                new_turn = _rotation(axis, min(angle * grown / inclination, np.pi))
            step = np.eye(4)
            step[:3, :3] = new_turn
            step[:3, 3] = new_chord + thickness * new_turn[:, 2]
            drawn[segment + 1] = drawn[segment] @ step
    return out


def _view_towards_bend(ax: Any, transforms: np.ndarray) -> None:
    """Turn the 3-D view so the arm's bend is seen side on: the camera looks perpendicular to
    the vertical plane through the base axis and the tip that leans furthest."""
    tips = transforms[:, -1, :3, 3]
    lean = np.hypot(tips[:, 0], tips[:, 1])
    if lean.size == 0 or float(lean.max()) <= 1e-9 * max(1.0, float(np.abs(tips).max())):
        return
    x, y = tips[int(np.argmax(lean)), :2]
    ax.view_init(elev=15.0, azim=float(np.degrees(np.arctan2(y, x))) - 90.0)


def plot_arm(
    arm: Arm,
    stiffness: ArrayLike,
    tendon_length: ArrayLike,
    ax: Any = None,
    *,
    model: Model = DEFAULT_MODEL,
    frames: bool = False,
    color: Optional[str] = None,
    alpha: float = 1.0,
    label: Optional[str] = None,
    plates: str = "full",
    exaggerate: float = 1.0,
    view: Union[str, Tuple[float, float], None] = "auto",
) -> Any:
    """Draw the arm in 3-D: plates as discs of radius ``R_o``, springs as straight lines
    between their attachment points (Eq. 2), the tendon through the plate centres, and the
    end effector. A batch of configurations is drawn as overlays.

    The paper's arms bend by a few mm under plates of 63 mm radius, which a true-scale picture
    hides: ``exaggerate`` draws every bend that many times larger (each segment's sideways
    offset and plate tilt; the axial lengths kept) and says so on the figure, and
    ``plates="outline"`` or ``"none"`` keeps overlays readable.

    Args:
        arm: the :class:`Arm` to draw.
        stiffness: as in :meth:`Arm.frames`, N/mm.
        tendon_length: as in :meth:`Arm.frames`, mm.
        ax: a 3-D Axes to draw on (a new figure when omitted).
        model: the :class:`Model`, as in :meth:`Arm.frames`.
        frames: also draw each plate's axes.
        color: one colour for everything of this call (default: springs grey, tendon red).
        alpha: opacity.
        label: legend label of the tendon line.
        plates: ``"full"`` (filled discs with their rims), ``"outline"`` (rims only) or
            ``"none"``.
        exaggerate: how many times larger than true every bend is drawn (``>= 1``; 1 is the
            true pose). A figure drawn exaggerated carries the text ``"bend drawn x<factor>"``
            (``gid="exaggeration"``).
        view: ``"auto"`` turns the view so the bend is seen side on (the camera perpendicular
            to the plane of the most leaning tip), ``(elevation, azimuth)`` in degrees sets
            it, ``None`` leaves the Axes' view as it is.
    """
    factor, angles_given = check_drawing(plates, exaggerate, view)
    ax = _axes(ax, True)
    overlay = any(line.get_gid() == "tendon" for line in ax.lines)
    transforms = np.asarray(arm.frames(stiffness, tendon_length, model=model))
    transforms = _exaggerated(arm, transforms.reshape(-1, arm.n_segments + 1, 4, 4), factor)
    spring_angles = arm.spring_angles  # (n_segments, n_springs)
    rings = np.stack(
        [np.cos(spring_angles), np.sin(spring_angles), np.zeros_like(spring_angles)], axis=-1
    )
    circle_angles = np.linspace(0.0, 2.0 * np.pi, 73)
    circle = np.stack(
        [np.cos(circle_angles), np.sin(circle_angles), np.zeros_like(circle_angles)], axis=1
    )
    Poly3DCollection = require("mpl_toolkits.mplot3d.art3d", "plot", "plot_arm").Poly3DCollection  # type: ignore[attr-defined]

    drawn = []
    for index, frame in enumerate(transforms):
        for plate in range(arm.n_segments + 1 if plates != "none" else 0):
            radius = float(
                max(
                    arm.plate_radius[min(plate, arm.n_segments - 1)],
                    arm.plate_radius[max(plate - 1, 0)],
                )
            )
            outline = _apply(frame[plate], radius * circle)
            if plates == "full":
                disc = Poly3DCollection(
                    [outline],
                    facecolor=color or "#9ecae1",
                    edgecolor=color or "#3182bd",
                    alpha=0.12 * alpha,
                    linewidth=0.6,
                )
                disc.set_gid("plate")
                ax.add_collection3d(disc)
            else:
                (rim,) = ax.plot(
                    *outline.T, color=color or "#3182bd", alpha=0.5 * alpha, linewidth=0.7
                )
                rim.set_gid("plate")
            drawn.append(outline)
        for segment in range(arm.n_segments):
            attach = arm.spring_radius[segment] * rings[segment]
            bottom = _apply(frame[segment], attach)
            # The springs end on the top plate's inner face, its thickness below the frame.
            top = _apply(
                frame[segment + 1], attach - [0.0, 0.0, float(arm.plate_thickness[segment])]
            )
            for v in range(arm.n_springs):
                (line,) = ax.plot(
                    *np.stack([bottom[v], top[v]]).T,
                    color=color or "0.35",
                    alpha=alpha,
                    linewidth=1.2,
                )
                line.set_gid("spring")
            drawn.extend([bottom, top])
        centres = frame[:, :3, 3]
        (tendon,) = ax.plot(
            *centres.T,
            color=color or "tab:red",
            alpha=alpha,
            linewidth=1.5,
            label=label if index == 0 else None,
        )
        tendon.set_gid("tendon")
        tip = ax.scatter(
            *centres[-1], color=color or "tab:red", alpha=alpha, s=18, depthshade=False
        )
        tip.set_gid("tip")
        if frames:
            scale = 0.5 * float(np.min(arm.spring_radius))
            for plate_frame in frame:
                for axis, axis_color in zip(range(3), ("tab:red", "tab:green", "tab:blue")):
                    end = plate_frame[:3, 3] + scale * plate_frame[:3, axis]
                    (arrow,) = ax.plot(
                        *np.stack([plate_frame[:3, 3], end]).T, color=axis_color, linewidth=0.8
                    )
                    arrow.set_gid("frame")
        drawn.append(centres)
    # Overlays share the Axes: its limits cover everything drawn on it so far (since it was
    # last cleared: then it holds only what this call drew).
    previous = getattr(ax, "_stiffarm_drawn", None) if overlay else None
    points = np.concatenate(drawn + ([previous] if previous is not None else []))
    ax._stiffarm_drawn = points
    _equal_3d(ax, points)
    if factor != 1.0 and not any(t.get_gid() == "exaggeration" for t in ax.texts):
        note = ax.text2D(
            0.98,
            0.98,
            f"bend drawn x{factor:g}\n(sideways offsets and tilts;\naxial lengths true)",
            transform=ax.transAxes,
            fontsize="small",
            color="0.3",
            horizontalalignment="right",
            verticalalignment="top",
        )
        note.set_gid("exaggeration")
    if angles_given is not None:
        ax.view_init(elev=angles_given[0], azim=angles_given[1])
    elif view is not None:
        _view_towards_bend(ax, transforms)
    return ax


def check_drawing(
    plates: Any, exaggerate: Any, view: Any
) -> Tuple[float, Optional[Tuple[float, float]]]:
    """``plot_arm``'s drawing options, validated: the exaggeration factor and the view angles
    given (``None`` for ``"auto"`` or ``None``)."""
    if not isinstance(plates, str) or plates not in _PLATES:
        raise invalid("plates", f"got {plates!r}, allowed: {', '.join(map(repr, _PLATES))}")
    real = isinstance(exaggerate, (int, float, np.integer, np.floating))
    if (
        isinstance(exaggerate, (bool, np.bool_))
        or not real
        or not (np.isfinite(exaggerate) and exaggerate >= 1.0)
    ):
        raise invalid("exaggerate", f"got {exaggerate!r}, allowed: a finite factor >= 1")
    if view is None or (isinstance(view, str) and view == "auto"):
        return float(exaggerate), None
    try:
        angles = np.asarray(view, dtype=float)
    except (TypeError, ValueError):
        angles = np.array([np.nan])
    if isinstance(view, str) or angles.shape != (2,) or not np.all(np.isfinite(angles)):
        raise invalid(
            "view", f"got {view!r}, allowed: 'auto', (elevation, azimuth) in degrees or None"
        )
    return float(exaggerate), (float(angles[0]), float(angles[1]))


#: The views of ``plot_trajectory``.
_VIEWS = ("3d", "xy", "xz", "yz", "bend")

#: Curves closer than this share of the plotted extent cannot be told apart on a figure.
_COINCIDE = 0.01


def _bend_direction(points: np.ndarray) -> np.ndarray:
    """The unit horizontal direction of the point that leans furthest from the base axis
    (``+x`` for a straight path)."""
    lean = np.hypot(points[:, 0], points[:, 1])
    if lean.size == 0 or float(lean.max()) == 0.0:
        return np.array([1.0, 0.0])
    x, y = points[int(np.argmax(lean)), :2]
    return np.array([x, y]) / float(np.hypot(x, y))


def _projected(points: np.ndarray, view: str, direction: Optional[np.ndarray]) -> np.ndarray:
    """``points`` (k, 3) in the coordinates a view draws: all three, two of them, or for
    ``"bend"`` (the offset along ``direction``, z)."""
    if view == "3d":
        return points
    if view == "bend":
        assert direction is not None
        return np.stack([points[:, :2] @ direction, points[:, 2]], axis=1)
    return points[:, ["xyz".index(c) for c in view]]


def _coinciding(ax: Any, drawn: np.ndarray, positions: np.ndarray) -> Optional[Tuple[str, float]]:
    """The label of a trajectory already on ``ax`` that ``drawn`` (its view coordinates) would
    hide or be hidden by, and the largest distance of their positions in space, mm (which a
    projection can understate)."""
    for line in ax.get_lines():
        if line.get_gid() != "trajectory":
            continue
        other = getattr(line, "_stiffarm_points", None)
        if other is None or other.shape != drawn.shape:
            continue
        both = np.concatenate([other, drawn])
        extent = float(np.max(both.max(axis=0) - both.min(axis=0)))
        if np.max(np.linalg.norm(other - drawn, axis=1)) <= _COINCIDE * max(extent, 1e-300):
            apart = np.linalg.norm(line._stiffarm_positions - positions, axis=1)
            return str(line.get_label()), float(np.max(apart))
    return None


def plot_trajectory(
    arm: Arm,
    stiffness: ArrayLike,
    tendon_length: ArrayLike,
    ax: Any = None,
    *,
    measured: Optional[ArrayLike] = None,
    model: Model = DEFAULT_MODEL,
    view: str = "3d",
    label: str = "model",
    color: Optional[str] = None,
    linestyle: Any = None,
) -> Any:
    """The end-effector path over a tendon sweep (Fig. 3c, 4c-d), optionally against measured
    points.

    A path that would lie on one already drawn on the Axes (within 1% of the plotted extent,
    where the eye cannot separate them) is drawn dashed over it, and its legend entry says so
    with their largest distance in space: ``"exact (= paper here, at most 0.02 mm apart)"``.
    Pass ``linestyle`` to draw a path dashed (or otherwise) in any case.

    Args:
        arm: the :class:`Arm`.
        stiffness: one configuration, N/mm.
        tendon_length: the sweep, ``(steps,)`` mm.
        ax: the Axes (3-D for ``view="3d"``); a new figure when omitted.
        measured: ``(k, 3)`` measured positions, mm; when ``k == steps`` the RMSE against the
            model is shown in the legend.
        model: the :class:`Model`, as in :meth:`Arm.forward`.
        view: ``"3d"``; a projection ``"xy"`` (top), ``"xz"``, ``"yz"``; or ``"bend"``, the
            vertical plane of the bend: the offset along the direction the tip leans furthest
            in (the direction of the first path on the Axes, so overlays share it) against z.
        label: the legend label of the path.
        color: its colour (default blue).
        linestyle: its matplotlib line style (default solid; dashed over a path it hides).
    """
    if view not in _VIEWS:
        raise invalid("view", f"got {view!r}, allowed: {', '.join(map(repr, _VIEWS))}")
    ax = _axes(ax, view == "3d")
    positions = np.asarray(arm.forward(stiffness, tendon_length, model=model).position).reshape(
        -1, 3
    )
    direction = None
    if view == "bend":
        # The first path on the Axes (since it was last cleared) sets the plane.
        drawn_paths = [line for line in ax.get_lines() if line.get_gid() == "trajectory"]
        direction = getattr(ax, "_stiffarm_bend", None) if drawn_paths else None
        if direction is None:
            direction = ax._stiffarm_bend = _bend_direction(positions)
    drawn = _projected(positions, view, direction)
    style: dict = dict(color=color or "tab:blue", label=label)
    if linestyle is not None:
        style["linestyle"] = linestyle
    same = _coinciding(ax, drawn, positions)
    if same is not None:
        style.setdefault("linestyle", (0, (4, 3)))
        style["linewidth"] = 2.0
        style["label"] = f"{label} (= {same[0]} here, at most {same[1]:.2g} mm apart)"
    (line,) = ax.plot(*drawn.T, **style)
    line.set_gid("trajectory")
    line._stiffarm_points, line._stiffarm_positions = drawn, positions
    points = [positions]
    if measured is not None:
        data = np.asarray(measured, dtype=float).reshape(-1, 3)
        text = "measured"
        if data.shape == positions.shape:
            rmse = float(np.sqrt(np.mean(np.sum((data - positions) ** 2, axis=1))))
            text += f" (RMSE {rmse:.3f} mm)"
        (marker,) = ax.plot(
            *_projected(data, view, direction).T,
            linestyle="none",
            marker="o",
            markersize=3,
            color="tab:orange",
            label=text,
        )
        marker.set_gid("measured")
        points.append(data)
    if view == "3d":
        _equal_3d(ax, np.concatenate(points))
    else:
        if view == "bend":
            assert direction is not None
            azimuth = float(np.degrees(np.arctan2(direction[1], direction[0])))
            ax.set_xlabel(f"offset towards azimuth {azimuth:.0f} deg [mm]")
            ax.set_ylabel("z [mm]")
        else:
            ax.set_xlabel(f"{view[0]} [mm]")
            ax.set_ylabel(f"{view[1]} [mm]")
        if view == "xy":  # a top view: keep true proportions of the horizontal motion
            ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return ax


#: The planes ``plot_energy_landscape`` slices the landscape along.
_PLANES = ("horizontal", "trajectory")


def plot_energy_landscape(
    arm: Arm,
    stiffness: ArrayLike,
    length: float,
    ax: Any = None,
    *,
    segment: int = 0,
    extent: Optional[float] = None,
    resolution: int = 201,
    path_lengths: Optional[ArrayLike] = None,
    levels: int = 30,
    plane: str = "horizontal",
) -> Any:
    """One segment's energy (Eq. 13) over its tip positions, with the plate-collision limit,
    the free minimum and the equilibrium (Fig. 3b).

    ``plane="horizontal"`` slices the landscape at one segment length ``length``: the energy
    over ``(x, y)``, the free minimum of that slice (hollow where it lies beyond the limit,
    which no pose reaches) and the equilibria the paper's projection and the exact minimum on
    the limit give there. ``plane="trajectory"`` is the paper's own slice, the vertical plane
    through the base axis that contains the contraction's path (``path_lengths``): the energy
    over the offset along the bend and the height, the limit on both sides, each length's
    lowest energy and the equilibrium path in both models. Positions outside a slice's poses
    (``|p| > d``) are left blank.

    Args:
        arm: the :class:`Arm`.
        stiffness: that segment's ring ``(n_springs,)`` or the arm's ``(n_segments,
            n_springs)``, N/mm.
        length: the segment length ``d`` of the horizontal slice, mm (for the trajectory
            slice, the contraction's last length unless ``path_lengths`` is given).
        ax: the Axes; a new figure when omitted.
        segment: which segment (0-based).
        extent: half-width of the plotted offsets, mm (default: 1.5 times the collision-limit
            radius ``d^2 / (2 R_o)``, at least the free minimum's distance).
        resolution: grid points per axis.
        path_lengths: segment lengths (mm) of a contraction. The horizontal slice draws its
            equilibrium tips as a path (they lie at other lengths than the slice); the
            trajectory slice spans them (default: from the rest length to ``length``).
        levels: contour levels.
        plane: ``"horizontal"`` or ``"trajectory"``.
    """
    if plane not in _PLANES:
        raise invalid("plane", f"got {plane!r}, allowed: {', '.join(map(repr, _PLANES))}")
    ax = _axes(ax, False)
    ring = np.asarray(stiffness, dtype=float)
    if ring.ndim == 2:
        ring = ring[segment]
    single = Arm(
        1,
        arm.n_springs,
        float(arm.rest_length[segment]),
        float(arm.spring_radius[segment]),
        float(arm.plate_radius[segment]),
    )
    plate_radius = float(single.plate_radius[0])
    if plane == "trajectory":
        sweep = (
            np.linspace(float(single.rest_length[0]), length, 81)
            if path_lengths is None
            else np.asarray(path_lengths, dtype=float).reshape(-1)
        )
        if not (sweep.size > 1 and np.all(np.isfinite(sweep)) and np.ptp(sweep) > 0.0):
            argument = "length" if path_lengths is None else "path_lengths"
            raise invalid(
                argument,
                "the trajectory slice spans a contraction: at least two distinct finite "
                "segment lengths (mm), e.g. path_lengths=np.linspace(31, 11, 81)",
            )
        _trajectory_slice(ax, arm, single, ring, segment, sweep, extent, resolution, levels)
        return ax
    free = _free_minimum(single, ring, length)
    limit = length * length / (2.0 * plate_radius)
    if extent is None:
        extent = 1.5 * max(limit, float(np.nan_to_num(np.hypot(*free))))
        extent = min(extent, 0.95 * length)
    axis = np.linspace(-extent, extent, resolution)
    x, y = np.meshgrid(axis, axis)
    energy = np.asarray(arm.energy_landscape(ring, segment, length, x, y))
    contour = ax.contourf(x, y, energy, levels=levels, cmap="viridis")
    contour.set_gid("landscape")
    ax.figure.colorbar(contour, ax=ax, label="energy [N mm]")
    angles = np.linspace(0.0, 2.0 * np.pi, 181)
    (circle,) = ax.plot(
        limit * np.cos(angles),
        limit * np.sin(angles),
        "w--",
        linewidth=1.0,
        label="collision limit (Eq. 3)",
    )
    circle.set_gid("limit")
    if np.all(np.isfinite(free)):
        beyond = float(np.hypot(*free)) > limit
        (minimum,) = ax.plot(
            *free,
            marker="*",
            markersize=13,
            markerfacecolor="none" if beyond else "white",
            markeredgecolor="white" if beyond else "black",
            linestyle="none",
            label="free minimum, beyond the limit (no pose)" if beyond else "free minimum",
        )
        minimum.set_gid("minimum")
    paper_tip = np.asarray(single.forward(ring, length, model=_PAPER).position[:2])
    exact_tip = np.asarray(single.forward(ring, length, model=_PAPER_ON_THE_DISC).position[:2])
    for tip, marker, name in (
        (paper_tip, "o", "equilibrium, paper (projected)"),
        (exact_tip, "D", "equilibrium, exact (lowest on the limit)"),
    ):
        (point,) = ax.plot(
            *tip,
            marker=marker,
            markersize=7 if marker == "o" else 5,
            markerfacecolor="tab:red" if marker == "o" else "none",
            markeredgecolor="tab:red" if marker == "o" else "yellow",
            linestyle="none",
            label=name,
        )
        point.set_gid("equilibrium")
    if path_lengths is not None:
        path = np.asarray(path_lengths, dtype=float)
        tips = np.asarray(single.forward(ring, path, model=_PAPER).position)
        (path,) = ax.plot(
            tips[:, 0],
            tips[:, 1],
            color="tab:red",
            linewidth=1.0,
            alpha=0.6,
            label="tip path of the contraction (other lengths)",
        )
        path.set_gid("path")
    ax.set_xlim(-extent, extent)
    ax.set_ylim(-extent, extent)
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title(f"segment {segment + 1}: energy at d = {length:g} mm")
    ax.legend(loc="upper right", fontsize="x-small")
    return ax


def _free_minimum(single: Arm, ring: np.ndarray, length: ArrayLike) -> np.ndarray:
    """The tip ``(..., 2)`` of the energy's free minimum at each length (no plate limit), NaN
    where the closed form has no pose."""
    lengths = np.atleast_1d(np.asarray(length, dtype=float))
    out = np.full((lengths.size, 2), np.nan)
    for index, d in enumerate(lengths):
        try:
            out[index] = single.forward(ring, d, model=_PAPER_WITHOUT_PLATES).position[:2]
        except ValueError:  # no pose without plates: no free minimum to show
            pass
    return out.reshape(np.shape(length) + (2,))


def _trajectory_slice(
    ax: Any,
    arm: Arm,
    single: Arm,
    ring: np.ndarray,
    segment: int,
    sweep: np.ndarray,
    extent: Optional[float],
    resolution: int,
    levels: int,
) -> None:
    """The paper's Fig. 3b: the landscape on the vertical plane of the bend."""
    paper = np.asarray(single.forward(ring, sweep, model=_PAPER).position)
    exact = np.asarray(single.forward(ring, sweep, model=_PAPER_ON_THE_DISC).position)
    direction = _bend_direction(paper)
    free = _free_minimum(single, ring, sweep) @ direction
    limits = sweep**2 / (2.0 * float(single.plate_radius[0]))
    if extent is None:
        offsets_seen = np.concatenate(
            [np.abs(free[np.isfinite(free)]), np.abs(paper[:, :2] @ direction)]
        )
        extent = 2.0 * float(offsets_seen.max(initial=0.0)) or float(limits.max())
        extent = min(extent, 0.95 * float(sweep.min()))
    lengths = np.linspace(float(sweep.min()), float(sweep.max()), resolution)
    offsets = np.linspace(-extent, extent, resolution)
    d, r = np.meshgrid(lengths, offsets, indexing="ij")
    energy = np.asarray(arm.energy_landscape(ring, segment, d, r * direction[0], r * direction[1]))
    height = np.sqrt(np.maximum(d**2 - r**2, 0.0))
    # The axial compression dominates the energy (it grows as (l0 - d)^2): levels at equal
    # shares of the plotted values keep the sideways valley the path follows visible.
    shares = np.unique(np.nanpercentile(energy, np.linspace(0.0, 100.0, levels + 1)))
    contour = ax.contourf(r, height, energy, levels=shares, cmap="viridis")
    contour.set_gid("landscape")
    ax.figure.colorbar(contour, ax=ax, label="energy [N mm] (levels at equal shares)")
    for side in (1.0, -1.0):
        edge = side * np.minimum(limits, sweep)
        (line,) = ax.plot(
            edge,
            np.sqrt(np.maximum(sweep**2 - edge**2, 0.0)),
            "w--",
            linewidth=1.0,
            label="collision limit (Eq. 3)" if side > 0 else None,
        )
        line.set_gid("limit")
    (lowest,) = ax.plot(
        free,
        np.sqrt(np.maximum(sweep**2 - free**2, 0.0)),
        color="white",
        linestyle=":",
        linewidth=1.5,
        label="lowest energy at each length (no limit)",
    )
    lowest.set_gid("minimum")
    for tips, style, name in (
        (paper, dict(color="tab:red", linewidth=2.0), "equilibrium path, paper"),
        (
            exact,
            dict(color="yellow", linewidth=1.2, linestyle=(0, (4, 3))),
            "equilibrium path, exact",
        ),
    ):
        same = np.max(np.linalg.norm(tips - paper, axis=1)) if tips is exact else None
        if same is not None and same <= _COINCIDE * extent:
            name += f" (= paper here, at most {same:.2g} mm apart)"
        (path,) = ax.plot(tips[:, :2] @ direction, tips[:, 2], label=name, **style)
        path.set_gid("path")
    azimuth = float(np.degrees(np.arctan2(direction[1], direction[0])))
    ax.set_xlabel(f"offset towards azimuth {azimuth:.0f} deg [mm]")
    ax.set_ylabel("z [mm]")
    ax.set_xlim(-extent, extent)
    low = float(np.min(np.concatenate([paper[:, 2], exact[:, 2]])))
    ax.set_ylim(low - 0.05 * (float(sweep.max()) - low), float(sweep.max()))
    ax.set_title(f"segment {segment + 1}: energy on the plane of its path")
    ax.legend(loc="lower left", fontsize="x-small")


def plot_stiffness_history(result: ControlResult, ax: Any = None, *, segment: int = 0) -> Any:
    """Each spring's stiffness over controller time (Fig. 5)."""
    ax = _axes(ax, False)
    stiffness = result.stiffness[:, segment, :]
    for v in range(stiffness.shape[1]):
        (line,) = ax.plot(result.t, stiffness[:, v], label=f"$k_{v + 1}$")
        line.set_gid("stiffness")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("stiffness [N/mm]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small", ncol=2)
    return ax


def plot_control_error(
    results: Union[ControlResult, Sequence[ControlResult]],
    ax: Any = None,
    *,
    tol: Optional[float] = None,
    log: bool = True,
    labels: Optional[Sequence[str]] = None,
) -> Any:
    """End-effector error ``|P - P_des|`` over controller time, one line per run, with the
    convergence tolerance."""
    ax = _axes(ax, False)
    runs = [results] if isinstance(results, ControlResult) else list(results)
    for index, run in enumerate(runs):
        label = labels[index] if labels is not None else None
        (line,) = ax.plot(run.t, run.error, linewidth=1.0, label=label)
        line.set_gid("error")
    if tol is not None:
        tolerance = ax.axhline(
            tol, color="black", linestyle="--", linewidth=0.8, label=f"tolerance {tol:g} mm"
        )
        tolerance.set_gid("tolerance")
    if log:
        ax.set_yscale("log")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("error |P - P_des| [mm]")
    ax.grid(True, alpha=0.3)
    if labels is not None or tol is not None:
        ax.legend(loc="best", fontsize="small")
    return ax


def plot_reachable(
    region: Union[ReachableBoundary, ReachableSample],
    ax: Any = None,
    *,
    color: str = "tab:blue",
    label: Optional[str] = None,
) -> Any:
    """The reachable end-effector positions of :func:`stiffarm.reachable`, seen from above:
    one segment's exact boundary as a closed curve (``gid="reachable"``), several segments'
    Monte-Carlo samples as points."""
    ax = _axes(ax, False)
    if isinstance(region, ReachableBoundary):
        closed = np.vstack([region.boundary, region.boundary[:1]])
        (line,) = ax.plot(
            closed[:, 0],
            closed[:, 1],
            color=color,
            label=label or f"reachable at {region.tendon_length:g} mm",
        )
        line.set_gid("reachable")
    else:
        (points,) = ax.plot(
            region.samples[:, 0],
            region.samples[:, 1],
            ".",
            markersize=1.5,
            color=color,
            alpha=0.4,
            label=label or f"samples at {region.tendon_length:g} mm",
        )
        points.set_gid("reachable")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return ax


def plot_payload_sweep(
    arm: Arm,
    stiffness: ArrayLike,
    tendon_length: float,
    payloads: ArrayLike,
    ax: Any = None,
    *,
    gravity: ArrayLike = (0.0, 0.0, -9.81),
    model: Model = DEFAULT_MODEL,
    label: Optional[str] = None,
) -> Any:
    """The end effector's displacement along gravity against a payload hung at the tip.

    For each payload mass ``m`` (kg) the loaded equilibrium is solved with ``tip_force = m
    gravity`` (and gravity on the arm's own ``plate_mass``), and the tip's displacement from
    the arm without a payload, projected on the gravity direction, is drawn in mm (solid,
    ``gid="payload"``). The dashed line (``gid="tangent"``) is the linear prediction of the
    tip compliance at zero payload, ``u . C (m g)``: where the curves part, the arm's response
    is no longer linear in the load (large bending, the tendon slackening, a plate limit).
    ``model``: the :class:`Model` (exact lengths: loads need them).
    """
    ax = _axes(ax, False)
    masses = np.asarray(payloads, float).reshape(-1)
    g = np.asarray(gravity, float)
    if g.shape != (3,) or not np.all(np.isfinite(g)) or not np.any(g):
        raise invalid("gravity", f"expected a finite, nonzero (3,) vector in m/s^2, got {g!r}")
    direction = g / np.linalg.norm(g)
    forces = masses[:, None] * g
    options = dict(model=model, gravity=g)
    base = arm.forward(stiffness, tendon_length, **options, tip_force=np.zeros(3)).position
    loaded = arm.forward(stiffness, tendon_length, **options, tip_force=forces).position
    compliance = arm.tip_compliance(stiffness, tendon_length, **options)
    sag = (loaded - base) @ direction
    tangent = forces @ compliance.T @ direction
    (line,) = ax.plot(masses * 1e3, sag, label=label or "loaded equilibrium")
    line.set_gid("payload")
    (dashed,) = ax.plot(
        masses * 1e3,
        tangent,
        linestyle="--",
        color=line.get_color(),
        alpha=0.7,
        label=f"{label + ': ' if label else ''}tip compliance (linear)",
    )
    dashed.set_gid("tangent")
    ax.set_xlabel("payload at the tip [g]")
    ax.set_ylabel("tip displacement along gravity [mm]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return ax


def plot_stiffness_ellipsoid(
    arm: Arm,
    stiffness: ArrayLike,
    tendon_length: float,
    ax: Any = None,
    *,
    model: Model = DEFAULT_MODEL,
    hold: str = "force",
    scale: Optional[float] = None,
    color: str = "tab:purple",
) -> Any:
    """The tip stiffness (:meth:`Arm.tip_stiffness`) as an ellipsoid at the end effector, on
    the arm drawn at true scale: the unit sphere mapped through ``scale K_tip``, so its
    principal axes are the eigenvectors of ``K_tip`` and its semi-axes ``scale`` mm per N/mm
    of the principal stiffnesses (listed in the legend, N/mm); the long axis is where the tip
    is stiffest. Between the principal axes the radius is not ``u^T K_tip u``.

    ``hold="force"`` (default here) is a force-controlled tendon: with its length held
    (``"length"``) the axial stiffness is the tendon's own, thousands of times the bending
    ones, and the ellipsoid becomes a needle (the legend says so either way).

    Args:
        arm: the :class:`Arm`.
        stiffness: one configuration, N/mm.
        tendon_length: mm.
        ax: a 3-D Axes (a new figure when omitted).
        model: the :class:`Model`, as in :meth:`Arm.tip_stiffness`.
        hold: ``"force"`` or ``"length"``, as in :meth:`Arm.tip_stiffness`.
        scale: mm per N/mm of the semi-axes (default: the largest semi-axis a third of the
            arm's rest length).
        color: the ellipsoid's colour.
    """
    ring = np.asarray(stiffness, dtype=float)
    single = [(arm.n_segments, arm.n_springs)] + ([(arm.n_springs,)] if arm.n_segments == 1 else [])
    if np.ndim(tendon_length) != 0 or ring.shape not in single:
        raise invalid("stiffness", "expected one configuration (a batch draws no ellipsoid)")
    real = isinstance(scale, (int, float, np.integer, np.floating))
    if scale is not None and (
        isinstance(scale, (bool, np.bool_)) or not real or not (np.isfinite(scale) and scale > 0)
    ):
        raise invalid("scale", f"got {scale!r}, allowed: a finite mm per N/mm > 0")
    tip_k = np.asarray(arm.tip_stiffness(ring, tendon_length, model=model, hold=hold), float)
    values, vectors = np.linalg.eigh(tip_k)
    if scale is None:
        scale = float(np.sum(arm.rest_length)) / 3.0 / float(values.max())
    ax = plot_arm(
        arm, stiffness, tendon_length, ax, model=model, plates="outline", alpha=0.5,
    )  # fmt: skip
    tip = np.asarray(arm.forward(stiffness, tendon_length, model=model).position)
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 40), np.linspace(0, np.pi, 20))
    sphere = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], axis=-1)
    surface = tip + (sphere * (scale * values)) @ vectors.T
    mesh = ax.plot_wireframe(
        surface[..., 0], surface[..., 1], surface[..., 2], color=color, linewidth=0.4, alpha=0.6
    )
    mesh.set_gid("ellipsoid")
    names = ", ".join(f"{value:.3g}" for value in values)
    for index in range(3):
        end = tip + scale * values[index] * vectors[:, index]
        (axis,) = ax.plot(
            *np.stack([2 * tip - end, end]).T,
            color=color,
            linewidth=1.5,
            label=f"principal stiffnesses {names} N/mm (hold={hold})" if index == 2 else None,
        )
        axis.set_gid("principal")
    previous = getattr(ax, "_stiffarm_drawn", None)
    points = surface.reshape(-1, 3)
    ax._stiffarm_drawn = points if previous is None else np.concatenate([previous, points])
    _equal_3d(ax, ax._stiffarm_drawn)
    ax.legend(loc="upper left", fontsize="x-small")
    return ax


def plot_stiffness_range(
    ranges: Sequence[Any],
    ax: Any = None,
    *,
    reference: Optional[ArrayLike] = None,
    label: Optional[str] = None,
    color: str = "tab:green",
) -> Any:
    """The achievable tip stiffness at one position against the direction: for each
    :class:`StiffnessRange` (from :func:`stiffness_range`, directions in the x-y plane) the
    band from its least to its greatest ``u^T K_tip u`` (N/mm, log scale) at the direction's
    angle from +x, and, given ``reference`` (a ``(3, 3)`` ``K_tip``, N/mm), that matrix's
    ``u^T K u`` over every angle (the stiffness of one ring holding the tip there).

    The ends are local optima from several starts (:func:`stiffness_range`): the true range
    is at least this wide.
    """
    from ._results import StiffnessRange

    results = list(ranges)
    if not results or not all(isinstance(r, StiffnessRange) for r in results):
        raise invalid("ranges", "expected a non-empty sequence of StiffnessRange results")
    directions = np.array([r.direction for r in results])
    if np.abs(directions[:, 2]).max() > 1e-9:
        raise invalid("ranges", "expected directions in the x-y plane (u_z = 0)")
    # u and -u give the same stiffness: fold the angles into [0, 180) degrees.
    angles = np.degrees(np.arctan2(directions[:, 1], directions[:, 0])) % 180.0
    order = np.argsort(angles)
    angles = angles[order]
    least = np.array([r.least for r in results])[order]
    greatest = np.array([r.greatest for r in results])[order]
    if angles[0] == 0.0:  # -u at 180 degrees: the same stiffness, drawn to close the curve
        angles = np.append(angles, 180.0)
        least, greatest = np.append(least, least[0]), np.append(greatest, greatest[0])
    ax = _axes(ax, False)
    ax.fill_between(angles, least, greatest, color=color, alpha=0.25, linewidth=0)
    ax.plot(angles, greatest, "^-", color=color, markersize=4,
            label=(label + ": " if label else "") + "greatest found")  # fmt: skip
    ax.plot(angles, least, "v-", color=color, markersize=4,
            label=(label + ": " if label else "") + "least found")  # fmt: skip
    if reference is not None:
        matrix = np.asarray(reference, dtype=float)
        if matrix.shape != (3, 3) or not np.all(np.isfinite(matrix)):
            raise invalid("reference", "expected a finite (3, 3) tip stiffness in N/mm")
        theta = np.radians(np.linspace(0.0, 180.0, 181))
        u = np.stack([np.cos(theta), np.sin(theta), np.zeros_like(theta)], axis=1)
        ax.plot(np.degrees(theta), np.einsum("ar,rc,ac->a", u, matrix, u), "k--", linewidth=1,
                label="one ring holding the tip")  # fmt: skip
    ax.set_yscale("log")
    ax.set_xlim(0.0, 180.0)
    # Room below the band for the legend, so it hides none of it.
    low, high = ax.get_ylim()
    ax.set_ylim(low / 12.0, high)
    ax.set_xlabel("direction in the x-y plane, degrees from +x")
    ax.set_ylabel("tip stiffness along it, N/mm")
    ax.legend(fontsize="x-small", loc="lower center", ncol=3)
    return ax
