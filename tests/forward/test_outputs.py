"""``outputs=`` (issue 18, first part): the fields asked for, bit for bit those of a full call,
the others None (never allocated); any thread count."""

import numpy as np
import pytest
import stiffarm
from stiffarm import paper

EXACT = dict(lengths="exact", workspace="exact")


def _cases():
    rng = np.random.default_rng(4)
    one = paper.hardware_segment()
    three = paper.hardware_arm()
    return [
        (one, rng.uniform(0.3, 3.0, (5000, 6)), rng.uniform(10.0, 31.0, 5000), {}),
        (three, rng.uniform(0.3, 3.0, (3000, 3, 6)), rng.uniform(40.0, 93.0, 3000), {}),
        (three, rng.uniform(0.3, 3.0, (300, 3, 6)), rng.uniform(40.0, 93.0, 300), EXACT),
        (
            stiffarm.Arm(3, plate_radius=63.0, plate_mass=0.058),
            rng.uniform(0.5, 3.0, (50, 3, 6)),
            rng.uniform(60.0, 93.0, 50),
            dict(EXACT, gravity=[0.0, 0.0, -9.81]),
        ),
    ]


@pytest.mark.parametrize("case", range(4))
def test_each_forward_field_alone_is_the_full_calls(case):
    arm, stiffness, tendon, options = _cases()[case]
    full = arm.forward(stiffness, tendon, **options)
    for name in stiffarm.Pose._fields:
        alone = arm.forward(stiffness, tendon, **options, outputs=(name,))
        np.testing.assert_array_equal(getattr(alone, name), getattr(full, name))
        assert all(
            getattr(alone, other) is None for other in stiffarm.Pose._fields if other != name
        )
    pair = arm.forward(stiffness, tendon, **options, outputs=["position", "at_limit"])
    np.testing.assert_array_equal(pair.at_limit, full.at_limit)
    assert pair.at_limit.dtype == bool and pair.quaternion is None


def test_jacobian_fields_alone_and_thread_counts():
    arm = paper.hardware_arm()
    rng = np.random.default_rng(5)
    stiffness, tendon = rng.uniform(0.3, 3.0, (5000, 3, 6)), rng.uniform(40.0, 93.0, 5000)
    full = arm.jacobian(stiffness, tendon)
    threads = stiffarm.get_threads()
    try:
        for count in (1, 2):
            stiffarm.set_threads(count)
            some = arm.jacobian(stiffness, tendon, outputs=("position_by_stiffness", "position"))
            np.testing.assert_array_equal(some.position_by_stiffness, full.position_by_stiffness)
            np.testing.assert_array_equal(some.position, full.position)
            assert some.quaternion_by_stiffness is None and some.tendon_force is None
            one = arm.forward(stiffness, tendon, outputs="position")
            np.testing.assert_array_equal(one.position, arm.forward(stiffness, tendon).position)
    finally:
        stiffarm.set_threads(threads)


@pytest.mark.parametrize(
    "outputs, error",
    [
        (("colour",), stiffarm.InvalidOptionError),
        ((), stiffarm.StiffarmError),
        ((1,), stiffarm.StiffarmError),
        (("position", None), stiffarm.StiffarmError),
    ],
)
def test_bad_outputs_name_the_argument(outputs, error):
    with pytest.raises(error) as info:
        paper.hardware_segment().forward(paper.FIG3_STIFFNESS, 20.0, outputs=outputs)
    assert info.value.argument == "outputs"
    with pytest.raises(error):
        paper.hardware_arm().jacobian(paper.TABLE1["II"], 40.0, outputs=outputs)
