"""The measurement model of a calibration: what a tracker sees of an arm, as a
function of a flat parameter vector, with its Jacobian.

A sample of setting ``s`` at encoder reading ``l`` with a known tip force ``F`` (tracker's
frame) predicts, with the tip plate at ``(p, q)`` in the base frame (``Arm.jacobian`` at
stiffness ``k_s``, tendon ``l + tendon_offset``, tip force ``R^T F``):

- position ``y = R (p + R(q) m) + t``: the marker ``m`` (top plate's frame, mm) seen in the
  tracker's frame, registration ``(R, t)`` (``R = exp([omega]x) R0``);
- orientation ``q_reg * q * q_m`` (``q_m = exp(omega_m) * q_m0``, the tracked body's axes in
  the top plate's frame); its residual is ``2 vec(q_meas^* (q_reg q q_m))`` with the sign of
  a positive scalar part, of length ``2 sin(angle / 2)``: the chordal rotation distance,
  the angle itself (rad) for small errors;
- tendon force ``T`` (N).

Residuals are divided by their ``sigma`` (whitened). The Jacobian is analytical in the
stiffness, the registration, the marker, its axes and the tendon offset; the geometry and
spring-law columns are central differences of the model (no analytical derivative in the
geometry exists yet; step sizes in ``_STEP``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from .. import _rotations as rot
from .._arm import Arm
from .._core import Model
from .._errors import StiffarmError
from .._law import SpringLaw
from ._measurements import Measurements

#: The parameters a calibration may free, in the parameter vector's order.
PARAMETERS = (
    "stiffness",
    "registration",
    "marker_offset",
    "marker_rotation",
    "tendon_offset",
    "rest_length",
    "spring_radius",
    "plate_thickness",
    "ring_offset",
    "spring_law",
)
#: Parameters whose Jacobian columns are central differences.
GEOMETRY = ("rest_length", "spring_radius", "plate_thickness", "ring_offset", "spring_law")
UNITS = {
    "stiffness": "N/mm",
    "registration": "rad | mm",
    "marker_offset": "mm",
    "marker_rotation": "rad",
    "tendon_offset": "mm",
    "rest_length": "mm",
    "spring_radius": "mm",
    "plate_thickness": "mm",
    "ring_offset": "rad",
    "spring_law": "mm^-(j+1)",
}
KINDS = ("position", "orientation", "force")
_FIELDS = {"position": "position", "orientation": "quaternion", "force": "tendon_force"}


def measured_kinds(data: Measurements) -> List[str]:
    """The kinds a :class:`Measurements` holds, in ``KINDS`` order."""
    return [kind for kind in KINDS if getattr(data, _FIELDS[kind]) is not None]


#: Central-difference steps of the geometry columns (their units).
_STEP = {
    "rest_length": 1e-5,
    "spring_radius": 1e-5,
    "plate_thickness": 1e-5,
    "ring_offset": 1e-7,
    "spring_law": 1e-8,
}
#: A residual for trial parameters where the model has no pose (the trust region rejects it).
PENALTY = 1e6
_HALF = np.vstack([np.zeros(3), 0.5 * np.eye(3)])  # dq = R(q) [0; omega/2] for q <- exp(omega) q


@dataclass
class Block:
    """One named parameter: its full value (every entry), which entries are free, bounds and
    a typical size (the scaling of the fit, its pull towards the start and the rank test)."""

    name: str
    value: np.ndarray
    free: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    scale: np.ndarray
    labels: List[str]


class FitProblem:
    """A calibration's model over ``settings`` (one :class:`Measurements` per stiffness
    setting): ``unpack(theta)`` gives every parameter by name, ``residuals(theta)`` the
    whitened residual vector and ``linearise(theta)`` its Jacobian too."""

    def __init__(
        self,
        arm: Arm,
        settings: Sequence[Measurements],
        blocks: Dict[str, Block],
        free: Sequence[str],
        sigma: Dict[str, float],
        model: Model,
        gravity: Optional[np.ndarray],
        rotations: Tuple[np.ndarray, np.ndarray],
    ) -> None:
        self.arm = arm
        self.settings = list(settings)
        self.blocks = blocks
        self.free = tuple(name for name in PARAMETERS if name in free)
        self.sigma = dict(sigma)
        #: The physical model the fit evaluates (a stiffarm.Model).
        self.model = model
        self.gravity = gravity
        # The reference rotations the registration and the marker axes turn from.
        self.registration0, self.marker0 = rotations
        self._arms: Dict[tuple, Arm] = {}
        #: ``initial`` named a polynomial law: it replaces the arm's even where it is held.
        self.law_given = False
        #: The last error that made a trial's residuals the no-pose penalty (for messages).
        self.last_error: Optional[StiffarmError] = None
        self.kinds = [measured_kinds(data) for data in self.settings]

    def measured(self, setting: int, kind: str) -> np.ndarray:
        """A setting's measured values of a kind; orientations as unit quaternions (a tracker's
        rows are unit to rounding; the validation refused rows that are not orientations)."""
        value = getattr(self.settings[setting], _FIELDS[kind])
        if kind == "orientation":
            return value / np.linalg.norm(value, axis=1, keepdims=True)
        return value

    # -- the parameter vector --------------------------------------------------------------
    def theta(self) -> np.ndarray:
        return np.concatenate(
            [self.blocks[n].value.reshape(-1)[self.blocks[n].free.reshape(-1)] for n in self.free]
        )

    def _column_slices(self) -> Dict[str, Tuple[int, int]]:
        slices, start = {}, 0
        for name in self.free:
            count = int(self.blocks[name].free.sum())
            slices[name] = (start, start + count)
            start += count
        return slices

    def index(self, name: str) -> np.ndarray:
        """The position in ``theta`` of every entry of ``name`` (-1 where held or not free)."""
        block = self.blocks[name]
        out = np.full(block.value.size, -1)
        if name in self.free:
            begin = self._column_slices()[name][0]
            out[block.free.reshape(-1)] = begin + np.arange(int(block.free.sum()))
        return out.reshape(block.value.shape)

    def vector(self, attribute: str) -> np.ndarray:
        """``lower``, ``upper`` or ``scale`` of every entry of ``theta``."""
        return np.concatenate(
            [
                getattr(self.blocks[n], attribute).reshape(-1)[self.blocks[n].free.reshape(-1)]
                for n in self.free
            ]
        )

    def labels(self) -> List[str]:
        return [
            label
            for n in self.free
            for label, keep in zip(self.blocks[n].labels, self.blocks[n].free.reshape(-1))
            if keep
        ]

    def unpack(self, theta: np.ndarray) -> Dict[str, np.ndarray]:
        values = {name: block.value.copy() for name, block in self.blocks.items()}
        for name, (begin, end) in self._column_slices().items():
            flat = values[name].reshape(-1)
            flat[self.blocks[name].free.reshape(-1)] = theta[begin:end]
        return values

    def set(self, theta: np.ndarray) -> None:
        """Adopt ``theta`` and turn the reference rotations to it (so the rotation
        parameters are 0 there: the covariance is then that of a small turn of the fit)."""
        values = self.unpack(theta)
        registration = values["registration"]
        self.registration0 = rot.multiply(
            rot.from_rotation_vector(registration[:3]), self.registration0
        )
        self.marker0 = rot.multiply(
            rot.from_rotation_vector(values["marker_rotation"]), self.marker0
        )
        registration[:3] = 0.0
        values["marker_rotation"][:] = 0.0
        for name, block in self.blocks.items():
            block.value = values[name]

    # -- rotations -------------------------------------------------------------------------
    def registration(self, values: Dict[str, np.ndarray]) -> Tuple[np.ndarray, np.ndarray]:
        """``(q_reg, t)``: the base frame's orientation and origin in the tracker's frame."""
        omega = values["registration"][:3]
        q = rot.multiply(rot.from_rotation_vector(omega), self.registration0)
        return q, values["registration"][3:]

    def marker_axes(self, values: Dict[str, np.ndarray]) -> np.ndarray:
        omega = values["marker_rotation"]
        return rot.multiply(rot.from_rotation_vector(omega), self.marker0)

    # -- the arm ---------------------------------------------------------------------------
    def arm_for(self, values: Dict[str, np.ndarray]) -> Arm:
        key = tuple(values[name].tobytes() for name in GEOMETRY)
        if key not in self._arms:
            if len(self._arms) > 64:
                self._arms.clear()
            self._arms[key] = self._build(values)
        return self._arms[key]

    def _build(self, values: Dict[str, np.ndarray]) -> Arm:
        arm = self.arm
        laws = arm.spring_law
        if "spring_law" in self.free or self.law_given:
            laws = (SpringLaw.polynomial(values["spring_law"]),)
        offsets = values["ring_offset"]
        turned = np.any(offsets) or not arm._default_ring()
        return Arm(
            arm.n_segments,
            arm.n_springs,
            rest_length=values["rest_length"],
            spring_radius=values["spring_radius"],
            plate_radius=arm.plate_radius,
            spring_angles=arm.spring_angles + offsets[:, None] if turned else None,
            plate_thickness=values["plate_thickness"],
            spring_law=None if laws is None else (laws[0] if len(set(laws)) == 1 else laws),
            plate_mass=arm.plate_mass,
        )

    # -- predictions -----------------------------------------------------------------------
    def predict(
        self,
        values: Dict[str, np.ndarray],
        stiffness: np.ndarray,
        tendon_reading: np.ndarray,
        tip_force: Optional[np.ndarray],
        derivatives: bool,
    ) -> dict:
        """The tracker's view of samples: ``position`` ``(n, 3)``, ``quaternion`` ``(n, 4)``
        and ``tendon_force`` ``(n,)``; with ``derivatives``, their analytical derivatives by
        the stiffness (``..._k``, last axes ``(n_segments, n_springs)`` flattened), the tendon
        offset (``..._l``), the registration's rotation and translation, the marker and its
        axes."""
        arm = self.arm_for(values)
        q_reg, t = self.registration(values)
        rotation = rot.to_matrix(q_reg)
        q_m = self.marker_axes(values)
        marker = values["marker_offset"]
        tendon = tendon_reading + values["tendon_offset"]
        base_force = None if tip_force is None else tip_force @ rotation
        loaded = base_force is not None or self.gravity is not None
        options: Dict[str, Any] = dict(model=self.model)
        if loaded:
            options.update(tip_force=base_force, gravity=self.gravity)
        tip: Any = (arm.jacobian if derivatives else arm.forward)(stiffness, tendon, **options)
        p, q = np.atleast_2d(tip.position), np.atleast_2d(tip.quaternion)
        plate = rot.to_matrix(q)
        point = p + plate @ marker
        body = rot.multiply(q, q_m)
        out = {
            "position": point @ rotation.T + t,
            "quaternion": rot.multiply(q_reg, body),
            "tendon_force": np.atleast_1d(tip.tendon_force),
        }
        if not derivatives:
            return out
        n = p.shape[0]
        by_q = rot.rotate_by_quaternion(q, marker)  # d(R(q) m)/dq
        point_k = tip.position_by_stiffness.reshape(n, 3, -1) + by_q @ (
            tip.quaternion_by_stiffness.reshape(n, 4, -1)
        )
        point_l = tip.position_by_tendon_length.reshape(n, 3) + np.einsum(
            "nij,nj->ni", by_q, tip.quaternion_by_tendon_length.reshape(n, 4)
        )
        quat_map = rot.left(q_reg) @ rot.right(q_m)  # dq_pred = L(q_reg) R(q_m) dq
        jl = rot.left_jacobian(values["registration"][:3])
        seen = point @ rotation.T
        position_omega = -rot.skew(seen) @ jl
        quaternion_omega = rot.right(body) @ rot.right(q_reg) @ _HALF @ jl
        force_omega = np.zeros((n, 3))
        if base_force is not None and tip_force is not None:
            # F_base = R^T F moves with the registration: dF_base/domega = R^T [F]x J_l.
            turn = rotation.T @ rot.skew(tip_force) @ jl
            point_f = tip.position_by_tip_force.reshape(n, 3, 3) + by_q @ (
                tip.quaternion_by_tip_force.reshape(n, 4, 3)
            )
            position_omega = position_omega + rotation @ point_f @ turn
            quaternion_omega = quaternion_omega + quat_map @ (
                tip.quaternion_by_tip_force.reshape(n, 4, 3) @ turn
            )
            force_omega = np.einsum("ni,nij->nj", tip.tendon_force_by_tip_force.reshape(n, 3), turn)
        out.update(
            position_k=rotation @ point_k,
            position_l=point_l @ rotation.T,
            position_omega=position_omega,
            position_marker=rotation @ plate,
            quaternion_k=quat_map @ tip.quaternion_by_stiffness.reshape(n, 4, -1),
            quaternion_l=tip.quaternion_by_tendon_length.reshape(n, 4) @ quat_map.T,
            quaternion_omega=quaternion_omega,
            quaternion_marker_rotation=rot.left(rot.multiply(q_reg, q))
            @ rot.right(q_m)
            @ _HALF
            @ rot.left_jacobian(values["marker_rotation"]),
            force_k=np.asarray(tip.tendon_force_by_stiffness).reshape(n, -1),
            force_l=np.atleast_1d(tip.tendon_force_by_tendon_length),
            force_omega=force_omega,
        )
        return out

    # -- residuals -------------------------------------------------------------------------
    def rows(self) -> List[Tuple[int, str, slice]]:
        """``(setting, kind, rows)`` of the residual vector, in order."""
        out, start = [], 0
        for s, data in enumerate(self.settings):
            for kind in self.kinds[s]:
                count = len(data) * (1 if kind == "force" else 3)
                out.append((s, kind, slice(start, start + count)))
                start += count
        return out

    def size(self) -> int:
        return self.rows()[-1][2].stop

    def residuals(self, theta: np.ndarray) -> np.ndarray:
        """The whitened residuals (model minus measured, over ``sigma``); ``PENALTY`` where the
        model has no pose for these parameters."""
        try:
            return self._analytic(theta, False)[0]
        except StiffarmError as error:
            self.last_error = error
            return np.full(self.size(), PENALTY)

    def linearise(self, theta: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """The whitened residuals and their Jacobian in ``theta`` (zero where the residuals are
        the no-pose penalty)."""
        try:
            r, analytic = self._analytic(theta, True)
        except StiffarmError as error:
            self.last_error = error
            return np.full(self.size(), PENALTY), np.zeros((self.size(), theta.size))
        assert analytic is not None
        self._difference_geometry(theta, lambda t: self._analytic(t, False)[0], r, analytic)
        return r, analytic

    def _difference_geometry(
        self,
        theta: np.ndarray,
        evaluate: Any,
        at_theta: np.ndarray,
        out: np.ndarray,
    ) -> None:
        """Central differences of ``evaluate(theta)`` in every geometry column, into
        ``out[..., column]``: one-sided at a lower bound (a plate thickness of 0), and 0 where
        a step leaves the model without a pose."""
        slices = self._column_slices()
        lower = self.vector("lower")
        for name in GEOMETRY:
            if name not in slices:
                continue
            for column in range(*slices[name]):
                step = _STEP[name] * max(1.0, abs(theta[column]))
                plus, minus = theta.copy(), theta.copy()
                plus[column] += step
                minus[column] -= step
                central = minus[column] >= lower[column]
                if not central:
                    minus[column] = theta[column]
                try:
                    high = evaluate(plus)
                    low = evaluate(minus) if central else at_theta
                except StiffarmError:
                    out[..., column] = 0.0
                    continue
                out[..., column] = (high - low) / (plus[column] - minus[column])

    def position_gradient(
        self,
        theta: np.ndarray,
        setting: int,
        tendon: np.ndarray,
        tip_force: Optional[np.ndarray],
    ) -> Tuple[dict, np.ndarray]:
        """The tracker's view of samples and ``dy/dtheta`` ``(n, 3, len(theta))`` of their
        positions: analytical columns as in the fit, central differences for the geometry."""
        return self.view_gradient("position", theta, setting, tendon, tip_force)

    def view_gradient(
        self,
        kind: str,
        theta: np.ndarray,
        setting: int,
        tendon: np.ndarray,
        tip_force: Optional[np.ndarray],
    ) -> Tuple[dict, np.ndarray]:
        """The tracker's view of samples and the derivative ``(n, 3, len(theta))`` of one
        ``kind`` of it: ``"position"`` mm, or ``"orientation"``, the small turn of the tracked
        body in its own axes, rad (the fit's orientation residual against the view at
        ``theta`` itself). Analytical columns as in the fit, central differences for the
        geometry."""
        values = self.unpack(theta)
        seen = self.predict(values, values["stiffness"][setting], tendon, tip_force, True)
        sigma = self.sigma[kind]
        # The orientation residual against the view at theta is the turn away from it.
        at = np.zeros((tendon.size, 3)) if kind == "position" else seen["quaternion"]
        parts = self.derivatives(kind, at, seen)[1]
        gradient = self.place(parts, setting, theta.size).reshape(tendon.size, 3, -1) * sigma

        def view(t: np.ndarray) -> np.ndarray:
            v = self.unpack(t)
            moved = self.predict(v, v["stiffness"][setting], tendon, tip_force, False)
            return self.derivatives(kind, at, moved, False)[0] * sigma

        here = seen["position"] if kind == "position" else np.zeros((tendon.size, 3))
        self._difference_geometry(theta, view, here, gradient)
        return seen, gradient

    def _analytic(
        self, theta: np.ndarray, jacobian: bool
    ) -> Tuple[np.ndarray, Optional[np.ndarray]]:
        values = self.unpack(theta)
        parts: List[np.ndarray] = []
        columns: List[np.ndarray] = []
        for s, data in enumerate(self.settings):
            seen = self.predict(
                values, values["stiffness"][s], data.tendon_length, data.tip_force, jacobian
            )
            for kind in self.kinds[s]:
                measured = self.measured(s, kind)
                residual, derivatives = self.derivatives(kind, measured, seen, jacobian)
                parts.append(residual.reshape(-1))
                if jacobian:
                    columns.append(self.place(derivatives, s, theta.size))
        r = np.concatenate(parts)
        return r, (np.concatenate(columns) if jacobian else None)

    def derivatives(
        self, kind: str, measured: np.ndarray, seen: dict, jacobian: bool = True
    ) -> Tuple[np.ndarray, Dict[str, np.ndarray]]:
        """One kind's whitened residual ``(n, width)`` against ``measured`` and its
        derivatives ``(n, width, m)`` by each analytically differentiated parameter."""
        n, sigma = measured.shape[0], self.sigma[kind]
        if kind == "position":
            residual = (seen["position"] - measured) / sigma
            if not jacobian:
                return residual, {}
            translation = np.broadcast_to(np.eye(3), (n, 3, 3))
            return residual, {
                "stiffness": seen["position_k"] / sigma,
                "tendon_offset": seen["position_l"][:, :, None] / sigma,
                "registration": np.concatenate([seen["position_omega"], translation], 2) / sigma,
                "marker_offset": seen["position_marker"] / sigma,
            }
        if kind == "orientation":
            error = rot.multiply(rot.conjugate(measured), seen["quaternion"])
            sign = np.where(error[:, 0] < 0, -1.0, 1.0)[:, None]
            residual = 2.0 * sign * error[:, 1:] / sigma
            if not jacobian:
                return residual, {}
            # d(2 s vec(q_meas^* q_pred)) = 2 s [L(q_meas^*)] rows 1-3, times dq_pred.
            chain = 2.0 * sign[:, :, None] * rot.left(rot.conjugate(measured))[:, 1:, :]
            chain = chain / sigma
            return residual, {
                "stiffness": chain @ seen["quaternion_k"],
                "tendon_offset": (chain @ seen["quaternion_l"][:, :, None]),
                "registration": np.concatenate(
                    [chain @ seen["quaternion_omega"], np.zeros((n, 3, 3))], 2
                ),
                "marker_rotation": chain @ seen["quaternion_marker_rotation"],
            }
        residual = ((seen["tendon_force"] - measured) / sigma)[:, None]
        if not jacobian:
            return residual, {}
        return residual, {
            "stiffness": seen["force_k"][:, None, :] / sigma,
            "tendon_offset": seen["force_l"][:, None, None] / sigma,
            "registration": np.concatenate([seen["force_omega"], np.zeros((n, 3))], 1)[:, None, :]
            / sigma,
        }

    def place(self, derivatives: Dict[str, np.ndarray], setting: int, size: int) -> np.ndarray:
        """The rows of one kind's Jacobian: each parameter's derivative in its columns."""
        first = next(iter(derivatives.values()))
        n, width = first.shape[:2]
        block = np.zeros((n, width, size))
        for name, derivative in derivatives.items():
            if name not in self.free:
                continue
            at = self.index(name)
            at = (at[setting] if name == "stiffness" else at).reshape(-1)
            keep = at >= 0
            block[:, :, at[keep]] += derivative[:, :, keep]
        return block.reshape(n * width, size)
