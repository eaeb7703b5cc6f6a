"""The `Arm` class and its `Pose` result."""

from __future__ import annotations

import operator
from typing import TYPE_CHECKING, Dict, Literal, Optional, Sequence, Tuple, Union

import numpy as np
from numpy.typing import ArrayLike

from . import _core
from ._arrays import as_count, as_float_array, as_option
from ._core import Model
from ._errors import invalid
from ._results import EquilibriumMatrices, Hessian, Jacobian, Pose, Stability

if TYPE_CHECKING:
    from ._law import SpringLaw

#: The library's one default model, the exact one: every quantity, spring law and load is
#: built in it, so a first call on an arm with nonlinear springs or under a load works; the
#: paper's closed form (``Model.paper()``) is a choice, made where it is wanted.
DEFAULT_MODEL = _core.Model.exact()


def _scalars(fields: dict, *names: str, given: Optional[dict] = None) -> dict:
    """Zero-dimensional outputs (a call without batch axes) as NumPy scalars, except those
    written into a caller's ``out=`` array (returned as that array)."""
    for name in names:
        if given and name in given:
            continue
        if fields[name] is not None and fields[name].ndim == 0:
            fields[name] = fields[name][()]
    return fields


def _out(out: Optional[dict]) -> Optional[dict]:
    """``out=``: a dict of field name -> float64 array (the core checks names and shapes)."""
    if out is None:
        return None
    if not isinstance(out, dict):
        raise invalid("out", f"expected a dict of field name -> NumPy array, got {out!r}")
    return out


def _outputs(outputs: Optional[Sequence[str]], allowed: Sequence[str]) -> Optional[list]:
    """``outputs=``: a name or a sequence of names among ``allowed`` (the core checks them)."""
    if outputs is None:
        return None
    names = [outputs] if isinstance(outputs, str) else list(outputs)
    if not names or not all(isinstance(name, str) for name in names):
        raise invalid(
            "outputs", f"expected field names among {', '.join(allowed)}, got {outputs!r}"
        )
    return names


def _loads(
    tip_force: Optional[ArrayLike], gravity: Optional[ArrayLike]
) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    """``(tip_force, gravity)`` for the core, ``None`` when neither is given."""
    if tip_force is None and gravity is None:
        return None
    zero = np.zeros(3)
    return (
        zero if tip_force is None else as_float_array("tip_force", tip_force),
        zero if gravity is None else as_float_array("gravity", gravity),
    )


def _per_segment(name: str, value: ArrayLike) -> list:
    """A scalar or one value per segment, as a list (the core checks the count)."""
    array = as_float_array(name, value)
    if array.ndim > 1:
        raise invalid(name, f"expected a scalar or one value per segment, got shape {array.shape}")
    return array.reshape(-1).tolist()


def _spring_angles(value: Optional[ArrayLike], n_segments: int, n_springs: int) -> Optional[list]:
    if value is None:
        return None
    array = as_float_array("spring_angles", value)
    if array.shape not in ((n_springs,), (n_segments, n_springs)):
        raise invalid(
            "spring_angles",
            f"expected radians of shape ({n_springs},) (one ring for every segment) "
            f"or ({n_segments}, {n_springs}) (one row per segment), got shape "
            f"{array.shape}",
        )
    return array.reshape(-1).tolist()


