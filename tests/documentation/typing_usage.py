"""A small typed user of the public API, checked by `mypy --strict` in test_typing.py."""

import numpy as np
import numpy.typing as npt
import stiffarm
from stiffarm import paper


def tip_height(arm: stiffarm.Arm, stiffness: npt.NDArray[np.float64], tendon: float) -> float:
    pose: stiffarm.Pose = arm.forward(stiffness, tendon, model=stiffarm.Model.exact())
    jacobian: stiffarm.Jacobian = arm.jacobian(stiffness, tendon, model=stiffarm.Model.paper())
    return float(pose.position[2] + 0.0 * jacobian.position_by_tendon_length[2])


def control() -> bool:
    ctrl = stiffarm.StiffnessController(
        paper.control_segment(), 0.05, 2.0, method="qp", model=stiffarm.Model.paper()
    )
    result: stiffarm.ControlResult = stiffarm.simulate(
        ctrl, paper.FIG5_INITIAL["case 2"], paper.FIG5_GOAL
    )
    return result.success


print(tip_height(paper.hardware_segment(), np.array(paper.FIG3_STIFFNESS), 20.0), control())
