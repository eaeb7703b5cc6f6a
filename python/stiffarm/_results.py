"""Every result type of the package, in one module and one idiom: a frozen dataclass with a
short ``repr``, an HTML table in Jupyter, ``result["name"]`` and ``result.keys()`` as
``scipy.optimize.OptimizeResult`` allows, and no unpacking by position (adding a field never
breaks a caller). Results of something that can fail to converge also carry ``success``,
``status`` and ``message``. (``Calibration`` and ``Uncertainty``, analyses with methods of
their own, live with the calibration and use the same mixin.)"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any, Dict, Iterator, List, Optional, Tuple, Type, TypeVar, Union

import numpy as np
from numpy.typing import ArrayLike

from . import _display, _rotations
from ._arrays import as_float_array
from ._errors import invalid

R = TypeVar("R", bound="Result")


class Result:
    """Mixin of every result dataclass: display, item access by field name, field names."""

    def _headline(self) -> str:
        return ""

    def __repr__(self) -> str:
        return _display.text(type(self).__name__, self._headline(), _display.field_items(self))

    def _repr_html_(self) -> str:
        return _display.html_table(
            type(self).__name__, self._headline(), _display.field_items(self)
        )

    def __getitem__(self, name: str) -> Any:
        """``result["x"]``: the field of that name (``KeyError`` for another name)."""
        if name not in self.field_names():
            raise KeyError(name)
        return getattr(self, name)

    def __iter__(self) -> Iterator[Any]:
        # Results read by name only: a field added later must not shift a caller's unpacking.
        raise TypeError(
            f"a {type(self).__name__} is not iterable: read its fields by name "
            f"(result.keys(): {', '.join(self.field_names())})"
        )

    def keys(self) -> List[str]:
        """The field names, in order."""
        return list(self.field_names())

    @classmethod
    def field_names(cls) -> Tuple[str, ...]:
        """The public field names of this result type, in order."""
        return tuple(f.name for f in fields(cls) if not f.name.startswith("_"))  # type: ignore[arg-type]

    @classmethod
    def _from_fields(cls: Type[R], values: dict) -> R:
        """The result from the core's outputs by name, without the frozen dataclass's
        per-field ``__setattr__`` (a third of the Python wrapper's cost for one
        configuration). ``values`` must hold every field."""
        result = object.__new__(cls)
        result.__dict__.update(values)
        return result


@dataclass(frozen=True, repr=False, eq=False)
class Pose(Result):
    """Equilibrium pose of an arm; every field broadcasts over the call's batch shape ``...``.

    Attributes:
        position: ``(..., 3)`` end-effector position in the base frame, mm: the centre of the
            tip plate's outer face (its spring face when the plate is thin).
        quaternion: ``(..., 4)`` end-effector orientation ``[w, x, y, z]`` in the base frame.
        segment_tips: ``(..., n_segments, 3)`` each segment's top plate, base frame, mm: the
            centre of its outer face (where the next segment's springs begin).
        segment_lengths: ``(..., n_segments)`` each segment's length ``d = |p|`` (Eq. 4), mm.
        tendon_force: ``(...)`` tendon tension ``F = -dE/dl_t``, N: the force that holds this
            pose, the derivative of ``energy`` along the mode's own equilibrium path (in the
            exact modes also every segment's axial balance). 0 when the tendon is slack. In
            ``lengths="paper"`` it is not Eq. 18's springs-in-series value
            ``(sum l0 - l_t) / sum(1/K_eq)``, which sets the paper's lengths but overstates the
            tension of a bent segment (``K_eq`` ignores that bending relaxes it axially).
        energy: ``(...)`` stored spring energy, the sum of Eq. 13 over segments, N*mm.
        at_limit: ``(..., n_segments)`` bool, whether the plate-collision limit (Eq. 3) holds
            that segment.
        spring_lengths: ``(..., n_segments, n_springs)`` spring lengths ``d - 2R e_v . s``
            (Eq. 35), mm.
        spring_forces: ``(..., n_segments, n_springs)`` spring forces ``k_v f(l0 - |l_v|)``,
            N, compression positive (``k_v (l0 - |l_v|)`` for the paper's linear springs).
        potential: ``(...)`` the total potential, N*mm: ``energy`` less the work of the loads
            (``tip_force . position + sum_i m_i gravity . c_i``, ``c_i`` the centre of segment
            ``i``'s top plate); equal to ``energy`` without loads.
    """

    position: np.ndarray
    quaternion: np.ndarray
    segment_tips: np.ndarray
    segment_lengths: np.ndarray
    tendon_force: Union[np.ndarray, np.float64]
    energy: Union[np.ndarray, np.float64]
    at_limit: np.ndarray
    spring_lengths: np.ndarray
    spring_forces: np.ndarray
    potential: Union[np.ndarray, np.float64]

    def _headline(self) -> str:
        text = _display.shape_text(_display.batch_shape(self, _POSE_AXES))
        if self.at_limit is not None and np.any(self.at_limit):
            count = int(np.sum(self.at_limit))
            text += f", {count} segment pose{'' if count == 1 else 's'} at the plate limit"
        return text

    def to_dataframe(self):
        """A pandas DataFrame with one row per configuration (a MultiIndex over several batch
        axes): ``x, y, z`` (mm), ``qw, qx, qy, qz``, ``segment_lengths[i]``,
        ``spring_forces[i,j]`` and so on (units as the fields'); fields not computed
        (``outputs=``) are left out. Needs pandas."""
        return _display.dataframe(
            _display.field_items(self), _display.batch_shape(self, _POSE_AXES), "Pose"
        )


@dataclass(frozen=True, repr=False, eq=False)
class Jacobian(Result):
    """Derivatives of the end-effector pose and the tendon force (from :meth:`Arm.jacobian`),
    batch shape ``...``; the names are the core's.

    Attributes:
        position: ``(..., 3)`` the end-effector position the derivatives are taken at, mm.
        quaternion: ``(..., 4)`` the end-effector quaternion there.
        tendon_force: ``(...)`` the tendon force there, N (``Pose.tendon_force``).
        position_by_stiffness: ``(..., 3, n_segments, n_springs)`` ``dP/dk``, the end-effector
            position's derivative with respect to every spring stiffness, mm per N/mm.
        position_by_tendon_length: ``(..., 3)`` ``dP/dl_t``, dimensionless (mm per mm).
        quaternion_by_stiffness: ``(..., 4, n_segments, n_springs)`` ``dq/dk`` of the
            quaternion ``[w, x, y, z]``, per N/mm.
        quaternion_by_tendon_length: ``(..., 4)`` ``dq/dl_t``, per mm.
        tendon_force_by_stiffness: ``(..., n_segments, n_springs)`` ``dF/dk``, N per N/mm.
        tendon_force_by_tendon_length: ``(...)`` ``dF/dl_t``, N/mm.
        position_by_tip_force: ``(..., 3, 3)`` ``dP/dF``, the tip's compliance to an extra
            tip force, mm/N (the tendon's length held; :meth:`Arm.tip_compliance`), where the
            Jacobian is taken under loads or a nonlinear spring law; ``None`` otherwise.
        quaternion_by_tip_force: ``(..., 4, 3)`` ``dq/dF``, the tip's turn under an extra tip
            force, per N (the tendon's length held), where ``position_by_tip_force`` is given;
            ``None`` otherwise.
        tendon_force_by_tip_force: ``(..., 3)`` ``dT/dF``, N per N, likewise.
    """

    position: np.ndarray
    quaternion: np.ndarray
    tendon_force: Union[np.ndarray, np.float64]
    position_by_stiffness: np.ndarray
    position_by_tendon_length: np.ndarray
    quaternion_by_stiffness: np.ndarray
    quaternion_by_tendon_length: np.ndarray
    tendon_force_by_stiffness: np.ndarray
    tendon_force_by_tendon_length: Union[np.ndarray, np.float64]
    position_by_tip_force: Optional[np.ndarray] = None
    quaternion_by_tip_force: Optional[np.ndarray] = None
    tendon_force_by_tip_force: Optional[np.ndarray] = None

    def _headline(self) -> str:
        return _display.shape_text(
            _display.batch_shape(self, {"tendon_force": 0, "position": 1, "quaternion": 1})
        )


@dataclass(frozen=True, repr=False, eq=False)
class Hessian(Result):
    """Second derivatives of the end-effector position (from :meth:`Arm.hessian`), batch shape
    ``...``. ``N = n_segments * n_springs``: spring ``v`` of segment ``j`` is index
    ``j * n_springs + v`` (``.reshape(..., 3, n, m, n, m)`` gives per-segment axes).

    Attributes:
        position: ``(..., 3)`` the end-effector position, mm.
        position_by_stiffness: ``(..., 3, n_segments, n_springs)`` ``dP/dk``, mm per N/mm (as
            :attr:`Jacobian.position_by_stiffness`).
        position_by_tendon_length: ``(..., 3)`` ``dP/dl_t``, mm per mm.
        position_by_stiffness_stiffness: ``(..., 3, N, N)`` ``d2P/dk dk'``, symmetric in the
            last two axes, mm per (N/mm)^2.
        position_by_stiffness_tendon_length: ``(..., 3, n_segments, n_springs)``
            ``d2P/dk dl_t`` (the derivative of ``position_by_stiffness`` in the tendon), per N/mm.
        position_by_tendon_length_tendon_length: ``(..., 3)`` ``d2P/dl_t2``, per mm.
    """

    position: np.ndarray
    position_by_stiffness: np.ndarray
    position_by_tendon_length: np.ndarray
    position_by_stiffness_stiffness: np.ndarray
    position_by_stiffness_tendon_length: np.ndarray
    position_by_tendon_length_tendon_length: np.ndarray

    def _headline(self) -> str:
        return _display.shape_text(np.shape(self.position)[:-1])


@dataclass(frozen=True, repr=False, eq=False)
class Stability(Result):
    """Each segment's energy (Eq. 7) differentiated in the twist and shear the paper's
    constraints hide (from :meth:`Arm.stability`), batch shape ``...``.

    Attributes:
        torque: ``(..., n_segments)`` N mm, the twisting load the structure must carry to
            hold the pose (0 for symmetric rings).
        shear_force: ``(..., n_segments, 2)`` N, the shearing load likewise.
        torsional_stiffness: ``(..., n_segments)`` ``d2E/dphi2``, N mm/rad.
        shear_stiffness: ``(..., n_segments, 2, 2)`` the shear block of the Hessian, N/mm.
        twist_shear: ``(..., n_segments, 2)`` the mixed twist-shear terms, N.
        torsion_required: ``(..., n_segments)`` N mm/rad, the least torsional stiffness the
            structure must add for the twist to be stable, ``max(0, -d2E/dphi2)``.
        shear_required: ``(..., n_segments)`` N/mm, likewise for shear,
            ``max(0, -lambda_min)`` of the shear block.
    """

    torque: np.ndarray
    shear_force: np.ndarray
    torsional_stiffness: np.ndarray
    shear_stiffness: np.ndarray
    twist_shear: np.ndarray
    torsion_required: np.ndarray
    shear_required: np.ndarray

    def _headline(self) -> str:
        text = _display.shape_text(np.shape(self.torque)[:-1])
        unstable = int(np.sum((self.torsion_required > 0) | (self.shear_required > 0)))
        return text + f", {unstable} segment pose{'' if unstable == 1 else 's'} needing support"


@dataclass(frozen=True, repr=False, eq=False)
class EquilibriumMatrices(Result):
    """The paper's ``A`` and ``B`` (Eq. 15-16) of every segment (from
    :meth:`Arm.equilibrium_matrices`), batch shape ``...``.

    Attributes:
        A: ``(..., n_segments, 2, 2)`` ``sum_v k_v e_v e_v^T``, N/mm.
        B: ``(..., n_segments, 2)`` ``d (l0 - d)/(2R) sum_v k_v e_v``, N.
    """

    A: np.ndarray
    B: np.ndarray

    def _headline(self) -> str:
        return _display.shape_text(np.shape(self.B)[:-2])


#: Axes of each Pose field past the batch axes.
_POSE_AXES = {
    "tendon_force": 0,
    "energy": 0,
    "potential": 0,
    "position": 1,
    "quaternion": 1,
    "segment_lengths": 1,
    "at_limit": 1,
    "segment_tips": 2,
    "spring_lengths": 2,
    "spring_forces": 2,
}


@dataclass(frozen=True, repr=False, eq=False)
class ControlAction(Result):
    """One step of the controller (from :meth:`StiffnessController.action`).

    Attributes:
        stiffness_rate: ``Kdot``, ``(n_segments, n_springs)`` N/mm/s.
        tendon_rate: mm/s (0 unless the tendon moves).
        error: ``|P - P_des|`` mm of the position fed back (measured, where given).
        bound_active: whether a stiffness bound or rate limit shaped the step.
        stiffness_error: with a ``stiffness_goal``, the largest
            ``|ln(u_j^T K_tip u_j / s_j)|`` over its weighted directions at this stiffness
            (0.01: about 1% off); else None.
    """

    stiffness_rate: np.ndarray
    tendon_rate: float
    error: float
    bound_active: bool
    stiffness_error: Optional[float] = None

    def _headline(self) -> str:
        text = f"error {self.error:.4g} mm"
        if self.stiffness_error is not None:
            text += f", stiffness error {self.stiffness_error:.3g}"
        return text + (", a bound active" if self.bound_active else "")


@dataclass(frozen=True, repr=False, eq=False)
class ControlResult(Result):
    """A closed-loop run (from :func:`simulate`); arrays have one row per step, start included.

    Attributes:
        success: whether ``error < tol`` was reached (``status == "converged"``).
        time: seconds until ``error < tol`` first held, ``nan`` if never.
        status: ``"converged"``, ``"unreachable"`` (known before any step: for one segment no
            stiffness within the bounds holds the tip at the target; for several the target is
            farther from the base than any pose spans; nothing is simulated), ``"stalled"``
            (above ``tol``, the controller
            stopped moving, or its best error did not improve by 0.1% within the last
            ``0.1 t_max``, at least 50 steps), ``"time_limit"`` (still improving at ``t_max``),
            ``"solver_failed"`` (a step's solver failed) or ``"no_pose"`` (a step reached
            stiffness without a pose at the tendon) or ``"stopped"`` (the callback stopped it).
        message: why it did not converge, in words ("" when it did).
        t: ``(steps,)`` s (every step, or every ``2**j``-th past ``max_records``).
        stiffness: ``(steps, n_segments, n_springs)`` N/mm.
        position: ``(steps, 3)`` mm.
        error: ``(steps,)`` ``|P - P_des|`` mm.
        tendon_length: ``(steps,)`` mm.
        bound_active: ``(steps,)`` whether a stiffness or rate bound limited the step taken
            from that state.
        target: ``(3,)`` the target position, mm.
        stiffness_error: with the controller's ``stiffness_goal``, ``(steps,)`` the largest
            ``|ln(u_j^T K_tip u_j / s_j)|`` over its weighted directions (``success`` then
            also needs it below ``stiffness_tol``); NaN for a run that ended before its first
            step (``"unreachable"``, or already there); else None.
    """

    success: bool
    time: float
    status: str
    message: str
    t: np.ndarray
    stiffness: np.ndarray
    position: np.ndarray
    error: np.ndarray
    tendon_length: np.ndarray
    bound_active: np.ndarray
    target: np.ndarray
    stiffness_error: Optional[np.ndarray] = None

    def _headline(self) -> str:
        steps = len(self.t)
        text = f"{self.status}, {steps} step{'' if steps == 1 else 's'} recorded"
        if steps:
            text += f", final error {float(self.error[-1]):.4g} mm"
        if steps and self.stiffness_error is not None:
            text += f", stiffness error {float(self.stiffness_error[-1]):.3g}"
        if self.success:
            text += f" at t = {self.time:.4g} s"
        return text

    def to_dataframe(self):
        """A pandas DataFrame with one row per recorded step: ``t`` (s), ``x, y, z`` (mm),
        ``error`` (mm), ``tendon_length`` (mm), ``bound_active`` and ``stiffness[i,j]``
        (N/mm). Needs pandas."""
        names: Tuple[str, ...] = ("t", "position", "error", "tendon_length", "bound_active")
        if self.stiffness_error is not None:
            names += ("stiffness_error",)
        names += ("stiffness",)
        return _display.dataframe(
            [(name, getattr(self, name)) for name in names], (len(self.t),), "ControlResult"
        )

    @property
    def lyapunov(self) -> np.ndarray:
        """``(steps,)`` the Lyapunov function: ``|xi - xi_des|^2`` (Eq. 22) for one segment,
        ``|P - P_des|^2`` for several, mm^2."""
        if self.stiffness.shape[1] == 1:
            return np.sum((self.position[:, :2] - self.target[:2]) ** 2, axis=1)
        return self.error**2


@dataclass(frozen=True, repr=False, eq=False)
class StiffnessSolution(Result):
    """The result of :func:`solve_stiffness`, in the style of ``scipy.optimize.OptimizeResult``
    (``result.stiffness`` or ``result["stiffness"]``).

    Attributes:
        stiffness: ``(n_segments, n_springs)`` N/mm.
        tendon_length: the tendon length the solution needs, mm (one segment: the chord to
            the target, ``|target|`` for a thin plate).
        residual: the end-effector distance from the target at the solution, mm.
        iterations: the solver's iterations (0 for one segment's single QP).
        success: whether the residual is within ``tol`` and, with a ``tip_stiffness`` goal,
            every weighted stiffness residual within ``stiffness_tol`` (an unreachable target
            raises :class:`UnreachableError` instead, so without a goal a returned solution
            always succeeded; a goal the bounds cannot meet is ``success=False``).
        status: ``"converged"``; with a goal also ``"position_not_met"`` (the tip beyond
            ``tol``) or ``"goal_not_met"`` (a weighted stiffness residual beyond
            ``stiffness_tol``: the bounds may allow no closer stiffness).
        message: what happened, in words.
        tip_stiffness: with a ``tip_stiffness`` goal, the achieved ``K_tip``, ``(3, 3)``
            N/mm (exact model); else None.
        stiffness_residuals: with a goal, ``ln(u_j^T K_tip u_j / s_j)`` along each goal
            direction (0: met; 0.1: 10.5% too stiff); else None.
    """

    stiffness: np.ndarray
    tendon_length: float
    residual: float
    iterations: int
    success: bool
    status: str
    message: str
    tip_stiffness: Optional[np.ndarray] = None
    stiffness_residuals: Optional[np.ndarray] = None

    def __repr__(self) -> str:
        return (
            f"StiffnessSolution(success={self.success}, residual={self.residual:.3g} mm, "
            f"tendon_length={self.tendon_length:.6g} mm, iterations={self.iterations}, "
            f"stiffness shape {self.stiffness.shape})"
        )

    def _repr_html_(self) -> str:
        return _display.html_of(self)


@dataclass(frozen=True, repr=False, eq=False)
class StiffnessRange(Result):
    """The least and greatest tip stiffness along a direction at one tip position (from
    :func:`stiffness_range`).

    Attributes:
        direction: the unit direction ``u``, ``(3,)``.
        least: the least ``u^T K_tip u`` found, N/mm.
        greatest: the greatest found, N/mm.
        factor: ``greatest / least``.
        least_stiffness: the ring that gives ``least``, ``(n_segments, n_springs)`` N/mm.
        greatest_stiffness: the ring that gives ``greatest``.
        least_tip_stiffness: ``K_tip`` there, ``(3, 3)`` N/mm.
        greatest_tip_stiffness: ``K_tip`` at ``greatest_stiffness``.
        tendon_length: the tendon length held, mm.
        residual: the tip's distance from the target at each ring, ``(2,)`` mm (least,
            greatest).
        n_starts: how many starting rings the optimiser finished from.
        message: what the numbers are, in words.
    """

    direction: np.ndarray
    least: float
    greatest: float
    factor: float
    least_stiffness: np.ndarray
    greatest_stiffness: np.ndarray
    least_tip_stiffness: np.ndarray
    greatest_tip_stiffness: np.ndarray
    tendon_length: float
    residual: np.ndarray
    n_starts: int
    message: str

    def __repr__(self) -> str:
        u = ", ".join(f"{v:.3g}" for v in self.direction)
        return (
            f"StiffnessRange(along [{u}]: {self.least:.4g} to {self.greatest:.4g} N/mm, "
            f"factor {self.factor:.4g}, tendon {self.tendon_length:.6g} mm, "
            f"{self.n_starts} starts)"
        )

    def _repr_html_(self) -> str:
        return _display.html_of(self)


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
        arm: the :class:`Arm` it was computed for.
    """

    boundary: np.ndarray
    angles: np.ndarray
    radius: np.ndarray
    # Typed loosely: the results module sits below the arm (an Arm returns results).
    arm: Any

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


@dataclass(frozen=True, repr=False, eq=False)
class Prediction(Result):
    """What the tracker would see (from :meth:`Calibration.predict`), tracker's frame.

    Attributes:
        position: ``(n, 3)`` the tracked point, mm.
        quaternion: ``(n, 4)`` the tracked body's orientation ``[w, x, y, z]``.
        tendon_force: ``(n,)`` N.
        position_stderr: ``(n, 3)`` the standard error of ``position`` from the calibration's
            covariance (mm; ``inf`` where it depends on something the data did not fix).
        orientation_stderr: ``(n, 3)`` the standard error of the body's orientation as a small
            turn about each of the tracker's axes (rad; ``inf`` likewise).
    """

    position: np.ndarray
    quaternion: np.ndarray
    tendon_force: np.ndarray
    position_stderr: np.ndarray
    orientation_stderr: np.ndarray

    def _headline(self) -> str:
        return f"{len(self.tendon_force)} samples"

    @property
    def pose(self) -> np.ndarray:
        """``(n, 4, 4)`` the tracked body's pose in the tracker's frame as rigid transforms
        (mm): its axes ``quaternion`` and its origin, the tracked point ``position``."""
        out = np.zeros((len(self.position), 4, 4))
        out[:, :3, :3] = _rotations.to_matrix(self.quaternion)
        out[:, :3, 3] = self.position
        out[:, 3, 3] = 1.0
        return out

    def to_dataframe(self):
        """A pandas DataFrame with one row per sample: ``x, y, z`` (mm), ``qw, qx, qy, qz``,
        ``tendon_force`` (N), ``x_stderr, y_stderr, z_stderr`` (mm) and ``rx_stderr,
        ry_stderr, rz_stderr`` (rad). Needs pandas."""
        return _display.dataframe(
            _display.field_items(self), (len(self.tendon_force),), "Prediction"
        )


@dataclass(frozen=True, repr=False, eq=False)
class MotiveTake(Result):
    """One rigid body's track from a Motive CSV.

    Attributes:
        frame: ``(n,)`` Motive's frame numbers (int).
        time: ``(n,)`` s.
        position: ``(n, 3)`` mm, the rigid body's pivot in Motive's frame (Y up by default).
        quaternion: ``(n, 4)`` its orientation ``[w, x, y, z]`` (reordered from Motive's
            X, Y, Z, W).
        rigid_body: the rigid body's name.
        length_unit: the file's ``Length Units`` (positions are converted to mm).
        marker_error: ``(n,)`` mm, Motive's Mean Marker Error of the body per frame (its
            markers' mean distance from where the body's definition puts them; NaN where
            the cell is empty), or None where the export has no such column.
        markers: ``{name: (n, 3)}`` mm, the body's labelled markers as seen (Motive's
            ``Marker`` columns named ``rigid_body:...``; NaN where a marker was not seen).
        body_markers: ``{name: (n, 3)}`` mm, where the body's definition puts each marker at
            the solved pose (``Rigid Body Marker`` columns).
        marker_quality: ``{name: (n,)}`` Motive's Marker Quality of each rigid-body marker
            (0 to 1).
    """

    frame: np.ndarray
    time: np.ndarray
    position: np.ndarray
    quaternion: np.ndarray
    rigid_body: str
    length_unit: str
    marker_error: Optional[np.ndarray] = None
    markers: Dict[str, np.ndarray] = field(default_factory=dict)
    body_markers: Dict[str, np.ndarray] = field(default_factory=dict)
    marker_quality: Dict[str, np.ndarray] = field(default_factory=dict)

    def _headline(self) -> str:
        return f"{self.rigid_body!r}, {len(self.frame)} frames, file in {self.length_unit}"

    def to_dataframe(self):
        """A pandas DataFrame with one row per frame: ``frame``, ``time`` (s), ``x, y, z``
        (mm), ``qw, qx, qy, qz`` and ``marker_error`` (mm, where the export has it). Needs
        pandas."""
        names = ("frame", "time", "position", "quaternion", "marker_error")
        return _display.dataframe(
            [(name, getattr(self, name)) for name in names], (len(self.frame),), "MotiveTake"
        )


@dataclass(frozen=True, repr=False, eq=False)
class ClockAlignment(Result):
    """The offset between an encoder log's clock and a take's (from
    :func:`stiffarm.io.align_clock`).

    Attributes:
        offset: s, what to add to the log's times to put them on the take's clock.
        correlation: the multiple correlation (0 to 1) of the tendon length with the tip's
            motion at ``offset``; near 1 where the tip's motion follows the tendon.
        runner_up: the best correlation at an offset at least a quarter of the searched
            range away from ``offset``: near ``correlation`` where the motion repeats and
            the clocks are not told apart (a periodic sweep: narrow ``max_offset`` or add a
            sync event).
        tendon_length: ``(n,)`` mm, the log's tendon length at the take's times (linear
            interpolation; NaN where the log does not cover a frame).
        success: whether the peak is clear: ``correlation`` above 0.5 and the runner-up's
            unexplained variance ``1 - runner_up^2`` at least twice the best's.
        status: ``"aligned"``, ``"ambiguous"`` (the runner-up is as good) or ``"no_match"``
            (no offset correlates).
        message: the status in words.
    """

    offset: float
    correlation: float
    runner_up: float
    tendon_length: np.ndarray
    success: bool
    status: str
    message: str

    def _headline(self) -> str:
        return f"offset {self.offset:.6g} s, {self.status}"
