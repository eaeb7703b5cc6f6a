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

Residuals are divided by their ``sigma`` (whitened). The predictions and their Jacobian come
from one core call per setting (``stiffarm._core.tracker_view``): analytical in the stiffness,
the registration, the marker, its axes and the tendon offset; central differences of the
predictions in the geometry and spring-law columns (no analytical derivative in the geometry
exists yet; step sizes in ``_STEP``), the stepped arms built once per call in the core.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from .. import _core
from .. import _rotations as rot
from .._arm import Arm
from .._core import Model
from .._errors import StiffarmError
from .._law import SpringLaw
from ._measurements import Measurements
from ._priors import PriorRows, rotation_rows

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
#: Parameters whose Jacobian columns are central differences (the core's names).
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
        #: What is known of parameters from outside the data (``calibrate(prior=...)``).
        self.priors: List[PriorRows] = []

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

    # -- priors ----------------------------------------------------------------------------
    def prior_rows(
        self, theta: np.ndarray, jacobian: bool
    ) -> Tuple[np.ndarray, Optional[np.ndarray]]:
        """The priors' whitened residual rows ``(parameter - value) / sd`` at ``theta`` (a
        rotation's the rotation vector of its turn from the prior's, over its sd) and, with
        ``jacobian``, their derivative in ``theta``; a prior on a parameter this problem holds
        (the per-setting search's copy) adds none."""
        values = self.unpack(theta)
        residuals, rows = [], []
        for prior in self.priors:
            if prior.name not in self.free:
                continue
            columns = self.index(prior.name).reshape(-1)
            flat = values[prior.name].reshape(-1)
            if prior.turn is not None:
                reference = self.registration0 if prior.name == "registration" else self.marker0
                r, chain = rotation_rows(prior.turn, prior.turn_sd, flat[:3], reference)
                residuals.append(r)
                block = np.zeros((3, theta.size))
                block[:, columns[:3]] = chain
                rows.append(block)
            at = prior.entries
            residuals.append((flat[at] - prior.target) / prior.sd)
            block = np.zeros((at.size, theta.size))
            block[np.arange(at.size), columns[at]] = 1.0 / prior.sd
            rows.append(block)
        r = np.concatenate(residuals) if residuals else np.zeros(0)
        if not jacobian:
            return r, None
        return r, (np.vstack(rows) if rows else np.zeros((0, theta.size)))

    def with_priors(self, constraint: Optional[Any]) -> Optional[Any]:
        """``constraint(x, jacobian) -> (rows, derivative)`` (extra residual rows outside the
        loss, a profile's penalty, or None) with the priors' rows before its own."""
        if not any(prior.name in self.free for prior in self.priors):
            return constraint

        def joined(x: np.ndarray, jacobian: bool) -> Tuple[np.ndarray, Optional[np.ndarray]]:
            r, d = self.prior_rows(x, jacobian)
            if constraint is None:
                return r, d
            extra, extra_d = constraint(x, jacobian)
            both = None if d is None or extra_d is None else np.vstack([d, extra_d])
            return np.concatenate([r, extra]), both

        return joined

    def drawn_priors(self, theta: np.ndarray, rng: np.random.Generator) -> List[PriorRows]:
        """The priors as a parametric bootstrap simulates them: each value drawn from
        ``N(fitted, sd)`` about the fit at ``theta``, as the data are about its predictions
        (the prior is a measurement too; holding its value fixed would understate the
        spread of what it fixes)."""
        values = self.unpack(theta)
        out = []
        for prior in self.priors:
            flat = values[prior.name].reshape(-1)
            turn = None
            if prior.turn is not None and prior.name == "registration":
                turn = self.registration(values)[0]
            elif prior.turn is not None:
                turn = self.marker_axes(values)
            out.append(prior.drawn(rng, flat[prior.entries], turn))
        return out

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
    def geometry_columns(self, values: Dict[str, np.ndarray]) -> Dict[str, list]:
        """The differenced columns of the free geometry entries, in ``theta``'s order, as the
        core takes them: each one's parameter, entry, step (``_STEP`` times the value's size,
        at least 1) and whether it is central (one-sided where a step down would leave its
        lower bound, a plate thickness of 0)."""
        names, indices, steps, central = [], [], [], []
        for name in GEOMETRY:
            if name not in self.free:
                continue
            block = self.blocks[name]
            value, lower = values[name].reshape(-1), block.lower.reshape(-1)
            for entry in np.flatnonzero(block.free.reshape(-1)):
                step = _STEP[name] * max(1.0, abs(float(value[entry])))
                names.append(name)
                indices.append(int(entry))
                steps.append(step)
                central.append(bool(value[entry] - step >= lower[entry]))
        return dict(
            geometry=names, geometry_index=indices, geometry_step=steps, geometry_central=central
        )

    def predict(
        self,
        values: Dict[str, np.ndarray],
        stiffness: np.ndarray,
        tendon_reading: np.ndarray,
        tip_force: Optional[np.ndarray],
        derivatives: bool,
    ) -> dict:
        """The tracker's view of samples: ``position`` ``(n, 3)``, ``quaternion`` ``(n, 4)``
        and ``tendon_force`` ``(n,)``; with ``derivatives``, their Jacobians
        ``position_jacobian`` ``(n, 3, P)``, ``quaternion_jacobian`` ``(n, 4, P)`` and
        ``tendon_force_jacobian`` ``(n, P)`` in the core's columns (:meth:`core_columns`):
        analytic in the stiffness, registration, marker, its axes and the tendon offset,
        central differences in the free geometry entries, all in one core call."""
        arm = self.arm_for(values)
        registration = values["registration"]
        options: Dict[str, Any] = {}
        if derivatives:
            options.update(self.geometry_columns(values))
            if "spring_law" in self.free:
                options["spring_law"] = values["spring_law"].tolist()
        return _core.tracker_view(
            arm._core,
            np.asarray(stiffness, dtype=float),
            np.asarray(tendon_reading, dtype=float),
            model=self.model,
            registration_reference=self.registration0.tolist(),
            registration=registration.tolist(),
            marker_offset=values["marker_offset"].tolist(),
            marker_reference=self.marker0.tolist(),
            marker_rotation=values["marker_rotation"].tolist(),
            tendon_offset=float(values["tendon_offset"].reshape(-1)[0]),
            tip_force=None if tip_force is None else np.asarray(tip_force, dtype=float),
            gravity=None if self.gravity is None else np.asarray(self.gravity).tolist(),
            derivatives=derivatives,
            **options,
        )

    def core_columns(self, setting: int) -> np.ndarray:
        """Where each column of the core's Jacobian (:meth:`predict`) goes in ``theta``: the
        setting's stiffness, the registration, the marker offset and axes, the tendon offset,
        then the free geometry entries (-1 where held)."""
        parts = [self.index("stiffness")[setting].reshape(-1)]
        for name in ("registration", "marker_offset", "marker_rotation", "tendon_offset"):
            parts.append(self.index(name).reshape(-1))
        slices = self._column_slices()
        for name in GEOMETRY:
            if name in slices:
                parts.append(np.arange(*slices[name]))
        return np.concatenate(parts)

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
        return r, analytic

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
        if kind == "position":
            columns = seen["position_jacobian"]
        else:
            # The orientation residual against the view at theta itself: the turn away from it.
            columns = self.derivatives(kind, seen["quaternion"], seen)[1] * self.sigma[kind]
        return seen, self.place(columns, setting, theta.size).reshape(tendon.size, 3, -1)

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
    ) -> Tuple[np.ndarray, Optional[np.ndarray]]:
        """One kind's whitened residual ``(n, width)`` against ``measured`` and, with
        ``jacobian``, its derivatives ``(n, width, P)`` in the core's columns."""
        sigma = self.sigma[kind]
        if kind == "position":
            residual = (seen["position"] - measured) / sigma
            return residual, (seen["position_jacobian"] / sigma if jacobian else None)
        if kind == "orientation":
            error = rot.multiply(rot.conjugate(measured), seen["quaternion"])
            sign = np.where(error[:, 0] < 0, -1.0, 1.0)[:, None]
            residual = 2.0 * sign * error[:, 1:] / sigma
            if not jacobian:
                return residual, None
            # d(2 s vec(q_meas^* q_pred)) = 2 s [L(q_meas^*)] rows 1-3, times dq_pred.
            chain = 2.0 * sign[:, :, None] * rot.left(rot.conjugate(measured))[:, 1:, :]
            return residual, chain @ seen["quaternion_jacobian"] / sigma
        residual = ((seen["tendon_force"] - measured) / sigma)[:, None]
        if not jacobian:
            return residual, None
        return residual, seen["tendon_force_jacobian"][:, None, :] / sigma

    def place(self, derivatives: np.ndarray, setting: int, size: int) -> np.ndarray:
        """The rows of one kind's Jacobian in ``theta``'s ``size`` columns, from its
        derivatives ``(n, width, P)`` in the core's columns."""
        n, width = derivatives.shape[:2]
        at = self.core_columns(setting)
        keep = at >= 0
        block = np.zeros((n, width, size))
        block[:, :, at[keep]] = derivatives[:, :, keep]
        return block.reshape(n * width, size)
