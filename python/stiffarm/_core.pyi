"""Type stubs of the Rust extension (private; use the `stiffarm` package)."""

from typing import Any, Callable, Literal, Optional, Sequence, Tuple, Union, final

import numpy as np

__all__ = [
    "ArmCore",
    "CORE_VERSION",
    "ControllerCore",
    "InvalidOptionError",
    "MAX_SEGMENTS",
    "MAX_SPRINGS",
    "Model",
    "NoPoseError",
    "NotDifferentiableError",
    "SolverError",
    "SimulationSettingsCore",
    "SpringLawCore",
    "StiffarmError",
    "TendonTooShortError",
    "UnreachableError",
    "get_threads",
    "set_threads",
    "thread_setting_problem",
    "tracker_view",
]

CORE_VERSION: str
MAX_SEGMENTS: int
MAX_SPRINGS: int

_Lengths = Literal["paper", "exact"]
_Collisions = Literal["project", "exact", "none"]
_Method = Literal["qp", "pinv", "lyapunov"]

@final
class Model:
    """The physical model of a computation: which segment lengths and which plate-collision
    handling, one frozen, hashable, picklable value, passed as ``model=`` (keyword-only) to
    every function that computes physics.

    Args:
        lengths: how the tendon's shortening is shared among the segments. ``"exact"``
            (default): the true minimum of the arm's energy under the tendon (a bent segment
            is axially softer, ``K_eff = K_eq - b^T A^-1 b``; where a plate limit binds or a
            length would reach zero, the whole-arm convex program). ``"paper"``: springs in
            series with ``K_eq = sum_v k_v`` (Eq. 17-18).
        collisions: the plate-collision limit of Eq. 3. ``"exact"`` (default): the energy
            minimum on the collision disc. ``"project"`` (the paper's rule, Sec. III-A): a
            closed-form tip beyond the limit is moved radially onto it; it is no energy
            minimum, so it combines only with ``lengths="paper"``. ``"none"``: ignore the
            plates (``NoPoseError`` where the closed form has no pose, ``|xi| >= d``). Eq. 3
            bounds ``sin(inclination) <= d/(2 R_o)`` and is undefined for ``d > 2 R_o``;
            there the library's bound is ``sin(inclination) <= 1`` (a long segment with small
            plates may fold flat, and has no Jacobian there).

    The library's default everywhere is ``Model.exact()``: every quantity, spring law and
    load is built in it, so a first call on one's own arm does not fail for want of a model.
    ``Model.paper()`` is the paper's closed form (Eq. 14-18 with the projection). What is
    built where: tip stiffness, compliance and their derivatives, loads and nonlinear spring
    laws need exact lengths; ``lengths="paper"`` with ``collisions="exact"`` (the disc at
    Eq. 18's lengths) has no Hessian. Elsewhere ``InvalidOptionError`` names ``model``.

    Raises:
        InvalidOptionError: an unknown option or a non-string (naming ``lengths`` or
            ``collisions``), or ``lengths="exact"`` with ``collisions="project"``.

    Examples:
        >>> import stiffarm
        >>> stiffarm.Model.paper()
        Model(lengths='paper', collisions='project')
        >>> stiffarm.Model() == stiffarm.Model.exact()
        True
        >>> stiffarm.Model.exact().replace(collisions="none")
        Model(lengths='exact', collisions='none')
    """

    def __new__(
        cls, *, lengths: Optional[_Lengths] = None, collisions: Optional[_Collisions] = None
    ) -> Model: ...
    @staticmethod
    def paper() -> Model:
        """The paper's model: springs in series (Eq. 17-18) and the radial projection onto
        the plate limit (Sec. III-A)."""
    @staticmethod
    def exact() -> Model:
        """The exact model: the minimum of the arm's energy under the tendon, the plates as
        its bound. The library's default."""
    @property
    def lengths(self) -> _Lengths:
        """``"paper"`` or ``"exact"``."""
    @property
    def collisions(self) -> _Collisions:
        """``"project"``, ``"exact"`` or ``"none"``."""
    def replace(
        self, *, lengths: Optional[_Lengths] = None, collisions: Optional[_Collisions] = None
    ) -> Model:
        """This model with the options given changed (validated as a new one)."""
    def __eq__(self, value: object, /) -> bool: ...
    def __hash__(self) -> int: ...
    def __getnewargs_ex__(self) -> Tuple[Tuple[()], dict[str, str]]: ...

def set_threads(threads: int) -> None: ...
def get_threads() -> int: ...
def thread_setting_problem() -> Optional[str]: ...
def tracker_view(
    arm: ArmCore,
    stiffness: np.ndarray,
    tendon_reading: np.ndarray,
    *,
    model: Model,
    registration_reference: list[float],
    registration: list[float],
    marker_offset: list[float],
    marker_reference: list[float],
    marker_rotation: list[float],
    tendon_offset: float,
    tip_force: Optional[np.ndarray] = None,
    gravity: Optional[list[float]] = None,
    derivatives: bool = False,
    geometry: list[str] = ...,
    geometry_index: list[int] = ...,
    geometry_step: list[float] = ...,
    geometry_central: list[bool] = ...,
    spring_law: list[float] = ...,
) -> dict[str, np.ndarray]: ...

