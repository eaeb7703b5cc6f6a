"""The paper's parameter sets and reported results, ready to use.

Everything here is transcribed from "Forward Kinematics and Control of a Segmented
Tunable-Stiffness 3-D Continuum Manipulator" (Sec. V, Fig. 3-5, Table I). Units: mm, N/mm, s.
Spring ``v`` (1-based) of a ring is stored at index ``j = v - 1`` and sits at ``2*pi*j/6``:
spring 1 on +x, which is what the paper's descriptions of Fig. 3 and Table I fit.

Examples:
    >>> import stiffarm
    >>> from stiffarm import paper
    >>> arm = paper.hardware_segment()
    >>> pose = arm.forward(paper.FIG3_STIFFNESS, paper.FIG3_TENDON[1], model=stiffarm.Model.paper())
    >>> bool(pose.at_limit[0])
    True
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Tuple

import numpy as np

from ._arm import Arm

__all__ = [
    "HARDWARE",
    "CONTROL_SEGMENT",
    "Geometry",
    "Reported",
    "REPORTED",
    "FIG3_STIFFNESS",
    "FIG3_TENDON",
    "TABLE1",
    "TABLE1_TENDON",
    "FIG5_GOAL",
    "FIG5_INITIAL",
    "CONTROL_BOUNDS",
    "PLATE_MASS_KG",
    "hardware_segment",
    "hardware_arm",
    "control_segment",
]


def _frozen(values: object) -> np.ndarray:
    array = np.array(values, dtype=np.float64)
    array.flags.writeable = False
    return array


@dataclass(frozen=True)
class Geometry:
    """One segment's geometry (all segments of an arm alike), mm."""

    n_springs: int
    rest_length: float
    spring_radius: float
    plate_radius: float

    def arm(self, n_segments: int = 1) -> Arm:
        """An :class:`~stiffarm.Arm` of ``n_segments`` such segments."""
        return Arm(
            n_segments, self.n_springs, self.rest_length, self.spring_radius, self.plate_radius
        )


#: The hardware prototype (Sec. V-A, Fig. 1): TPU springs of rest length 31 mm on a circle of
#: R = 25 mm, acrylic plates of outer radius R_o = 63 mm, six springs per segment.
HARDWARE = Geometry(n_springs=6, rest_length=31.0, spring_radius=25.0, plate_radius=63.0)

#: The simulated control segment (Sec. V-B): radius 8 mm, rest height 10 mm. The paper gives no
#: plate radius; it is taken equal to the spring radius (the library's default).
CONTROL_SEGMENT = Geometry(n_springs=6, rest_length=10.0, spring_radius=8.0, plate_radius=8.0)

#: Fig. 3's single segment, lower stiffness towards -x (as the paper puts it), N/mm.
FIG3_STIFFNESS = _frozen([1.93, 0.83, 0.62, 0.50, 0.60, 0.60])
#: Fig. 3's tendon contraction, (initial, final) in mm.
FIG3_TENDON = (31.0, 11.0)

#: Table I: the 3-segment arm's two stiffness configurations, (3, 6) N/mm, base segment first.
TABLE1: Dict[str, np.ndarray] = {
    "I": _frozen(
        [
            [1.57, 1.59, 1.63, 1.58, 1.60, 1.52],
            [1.41, 1.51, 2.09, 2.35, 2.19, 1.42],
            [1.27, 1.37, 1.83, 1.95, 1.86, 1.41],
        ]
    ),
    "II": _frozen(
        [
            [1.62, 1.60, 1.60, 0.58, 0.52, 0.52],
            [2.08, 1.83, 2.35, 1.94, 2.19, 1.86],
            [1.02, 1.37, 1.41, 1.42, 1.41, 1.27],
        ]
    ),
}
#: Sec. V-A: the tendon pulled from the relaxed 93 mm to 33 mm (I) and 28 mm (II).
TABLE1_TENDON: Dict[str, Tuple[float, float]] = {"I": (93.0, 33.0), "II": (93.0, 28.0)}

#: Fig. 5 / Sec. V-B: the common goal of the 20-trial experiment, mm.
FIG5_GOAL = _frozen([0.9, 0.3, 4.5])
#: Fig. 5's two initial rings, N/mm.
FIG5_INITIAL: Dict[str, np.ndarray] = {
    "case 1": _frozen([0.9, 0.1, 0.9, 0.1, 0.9, 0.1]),
    "case 2": _frozen([0.5, 0.5, 0.5, 0.5, 0.5, 0.5]),
}
#: Stiffness bounds for the control experiments, N/mm. The paper does not state its bounds;
#: these hold Fig. 5's initial values (0.1 and 0.9) with room on both sides.
CONTROL_BOUNDS = (0.05, 2.0)

#: Sec. V: "rigid acrylic plates of weight 58g approximately" (kg); for ``Arm(plate_mass=)``.
PLATE_MASS_KG = 0.058


@dataclass(frozen=True)
class Reported:
    """Numbers the paper reports, for comparison tables."""

    fig3_rmse_mm: float = 0.7705
    table1_rmse_mm: Tuple[float, float] = (1.1942, 2.2918)
    random_trials: int = 40
    goal_trials: int = 20
    tolerance_mm: float = 0.05
    convergence_time_mean_s: float = 91.0
    convergence_time_sd_s: float = 44.5
    control_action_time_s: float = 0.060
    random_trials_converged: int = 40
    goal_trials_converged: int = 20


#: The paper's reported results (Sec. V).
REPORTED = Reported()


def hardware_segment() -> Arm:
    """The one-segment hardware arm of Fig. 3."""
    return HARDWARE.arm(1)


def hardware_arm() -> Arm:
    """The three-segment hardware arm of Fig. 4 and Table I."""
    return HARDWARE.arm(3)


def control_segment() -> Arm:
    """The simulated segment of the control experiments (Sec. V-B, Fig. 5)."""
    return CONTROL_SEGMENT.arm(1)
