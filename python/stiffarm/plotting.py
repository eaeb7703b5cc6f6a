"""Plotting helpers (matplotlib, imported only when a helper runs).

Every helper takes ``ax=None`` (a new figure when omitted) and returns the Axes it drew on.
Artists carry a ``gid`` naming what they show (``"plate"``, ``"spring"``, ``"tendon"``,
``"tip"``, ``"trajectory"``, ``"measured"``, ``"landscape"``, ``"minimum"``, ``"path"``,
``"limit"``, ``"stiffness"``, ``"error"``, ``"tolerance"``, ``"payload"``, ``"tangent"``), so
figures can be inspected.
Lengths in mm, stiffness in N/mm, time in s.
"""

from __future__ import annotations

from typing import Any, Optional, Sequence, Union

import numpy as np
from numpy.typing import ArrayLike

from ._arm import Arm
from ._arrays import require
from ._control import ControlResult
from ._errors import invalid
from ._reach import ReachableBoundary, ReachableSample

__all__ = [
    "plot_arm",
    "plot_trajectory",
    "plot_energy_landscape",
    "plot_stiffness_history",
    "plot_control_error",
    "plot_reachable",
    "plot_payload_sweep",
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


def plot_arm(
    arm: Arm,
    stiffness: ArrayLike,
    tendon_length: ArrayLike,
    ax: Any = None,
    *,
    lengths: str = "paper",
    workspace: str = "project",
    frames: bool = False,
    color: Optional[str] = None,
    alpha: float = 1.0,
    label: Optional[str] = None,
) -> Any:
    """Draw the arm in 3-D: plates as discs of radius ``R_o``, springs as straight lines
    between their attachment points (Eq. 2), the tendon through the plate centres, and the
    end effector. A batch of configurations is drawn as overlays.

    Args:
        arm: the :class:`Arm` to draw.
        stiffness: as in :meth:`Arm.frames`, N/mm.
        tendon_length: as in :meth:`Arm.frames`, mm.
        lengths: as in :meth:`Arm.frames`.
        workspace: as in :meth:`Arm.frames`.
        frames: also draw each plate's axes.
        color: one colour for everything of this call (default: springs grey, tendon red).
        alpha: opacity.
        label: legend label of the tendon line.
    """
    ax = _axes(ax, True)
    transforms = np.asarray(
        arm.frames(stiffness, tendon_length, lengths=lengths, workspace=workspace)
    )
    transforms = transforms.reshape(-1, arm.n_segments + 1, 4, 4)
    angles = arm.spring_angles  # (n_segments, n_springs)
    rings = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=-1)
    circle_angles = np.linspace(0.0, 2.0 * np.pi, 73)
    circle = np.stack(
        [np.cos(circle_angles), np.sin(circle_angles), np.zeros_like(circle_angles)], axis=1
    )
    Poly3DCollection = require("mpl_toolkits.mplot3d.art3d", "plot", "plot_arm").Poly3DCollection  # type: ignore[attr-defined]

    drawn = []
    for index, frame in enumerate(transforms):
        for plate in range(arm.n_segments + 1):
            radius = float(
                max(
                    arm.plate_radius[min(plate, arm.n_segments - 1)],
                    arm.plate_radius[max(plate - 1, 0)],
                )
            )
            outline = _apply(frame[plate], radius * circle)
            disc = Poly3DCollection(
                [outline],
                facecolor=color or "#9ecae1",
                edgecolor=color or "#3182bd",
                alpha=0.12 * alpha,
                linewidth=0.6,
            )
            disc.set_gid("plate")
            ax.add_collection3d(disc)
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
    _equal_3d(ax, np.concatenate(drawn))
    return ax


def _draw_path(ax: Any, points: np.ndarray, view: str, **style: Any) -> Any:
    if view == "3d":
        (line,) = ax.plot(*points.T, **style)
    else:
        axes = ["xyz".index(c) for c in view]
        (line,) = ax.plot(points[:, axes[0]], points[:, axes[1]], **style)
    return line