class StiffarmError(ValueError):
    argument: Optional[str]
    batch_index: Optional[Tuple[int, ...]]

class InvalidOptionError(StiffarmError): ...
class NoPoseError(StiffarmError): ...

class TendonTooShortError(StiffarmError):
    minimum: float

class UnreachableError(StiffarmError):
    distance: Optional[float]

class NotDifferentiableError(StiffarmError): ...
class SolverError(RuntimeError): ...

@final
class ArmCore:
    def __new__(
        cls,
        *,
        n_segments: int,
        n_springs: int,
        rest_length: list[float],
        spring_radius: list[float],
        plate_radius: Optional[list[float]],
        plate_thickness: list[float],
        spring_angles: Optional[list[float]],
        ring_offset: list[float],
        spring_laws: Optional[list[SpringLawCore]] = None,
        plate_mass: Optional[list[float]] = None,
    ) -> ArmCore: ...
    def geometry(self) -> dict[str, list[float]]: ...
    def chord_for_face(self, segment: int, face: list[float]) -> Optional[list[float]]: ...
    def max_inclination_sine(self, segment: int, length: float) -> float: ...
    def face_for_chord(self, segment: int, chord: list[float]) -> list[float]: ...
    def evaluate(
        self,
        quantity: str,
        stiffness: np.ndarray,
        tendon_length: np.ndarray,
        *,
        model: Model,
        tip_force: Optional[np.ndarray] = None,
        gravity: Optional[np.ndarray] = None,
        hold: str = "length",
        outputs: Optional[Sequence[str]] = None,
        out: Optional[dict[str, np.ndarray]] = None,
    ) -> dict[str, Optional[np.ndarray]]: ...
    def energy_landscape(
        self, ring: np.ndarray, segment: int, length: np.ndarray, x: np.ndarray, y: np.ndarray
    ) -> np.ndarray: ...
    def check_bounds(self, k_min: list[float], k_max: list[float]) -> None: ...
    def ring_for_tip(
        self,
        segment: int,
        *,
        tip: list[float],
        length: float,
        lower: list[float],
        upper: list[float],
        reference: list[float],
    ) -> Optional[list[float]]: ...
    def reach_boundary(
        self,
        segment: int,
        angles: np.ndarray,
        length: float,
        lower: list[float],
        upper: list[float],
    ) -> np.ndarray: ...
    def solve_arm_stiffness(
        self,
        *,
        target: list[float],
        lower: list[float],
        upper: list[float],
        reference: list[float],
        tendon_length: Optional[float],
        tendon_low: float,
        tendon_high: float,
        tendon_start: float,
        model: Model,
        tol: float,
        max_iterations: int,
    ) -> dict[str, Any]: ...

@final
class SpringLawCore:
    @staticmethod
    def linear() -> SpringLawCore: ...
    @staticmethod
    def polynomial(coefficients: list[float]) -> SpringLawCore: ...
    @staticmethod
    def table(compression: list[float], force: list[float]) -> SpringLawCore: ...
    def evaluate(self, delta: np.ndarray) -> dict[str, np.ndarray]: ...
    def least_slope(self, low: float, high: float) -> dict[str, float]: ...
    def check_stiffening(self, low: float, high: float) -> None: ...

@final
class SimulationSettingsCore:
    def __new__(
        cls,
        *,
        dt: float,
        t_max: float,
        tol: float,
        max_records: int,
        stiffness_tol: float,
        measurement_noise: float,
        seed: int,
    ) -> SimulationSettingsCore: ...
    @property
    def dt(self) -> float: ...
    @property
    def t_max(self) -> float: ...

@final
class ControllerCore:
    def __new__(
        cls,
        arm: ArmCore,
        *,
        method: _Method,
        gain: float,
        rate_limit: Union[float, str, None],
        uniformity: float,
        damping: Optional[float],
        k_min: list[float],
        k_max: list[float],
        tendon_limits: Optional[list[float]],
        model: Model,
        goal_directions: Optional[list[list[float]]] = None,
        goal_values: Optional[list[float]] = None,
        goal_weights: Optional[list[float]] = None,
        stiffness_gain: Optional[float] = None,
        shaping_tol: Optional[float] = None,
        hold: str = "length",
    ) -> ControllerCore: ...
    @property
    def rate_limit(self) -> Optional[float]: ...
    @property
    def tendon_rate_limit(self) -> Optional[float]: ...
    @property
    def damping(self) -> float: ...
    def rate(
        self,
        stiffness: list[float],
        target: list[float],
        tendon_length: float,
        *,
        dt: float,
        measured: Optional[list[float]] = None,
    ) -> dict[str, Any]: ...
    def simulate(
        self,
        stiffness: list[float],
        target: list[float],
        tendon_length: float,
        *,
        settings: SimulationSettingsCore,
        callback: Optional[Callable[[float, np.ndarray, np.ndarray, float, float], object]] = None,
        plant: Optional[ArmCore] = None,
    ) -> dict[str, Any]: ...