class Arm:
    """A segmented tunable-stiffness continuum manipulator (paper Sec. II).

    ``n_segments`` segments are stacked from the base (index 0) to the tip; each is two rigid
    plates joined by ``n_springs`` springs on a circle of radius ``spring_radius``. A central
    tendon sets the total length.

    Args:
        n_segments: number of segments, ``>= 1``.
        n_springs: springs per segment ring ``N_v``, ``>= 3``. Spring ``v`` (1-based, array
            index ``j = v - 1``) sits at angle ``2*pi*j/n_springs`` by default: spring 1 on
            +x. (The paper prints ``theta_v = 2*pi*v/N_v``, the same ring turned by one spring;
            its descriptions of Fig. 3 and Table I fit spring 1 on +x. To use the printed
            formula pass ``spring_angles=2*np.pi*np.arange(1, n_springs + 1)/n_springs``.)
        rest_length: natural spring length ``l0`` = relaxed segment length, mm, ``> 0``;
            a scalar or one value per segment.
        spring_radius: radius ``R`` of the spring circle, mm, ``> 0``; scalar or per segment.
        plate_radius: outer plate radius ``R_o`` of the collision limit (Eq. 3), mm,
            ``>= spring_radius``; scalar or per segment. Defaults to ``spring_radius``.
        spring_angles: explicit spring angles, radians, measured from +x about the segment
            axis: ``(n_springs,)`` for every ring or ``(n_segments, n_springs)`` one row per
            segment. Any placement (uneven spacing, a ring with a spring removed): finite,
            distinct modulo ``2*pi``, and not (nearly) all on one line through the centre.
        ring_offset: a rotation of each segment's ring about its axis, radians (segments
            mounted turned against each other); scalar or per segment. Added to the angles.
        plate_thickness: thickness of each segment's top plate, mm, ``>= 0``; scalar or per
            segment. A rigid offset along the plate's normal between where a segment's
            springs end and where the next segment's begin; the last segment's is the offset
            from its springs to the end effector on the tip plate's outer face. Poses
            (``position``, ``segment_tips``, ``frames``) are at the plates' outer faces; the
            base frame is the base plate's top face, so its thickness never enters.
            ``tendon_length`` measures the spring gaps only, ``sum_i d_i`` (Eq. 6), in every
            function: a tendon measured anchor to anchor through the plates is longer by the
            thickness of the plates it passes.
        spring_law: the springs' force law (:class:`SpringLaw`), one for every segment or a
            sequence of one per segment; ``None`` (default) is the paper's linear springs. A
            nonlinear law needs exact lengths (the default model) in :meth:`forward`,
            :meth:`frames`, :meth:`jacobian`, :meth:`hessian`, :meth:`tip_stiffness`,
            :meth:`tip_compliance` and :meth:`tip_stiffness_jacobian`; the other quantities
            (control matrices, stability, controller, inverse problems) are built for linear
            springs only so far and refuse it.
        plate_mass: the mass of each segment's top plate, kg, ``>= 0``; scalar or per segment
            (default 0). It loads the arm only where :meth:`forward` is given ``gravity``,
            acting at the plate's centre (half its thickness below its outer face).

    The defaults are the paper's hardware segment (``l0 = 31``, ``R = 25`` mm); its plates have
    ``R_o = 63`` mm (pass ``plate_radius=63.0``).

    Examples:
        >>> arm = Arm(n_segments=1, rest_length=31.0, spring_radius=25.0, plate_radius=63.0)
        >>> pose = arm.forward([1.93, 0.83, 0.62, 0.50, 0.60, 0.60], tendon_length=20.0)
        >>> bool(pose.position[0] < 0)  # bends towards the soft springs at -x
        True
    """

    __slots__ = (
        "_core",
        "_n_segments",
        "_n_springs",
        "_rest_length",
        "_spring_radius",
        "_plate_radius",
        "_spring_angles",
        "_plate_thickness",
        "_spring_law",
        "_plate_mass",
    )

    def __init__(
        self,
        n_segments: int = 1,
        n_springs: int = 6,
        rest_length: ArrayLike = 31.0,
        spring_radius: ArrayLike = 25.0,
        plate_radius: Optional[ArrayLike] = None,
        spring_angles: Optional[ArrayLike] = None,
        ring_offset: ArrayLike = 0.0,
        plate_thickness: ArrayLike = 0.0,
        spring_law: Union[None, SpringLaw, Sequence[SpringLaw]] = None,
        plate_mass: ArrayLike = 0.0,
    ) -> None:
        from ._law import SpringLaw

        # Beyond a million segments or springs a ring's arrays alone outgrow memory.
        n_segments = as_count("n_segments", n_segments, 1, _core.MAX_SEGMENTS)
        n_springs = as_count("n_springs", n_springs, 3, _core.MAX_SPRINGS)
        laws: Optional[Tuple[SpringLaw, ...]] = None
        if spring_law is not None:
            if isinstance(spring_law, SpringLaw):
                laws = (spring_law,)
            elif isinstance(spring_law, (list, tuple)):
                laws = tuple(spring_law)
            else:
                raise invalid(
                    "spring_law",
                    f"expected a SpringLaw or a sequence of them, got {type(spring_law).__name__}",
                )
            for law in laws:
                if not isinstance(law, SpringLaw):
                    raise invalid(
                        "spring_law",
                        f"expected a SpringLaw or a sequence of them, got {type(law).__name__}",
                    )
        self._core = _core.ArmCore(
            n_segments=n_segments,
            n_springs=n_springs,
            rest_length=_per_segment("rest_length", rest_length),
            spring_radius=_per_segment("spring_radius", spring_radius),
            plate_radius=(
                None if plate_radius is None else _per_segment("plate_radius", plate_radius)
            ),
            plate_thickness=_per_segment("plate_thickness", plate_thickness),
            spring_angles=_spring_angles(spring_angles, n_segments, n_springs),
            ring_offset=_per_segment("ring_offset", ring_offset),
            spring_laws=None if laws is None else [law._core for law in laws],
            plate_mass=_per_segment("plate_mass", plate_mass),
        )
        if laws is not None and len(laws) == 1:
            laws = laws * n_segments
        if laws is not None and all(law.kind == "linear" for law in laws):
            laws = None
        self._spring_law = laws
        self._n_segments = n_segments
        self._n_springs = n_springs
        built = self._core.geometry()
        self._rest_length = np.array(built["rest_length"])
        self._spring_radius = np.array(built["spring_radius"])
        self._plate_radius = np.array(built["plate_radius"])
        self._spring_angles = np.array(built["spring_angles"]).reshape(n_segments, n_springs)
        self._plate_thickness = np.array(built["plate_thickness"])
        self._plate_mass = np.array(built["plate_mass"])
        for array in (
            self._rest_length,
            self._spring_radius,
            self._plate_radius,
            self._spring_angles,
            self._plate_thickness,
            self._plate_mass,
        ):
            array.flags.writeable = False

    # -- geometry -------------------------------------------------------------------------
    @property
    def n_segments(self) -> int:
        """Number of segments."""
        return self._n_segments

    @property
    def n_springs(self) -> int:
        """Springs per segment ring ``N_v``."""
        return self._n_springs

    @property
    def rest_length(self) -> np.ndarray:
        """``(n_segments,)`` natural spring length ``l0`` per segment, mm (read-only)."""
        return self._rest_length

    @property
    def spring_radius(self) -> np.ndarray:
        """``(n_segments,)`` spring-circle radius ``R`` per segment, mm (read-only)."""
        return self._spring_radius

    @property
    def plate_radius(self) -> np.ndarray:
        """``(n_segments,)`` outer plate radius ``R_o`` per segment, mm (read-only)."""
        return self._plate_radius

    @property
    def spring_angles(self) -> np.ndarray:
        """``(n_segments, n_springs)`` every ring's spring angles, radians, ring offsets
        included (read-only). By default row ``i`` is ``2*pi*j/N_v``, ``j = 0..N_v-1``: spring
        1 (index 0) on +x."""
        return self._spring_angles

    @property
    def plate_thickness(self) -> np.ndarray:
        """``(n_segments,)`` thickness of each segment's top plate, mm (read-only)."""
        return self._plate_thickness

    @property
    def plate_mass(self) -> np.ndarray:
        """``(n_segments,)`` mass of each segment's top plate, kg (read-only)."""
        return self._plate_mass

    def _default_ring(self) -> bool:
        default = 2.0 * np.pi * np.arange(self._n_springs) / self._n_springs
        return bool(
            np.array_equal(self._spring_angles, np.broadcast_to(default, self._spring_angles.shape))
        )

    def __repr__(self) -> str:
        def show(a: np.ndarray) -> str:
            return repr(float(a.flat[0])) if np.all(a == a.flat[0]) else repr(a.tolist())

        extra = ""
        if not self._default_ring():
            rows = self._spring_angles
            extra += f", spring_angles={show(rows[0]) if np.all(rows == rows[0]) else show(rows)}"
        if np.any(self._plate_thickness != 0):
            extra += f", plate_thickness={show(self._plate_thickness)}"
        if np.any(self._plate_mass != 0):
            extra += f", plate_mass={show(self._plate_mass)}"
        if self._spring_law is not None:
            laws = self._spring_law
            extra += (
                f", spring_law={laws[0]!r}"
                if len(set(laws)) == 1
                else f", spring_law={list(laws)!r}"
            )
        return (
            f"Arm(n_segments={self._n_segments}, n_springs={self._n_springs}, "
            f"rest_length={show(self._rest_length)}, "
            f"spring_radius={show(self._spring_radius)}, "
            f"plate_radius={show(self._plate_radius)}{extra})"
        )

    def _key(self) -> tuple:
        return (
            self._n_segments,
            self._n_springs,
            self._rest_length.tobytes(),
            self._spring_radius.tobytes(),
            self._plate_radius.tobytes(),
            self._spring_angles.tobytes(),
            self._plate_thickness.tobytes(),
            self._spring_law,
            self._plate_mass.tobytes(),
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Arm):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def __reduce__(self):
        return (
            Arm,
            (
                self._n_segments,
                self._n_springs,
                self._rest_length.tolist(),
                self._spring_radius.tolist(),
                self._plate_radius.tolist(),
                self._spring_angles.tolist(),
                0.0,
                self._plate_thickness.tolist(),
                None if self._spring_law is None else list(self._spring_law),
                self._plate_mass.tolist(),
            ),
        )

    @property
    def spring_law(self) -> Optional[Tuple[SpringLaw, ...]]:
        """Each segment's :class:`SpringLaw`, or ``None`` for the paper's linear springs."""
        return self._spring_law

    # -- kinematics -----------------------------------------------------------------------
    def forward(
        self,
        stiffness: ArrayLike,
        tendon_length: ArrayLike,
        *,
        model: Model = DEFAULT_MODEL,
        tip_force: Optional[ArrayLike] = None,
        gravity: Optional[ArrayLike] = None,
        outputs: Optional[Sequence[str]] = None,
        out: Optional[Dict[str, np.ndarray]] = None,
    ) -> Pose:
        """Forward kinematics (Problem 2.1): the equilibrium pose for given spring stiffnesses.

        Args:
            stiffness: ``(..., n_segments, n_springs)`` spring stiffness, N/mm, finite and
                ``> 0``. A one-segment arm also takes ``(..., n_springs)``; there an array whose
                second-to-last axis has length 1 is read as ``(..., 1, n_springs)``.
            tendon_length: ``(...)`` tendon length ``l_t``, mm, ``> 0``. At or above the relaxed
                length ``sum(rest_length)`` the tendon is slack and the arm rests straight.
            model: the physical model (a :class:`Model`, keyword-only). The default,
                ``Model.exact()``, is the true minimum of the arm's energy under the tendon
                with the plates as its bound; ``Model.paper()`` is the paper's closed form
                (Eq. 14-18, the radial projection onto the plate limit of Sec. III-A). See
                :class:`Model` for the options and what each quantity needs. Either way
                ``tendon_length`` is the sum of the segment lengths (spring gaps).
            tip_force: ``(..., 3)`` a force on the end effector, N, in the base frame; ``None``
                (default) is none.
            gravity: ``(..., 3)`` the gravitational acceleration, m/s^2, in the base frame
                (an upright arm: ``[0, 0, -9.81]``; mounted horizontally along +x:
                ``[-9.81, 0, 0]``), acting on every ``plate_mass``; ``None`` is none.
            outputs: the :class:`Pose` fields to compute (a name or a sequence of names);
                the others are ``None`` and are never allocated or written to memory, which
                is most of a large batch's cost. ``None`` (default): all of them.
                The fields computed are bit for bit those of a call without ``outputs``.
            out: arrays to write real fields into instead of new memory, by field name (e.g.
                ``{"position": buffer}``), so that a loop reuses its memory: each float64,
                C-contiguous, writeable, not an input, shaped exactly as the field
                (``(..., 3)`` for ``position``). The returned field is that array; a field in
                ``out`` is computed whatever ``outputs`` says. ``at_limit`` (flags) cannot be
                given. Arrays that share memory with each other or with an input are refused.
                On an error the arrays may hold part of the batch. Do not read or write them
                from other threads during the call (the workers write them without the GIL).

        With a load (``tip_force`` or ``gravity`` given) the pose is a minimum of the total
        potential (spring energy less the loads' work) under the paper's no-torsion and
        no-shear constraints, the plate limit and the tendon, over every segment at once: the
        one the arm reaches when the loads grow quasi-statically from the unloaded pose
        (Newton's method by continuation in the load, following the branch until it folds,
        where the arm buckles or snaps through to another; close to a fold it can reach the
        neighbouring branch a little early). A heavily loaded arm can have several stable
        poses; this is the loaded path's, not necessarily the lowest. The
        tendon stays one-sided: a load may slacken it (``tendon_force`` 0, ``sum d < l_t``);
        a segment it presses shut has ``d = 0``. Loads need exact lengths (the default model).

        The leading axes of ``stiffness``, ``tendon_length`` and the loads broadcast together
        (NumPy rules) into the batch shape ``...`` of every field of the returned :class:`Pose`.

        Raises:
            ValueError: bad values (NaN/inf, non-positive stiffness or tendon length, a tendon
                so short that Eq. 18 needs a non-positive segment length in the paper's
                lengths; the message names the shortest admissible tendon), wrong trailing
                shapes, or non-broadcasting batch shapes. The message names the argument, the
                first offending batch index and the allowed range.
            InvalidOptionError: ``model`` is not a :class:`Model`, or the quantity is not
                built in it for this arm's springs and loads (a load in the paper's model).
        """
        fields = self._evaluate(
            "forward",
            stiffness,
            tendon_length,
            model,
            _loads(tip_force, gravity),
            outputs=_outputs(outputs, Pose.field_names()),
            out=_out(out),
        )
        return Pose._from_fields(_scalars(fields, "tendon_force", "energy", "potential", given=out))

    def frames(
        self,
        stiffness: ArrayLike,
        tendon_length: ArrayLike,
        *,
        model: Model = DEFAULT_MODEL,
        tip_force: Optional[ArrayLike] = None,
        gravity: Optional[ArrayLike] = None,
    ) -> np.ndarray:
        """Homogeneous transforms of every plate in the base frame.

        Arguments as in :meth:`forward`. Returns ``(..., n_segments + 1, 4, 4)``: index 0 is the
        base plate (identity), index ``i`` the top plate of segment ``i`` (1-based), i.e. the
        product ``T_1 @ ... @ T_i`` of the segment transforms of Eq. 5 taken base first.
        Translations in mm.
        """
        return self._evaluate(
            "frames", stiffness, tendon_length, model, _loads(tip_force, gravity)
        )["frames"]

    def _evaluate(
        self,
        quantity: str,
        stiffness: ArrayLike,
        tendon_length: ArrayLike,
        model: Model,
        loads: Optional[Tuple[np.ndarray, np.ndarray]] = None,
        hold: str = "length",
        outputs: Optional[list] = None,
        out: Optional[dict] = None,
    ) -> dict:
        """The core's outputs of ``quantity`` by name (the core validates everything, the
        model and what is built in it included; ``hold``'s type is checked here, so a
        non-string is named, not a bare TypeError)."""
        as_option("hold", hold)
        tip_force, gravity = (None, None) if loads is None else loads
        return self._core.evaluate(
            quantity,
            as_float_array("stiffness", stiffness),
            as_float_array("tendon_length", tendon_length),
            model=model,
            tip_force=tip_force,
            gravity=gravity,
            hold=hold,
            outputs=outputs,
            out=out,
        )

    def _check_model(self, model: Model, quantity: str = "forward", loaded: bool = False) -> None:
        """The core's own error where ``model`` is no :class:`Model` or has no ``quantity``
        for this arm's springs (under loads if ``loaded``): an empty batch asks the core's
        table and computes nothing."""
        empty = np.ones((0, self._n_segments, self._n_springs))
        loads = (np.zeros((0, 3)), np.zeros((0, 3))) if loaded else None
        self._evaluate(quantity, empty, np.ones(0), model, loads=loads)

    def tip_stiffness(
        self,
        stiffness: ArrayLike,
        tendon_length: ArrayLike,
        *,
        model: Model = DEFAULT_MODEL,
        tip_force: Optional[ArrayLike] = None,
        gravity: Optional[ArrayLike] = None,
        hold: Literal["length", "force"] = "length",
    ) -> np.ndarray:
        """The stiffness the end effector presents to a small extra force at the equilibrium.

        ``K_tip = C^-1`` with ``C = dP/dF`` the tip's compliance (:meth:`tip_compliance`): the
        implicit function theorem on the stationarity of the total potential, with the
        active constraints kept (a segment on its plate limit stays on it, a taut tendon
        with ``hold="length"`` keeps its length). Symmetric and positive definite at a
        stable equilibrium; its eigenvalues and eigenvectors are the stiffest and softest
        directions. Arguments as in :meth:`forward` (loads included: the stiffness at the
        loaded equilibrium); ``hold``: ``"length"`` for a position-controlled tendon,
        ``"force"`` for a force-controlled one (its tension held, the lengths free).

        Returns:
            ``(..., 3, 3)`` N/mm, base frame.

        Raises:
            NotDifferentiableError: where the tip is rigid along some direction (``C``
                singular): a taut one-segment arm with its tendon length held cannot move
                along its axis, and a segment on its plate limit loses a motion. The
                compliance is defined there. Also where the equilibrium is neutral in a
                direction (a ring symmetric about its axis turning freely on its limit).
            InvalidOptionError: ``hold="force"`` where the pose is stable only with the
                tendon's length held (its tension grows as it lengthens, ``dF/dl_t > 0``).
        """
        return self._evaluate(
            "tip_stiffness",
            stiffness,
            tendon_length,
            model,
            _loads(tip_force, gravity),
            hold,
        )["tip_stiffness"]

    def tip_compliance(
        self,
        stiffness: ArrayLike,
        tendon_length: ArrayLike,
        *,
        model: Model = DEFAULT_MODEL,
        tip_force: Optional[ArrayLike] = None,
        gravity: Optional[ArrayLike] = None,
        hold: Literal["length", "force"] = "length",
    ) -> np.ndarray:
        """``C = dP/dF``: how far the end effector moves per newton of extra tip force at the
        equilibrium, ``(..., 3, 3)`` mm/N, symmetric positive semi-definite (singular where
        the tip is rigid along a direction). Arguments as in :meth:`tip_stiffness`."""
        return self._evaluate(
            "tip_compliance",
            stiffness,
            tendon_length,
            model,
            _loads(tip_force, gravity),
            hold,
        )["tip_compliance"]

    def tip_stiffness_jacobian(
        self,
        stiffness: ArrayLike,
        tendon_length: ArrayLike,
        *,
        model: Model = DEFAULT_MODEL,
        hold: Literal["length", "force"] = "length",
    ) -> np.ndarray:
        """``dK_tip/dk``: how the tip stiffness (:meth:`tip_stiffness`) changes with every
        spring stiffness, the tendon's length held, analytically (the Rust core).

        ``[..., r, c, i, v]`` is ``d K_tip[r, c] / d k_{i,v}`` (N/mm per N/mm,
        dimensionless). A spring moves the equilibrium (the implicit function theorem on its
        stationarity, the active constraints kept), which changes the tip's Jacobian and the
        potential's Hessian; ``dC = dJ G J^T + J G dJ^T - J G dH G J^T`` with
        ``C = J G J^T`` the compliance, and ``dK = -K dC K``. The potential's third
        derivatives are in closed form (a spring's compression is linear in a free segment's
        coordinates; on its plate limit, Eq. 3, the inclination follows the length), with the
        law's curvature ``f''`` for nonlinear springs. Checked against central differences
        of :meth:`tip_stiffness`. Scaling every spring by one factor scales ``K_tip`` by it
        and moves nothing, so ``sum_{i,v} k_{i,v} dK/dk_{i,v} = K_tip``.

        Without loads so far (a load's work adds the frames' third derivatives across
        segments): no ``tip_force`` or ``gravity``; the other arguments as in
        :meth:`tip_stiffness`.

        Returns:
            ``(..., 3, 3, n_segments, n_springs)``, symmetric in ``r, c``.

        Raises:
            NotDifferentiableError: where :meth:`tip_stiffness` does (the tip rigid along a
                direction, a neutral equilibrium).
        """
        return self._evaluate(
            "tip_stiffness_jacobian", stiffness, tendon_length, model, None, hold,
            outputs=["tip_stiffness_jacobian"],
        )["tip_stiffness_jacobian"]  # fmt: skip

    def control_matrix(
        self,
        stiffness: ArrayLike,
        tendon_length: ArrayLike,
        *,
        model: Model = DEFAULT_MODEL,
    ) -> np.ndarray:
        """The paper's control matrix ``M`` (Eq. 19) of every segment at its equilibrium.

        ``M = dA/dK xi + dB/dK``: the derivative of the equilibrium residual ``A xi + B``
        (Eq. 14-16) with respect to each spring stiffness at a fixed tip. Column ``v`` is
        ``e_v (e_v . xi + c)`` with ``e_v = (cos theta_v, sin theta_v)`` and
        ``c = d (l0 - d) / (2R)``. Units: mm (N per N/mm). Arguments as in :meth:`forward`.

        ``M`` has full row rank for positive stiffness whenever a segment is compressed
        (``d < l0``); at the rest length (a slack tendon) it is exactly zero: stiffness changes
        then have no authority over the bending, and anything that inverts ``M`` must treat
        that case separately.

        Returns:
            ``(..., n_segments, 2, n_springs)``.
        """
        return self._evaluate("control_matrix", stiffness, tendon_length, model)["M"]

    def control_matrix_derivative(
        self,
        stiffness: ArrayLike,
        tendon_length: ArrayLike,
        *,
        model: Model = DEFAULT_MODEL,
    ) -> np.ndarray:
        """``dM/dK``: the total derivative of every segment's control matrix ``M`` (Eq. 19) at
        equilibrium with respect to its own ring's stiffnesses.

        ``[..., i, r, v, w]`` is ``d M_i[r, v] / d k_{i,w}``: moving spring ``w`` of segment
        ``i`` (the other rings and the tendon length held) moves that segment's bending ``xi``
        (at its length, and along the plate limit where it holds it) and its length ``d``
        (through Eq. 18, or the exact axial balance), and both move ``M``: column ``v`` is
        ``e_v (e_v . xi + c(d))``, ``c = d (l0 - d) / (2R)``. Analytic (the Rust core), in
        every mode; checked against central differences of :meth:`control_matrix`. Units:
        mm per N/mm. Arguments as in :meth:`forward`; zero for a segment closed by the tendon.

        It is the derivative in the segment's own ring, as Eq. 19 and the paper's controller
        take ``M`` segment by segment. On an arm of several segments the other rings move
        ``M_i`` too, through the shared tendon (every length depends on every ring, Eq. 18):
        those blocks are not zero (on the Table I arm at 50 mm up to about a sixth of the own
        ring's) and are left out here. On one segment the length is the tendon's in every
        mode, and only the bending term remains.

        Returns:
            ``(..., n_segments, 2, n_springs, n_springs)``.
        """
        return self._evaluate("control_matrix_derivative", stiffness, tendon_length, model)["dM_dK"]

    def tip_sensitivity(
        self,
        stiffness: ArrayLike,
        tendon_length: ArrayLike,
        *,
        model: Model = DEFAULT_MODEL,
    ) -> np.ndarray:
        """``dxi/dK``: how each segment's tip ``xi = (x, y)`` (in its own frame) moves with its
        own ring's stiffnesses, at that segment's fixed length.

        Where the collision limit is inactive this is the paper's Eq. 26, ``-A^-1 M``; where
        the paper's projection holds a tip on the limit it is the derivative of the projected
        tip, which slides along the boundary circle. Units: mm per N/mm. Arguments as in
        :meth:`forward`.

        Returns:
            ``(..., n_segments, 2, n_springs)``.
        """
        return self._evaluate("tip_sensitivity", stiffness, tendon_length, model)["tip_sensitivity"]

    def stability(
        self,
        stiffness: ArrayLike,
        tendon_length: ArrayLike,
        *,
        model: Model = DEFAULT_MODEL,
    ) -> Stability:
        """What the paper's no-torsion and no-shear constraints hide: each segment's energy
        (Eq. 7, true spring-vector norms) differentiated in the twist and shear that springs
        alone do not prevent, at the pose :meth:`forward` gives.

        The twist ``phi`` turns the top plate about its own normal; the shear ``u`` (mm, two
        components) moves it perpendicular to the chord, along the base ``x`` and ``y`` axes
        turned by the inclination about the tilt axis. A compressed ring is unstable in both:
        straight, ``d2E/dphi2 = -K (l0 - d) R^2 / d`` and the shear stiffness is
        ``-K (l0 - d) / d`` (``K`` the ring's total stiffness), so a real arm needs a skin, a
        backbone or springs that resist them. Arguments as in :meth:`forward`.

        Returns:
            a :class:`Stability`.
        """
        return Stability._from_fields(self._evaluate("stability", stiffness, tendon_length, model))

    def jacobian(
        self,
        stiffness: ArrayLike,
        tendon_length: ArrayLike,
        *,
        model: Model = DEFAULT_MODEL,
        tip_force: Optional[ArrayLike] = None,
        gravity: Optional[ArrayLike] = None,
        outputs: Optional[Sequence[str]] = None,
        out: Optional[Dict[str, np.ndarray]] = None,
    ) -> Jacobian:
        """Analytical derivatives of the end-effector pose, computed with the pose in one pass.

        Includes every path by which a stiffness moves the tip: its own segment's bending
        (Eq. 26), every segment's length through the shared tendon (Eq. 18, or the axial
        balance of the exact energy minimum, differentiated implicitly), the composition of
        frames (Eq. 5, plate thickness included), and, where a collision limit holds a segment,
        the slide of its tip along the boundary (the projection's, or the exact disc
        minimum's). Every mode, limits binding or not; also the tendon force's derivatives.
        Without loads a slack tendon gives zero derivatives (the arm rests straight whatever
        the stiffness). Arguments as in :meth:`forward`.

        Under loads (``tip_force``, ``gravity``) or a nonlinear :class:`SpringLaw` the same
        derivatives come from the implicit function theorem on the loaded equilibrium's
        stationarity (the active plate limits and a taut tendon kept), and
        ``position_by_tip_force`` is the tip's compliance; both need exact lengths.
        ``outputs`` selects fields as in :meth:`forward` (the tip-force fields exist only under
        loads or a law).

        Without loads, scaling every stiffness by one factor does not move the tip, so
        ``np.einsum("...rnv,...nv->...r", jac.position_by_stiffness, stiffness)`` is zero (a
        load breaks that: stiffer springs give way less), and a slack tendon gives zero
        derivatives.

        Returns:
            a :class:`Jacobian`.

        Examples:
            >>> import numpy as np, stiffarm
            >>> arm = stiffarm.paper.hardware_arm()
            >>> jac = arm.jacobian(stiffarm.paper.TABLE1["II"], 40.0)
            >>> jac.position_by_stiffness.shape
            (3, 3, 6)
            >>> contracted = np.einsum("rnv,nv->r", jac.position_by_stiffness,
            ...                        stiffarm.paper.TABLE1["II"])
            >>> bool(np.abs(contracted).max() < 1e-9)  # a common factor moves nothing
            True
        """
        fields = self._evaluate(
            "jacobian",
            stiffness,
            tendon_length,
            model,
            _loads(tip_force, gravity),
            outputs=_outputs(outputs, Jacobian.field_names()),
            out=_out(out),
        )
        return Jacobian(
            **_scalars(fields, "tendon_force", "tendon_force_by_tendon_length", given=out)
        )

    def hessian(
        self,
        stiffness: ArrayLike,
        tendon_length: ArrayLike,
        *,
        model: Model = DEFAULT_MODEL,
    ) -> Hessian:
        """The end-effector position's second derivatives in every spring stiffness and the
        tendon length, analytically (the Rust core), with its first derivatives.

        In the paper's model (``lengths="paper"``, ``collisions="project"`` or ``"none"``),
        through every path: each segment's bending (Eq. 14) and its second derivatives in its
        ring and length, every length through the shared tendon (Eq. 18, differentiated
        twice), the projection onto the plate limit where it holds a segment, and the
        composition of the frames (Eq. 5, plates included). In the exact model
        (``Model.exact()``, any spring law), by implicit differentiation of the energy
        minimum twice: the stationarity with the active constraints kept, the energy's third
        derivatives in closed form (as :meth:`tip_stiffness_jacobian`). ``lengths="paper"``
        with ``collisions="exact"`` raises :class:`InvalidOptionError`. A slack tendon gives
        zeros. Arguments as in :meth:`forward`.

        Scaling every stiffness by one factor moves nothing, so the Hessian maps the
        stiffness to minus the gradient: ``H k = -dP/dk`` along the stiffness (the
        derivative of ``J k = 0``).

        Returns:
            a :class:`Hessian`.
        """
        fields = self._evaluate("hessian", stiffness, tendon_length, model)
        shape = np.shape(fields["position"])[:-1] + (3, self._n_segments, self._n_springs)
        for name in ("position_by_stiffness", "position_by_stiffness_tendon_length"):
            fields[name] = fields[name].reshape(shape)
        return Hessian._from_fields(fields)

    def equilibrium_matrices(
        self,
        stiffness: ArrayLike,
        tendon_length: ArrayLike,
        *,
        model: Model = DEFAULT_MODEL,
    ) -> EquilibriumMatrices:
        """The paper's ``A`` and ``B`` (Eq. 15-16) of every segment at its length.

        ``A = sum_v k_v e_v e_v^T`` (N/mm) and ``B = d (l0 - d)/(2R) sum_v k_v e_v`` (N) with
        ``e_v = (cos theta_v, sin theta_v)`` and ``d`` the segment length of ``model``'s
        lengths (its ``collisions`` matter only for exact lengths); the unconstrained equilibrium is
        ``xi = -A^-1 B`` (Eq. 14). Arguments as in :meth:`forward`.

        Returns:
            an :class:`EquilibriumMatrices` (``.A``, ``.B``).
        """
        fields = self._evaluate("equilibrium_matrices", stiffness, tendon_length, model)
        return EquilibriumMatrices._from_fields(fields)

    def energy(
        self,
        stiffness: ArrayLike,
        tendon_length: ArrayLike,
        *,
        model: Model = DEFAULT_MODEL,
    ) -> Union[np.ndarray, np.float64]:
        """Stored spring energy at equilibrium, N*mm: Eq. 13 summed over segments (equal to
        Eq. 7 there, since every spring keeps a positive length). Same as
        ``forward(...).energy``; arguments as in :meth:`forward`."""
        return self.forward(stiffness, tendon_length, model=model).energy

    def energy_landscape(
        self,
        stiffness: ArrayLike,
        segment: int,
        length: ArrayLike,
        x: ArrayLike,
        y: ArrayLike,
    ) -> np.ndarray:
        """The energy (Eq. 13, N*mm) of one segment over tip positions at a fixed length.

        For the paper's Fig. 3b: ``E(x, y) = 1/2 sum_v k_v (l0 - d + 2R e_v . (x, y)/d)^2`` with
        the tip at ``(x, y, sqrt(d^2 - x^2 - y^2))`` in the segment's own frame.

        Args:
            stiffness: that segment's ring ``(..., n_springs)`` N/mm, or the whole arm's
                ``(..., n_segments, n_springs)`` (its row ``segment`` is used).
            segment: 0-based segment index (selects ``rest_length`` and ``spring_radius``).
            length: segment length ``d``, mm. ``x``, ``y``: tip coordinates, mm.
                ``stiffness``' batch axes, ``length``, ``x`` and ``y`` broadcast together.

        Returns:
            the energy, NaN where no pose exists (``x^2 + y^2 > d^2``), so plots mask it.
        """
        segment = operator.index(segment)
        ring = as_float_array("stiffness", stiffness)
        if (
            self._n_segments > 1
            and ring.ndim >= 2
            and ring.shape[-2] == self._n_segments
            and 0 <= segment < self._n_segments
        ):
            ring = ring[..., segment, :]
        elif self._n_segments == 1 and ring.ndim >= 2 and ring.shape[-2] == 1:
            ring = ring[..., 0, :]
        return self._core.energy_landscape(
            ring,
            segment,
            as_float_array("length", length),
            as_float_array("x", x),
            as_float_array("y", y),
        )


def as_arm(value: object, name: str = "arm") -> Arm:
    """``value`` if it is an :class:`Arm`, else ``StiffarmError`` naming ``name``."""
    if not isinstance(value, Arm):
        raise invalid(name, f"expected a stiffarm.Arm, got {type(value).__name__}")
    return value