def plot_trajectory(
    arm: Arm,
    stiffness: ArrayLike,
    tendon_length: ArrayLike,
    ax: Any = None,
    *,
    measured: Optional[ArrayLike] = None,
    lengths: str = "paper",
    workspace: str = "project",
    view: str = "3d",
    label: str = "model",
    color: Optional[str] = None,
) -> Any:
    """The end-effector path over a tendon sweep (Fig. 3c, 4c-d), optionally against measured
    points.

    Args:
        tendon_length: the sweep, ``(steps,)`` mm; ``stiffness`` one configuration.
        measured: ``(k, 3)`` measured positions, mm; when ``k == steps`` the RMSE against the
            model is shown in the legend.
        view: ``"3d"`` or a projection ``"xy"``, ``"xz"``, ``"yz"``.
    """
    if view not in ("3d", "xy", "xz", "yz"):
        raise ValueError(f"view: got {view!r}, allowed: '3d', 'xy', 'xz', 'yz'")
    ax = _axes(ax, view == "3d")
    positions = np.asarray(
        arm.forward(stiffness, tendon_length, lengths=lengths, workspace=workspace).position
    ).reshape(-1, 3)
    line = _draw_path(ax, positions, view, color=color or "tab:blue", label=label)
    line.set_gid("trajectory")
    points = [positions]
    if measured is not None:
        data = np.asarray(measured, dtype=float).reshape(-1, 3)
        text = "measured"
        if data.shape == positions.shape:
            rmse = float(np.sqrt(np.mean(np.sum((data - positions) ** 2, axis=1))))
            text += f" (RMSE {rmse:.3f} mm)"
        marker = _draw_path(
            ax,
            data,
            view,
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
        ax.set_xlabel(f"{view[0]} [mm]")
        ax.set_ylabel(f"{view[1]} [mm]")
        if view == "xy":  # a top view: keep true proportions of the horizontal motion
            ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return ax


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
) -> Any:
    """One segment's energy (Eq. 13) over tip positions ``(x, y)`` at a fixed length (Fig. 3b),
    with its minimum, the plate-collision limit and, optionally, the minimum-energy path.

    Args:
        stiffness: that segment's ring ``(n_springs,)`` or the arm's ``(n_segments,
            n_springs)``, N/mm.
        length: the segment length ``d`` of the slice, mm.
        extent: half-width of the square grid, mm (default: 1.5 times the collision-limit
            radius ``d^2 / (2 R_o)``, at least the free minimum's distance).
        path_lengths: segment lengths (mm) of a contraction whose equilibrium tips (the paper's
            rule, projected onto the limit) are drawn as the path.
    """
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
    try:
        free = np.asarray(single.forward(ring, length, workspace="none").position[:2])
    except ValueError:  # the closed form has no pose without plates: no free minimum to show
        free = np.array([np.nan, np.nan])
    limit = length * length / (2.0 * single.plate_radius[0])
    if extent is None:
        extent = 1.5 * max(limit, float(np.nan_to_num(np.hypot(*free))))
        extent = min(extent, 0.95 * length)
    axis = np.linspace(-extent, extent, resolution)
    x, y = np.meshgrid(axis, axis)
    energy = np.asarray(arm.energy_landscape(ring, segment, length, x, y))
    contour = ax.contourf(x, y, energy, levels=levels, cmap="viridis")
    contour.set_gid("landscape")
    ax.figure.colorbar(contour, ax=ax, label="energy [N mm]")
    best = np.unravel_index(np.nanargmin(energy), energy.shape)
    (minimum,) = ax.plot(
        x[best],
        y[best],
        marker="*",
        markersize=12,
        color="white",
        markeredgecolor="black",
        linestyle="none",
        label="grid minimum",
    )
    minimum.set_gid("minimum")
    angles = np.linspace(0.0, 2.0 * np.pi, 181)
    (circle,) = ax.plot(
        limit * np.cos(angles),
        limit * np.sin(angles),
        "w--",
        linewidth=1.0,
        label="collision limit (Eq. 3)",
    )
    circle.set_gid("limit")
    if path_lengths is not None:
        tips = np.asarray(single.forward(ring, np.asarray(path_lengths, dtype=float)).position)
        (path,) = ax.plot(
            tips[:, 0], tips[:, 1], color="tab:red", linewidth=1.5, label="equilibrium path"
        )
        path.set_gid("path")
    ax.set_xlim(-extent, extent)
    ax.set_ylim(-extent, extent)
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title(f"segment {segment + 1} energy at d = {length:g} mm")
    ax.legend(loc="upper right", fontsize="small")
    return ax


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
    workspace: str = "exact",
    label: Optional[str] = None,
) -> Any:
    """The end effector's displacement along gravity against a payload hung at the tip.

    For each payload mass ``m`` (kg) the loaded equilibrium is solved with ``tip_force = m
    gravity`` (and gravity on the arm's own ``plate_mass``), and the tip's displacement from
    the arm without a payload, projected on the gravity direction, is drawn in mm (solid,
    ``gid="payload"``). The dashed line (``gid="tangent"``) is the linear prediction of the
    tip compliance at zero payload, ``u . C (m g)``: where the curves part, the arm's response
    is no longer linear in the load (large bending, the tendon slackening, a plate limit).
    """
    ax = _axes(ax, False)
    masses = np.asarray(payloads, float).reshape(-1)
    g = np.asarray(gravity, float)
    if g.shape != (3,) or not np.all(np.isfinite(g)) or not np.any(g):
        raise invalid("gravity", f"expected a finite, nonzero (3,) vector in m/s^2, got {g!r}")
    direction = g / np.linalg.norm(g)
    forces = masses[:, None] * g
    options = dict(lengths="exact", workspace=workspace, gravity=g)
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
