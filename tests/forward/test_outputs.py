"""``outputs=``: the fields asked for, bit for bit those of a full call,
the others None (never allocated); any thread count."""

import numpy as np
import pytest
import stiffarm
from stiffarm import paper

EXACT = dict(model=stiffarm.Model(lengths="exact", collisions="exact"))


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
    for name in stiffarm.Pose.field_names():
        alone = arm.forward(stiffness, tendon, **options, outputs=(name,))
        np.testing.assert_array_equal(getattr(alone, name), getattr(full, name))
        assert all(
            getattr(alone, other) is None for other in stiffarm.Pose.field_names() if other != name
        )
    pair = arm.forward(stiffness, tendon, **options, outputs=["position", "at_limit"])
    np.testing.assert_array_equal(pair.at_limit, full.at_limit)
    assert pair.at_limit.dtype == bool and pair.quaternion is None


def test_jacobian_fields_alone_and_thread_counts():
    arm = paper.hardware_arm()
    rng = np.random.default_rng(5)
    stiffness, tendon = rng.uniform(0.3, 3.0, (5000, 3, 6)), rng.uniform(40.0, 93.0, 5000)
    full = arm.jacobian(stiffness, tendon, model=stiffarm.Model.paper())
    threads = stiffarm.get_threads()
    try:
        for count in (1, 2):
            stiffarm.set_threads(count)
            some = arm.jacobian(
                stiffness,
                tendon,
                outputs=("position_by_stiffness", "position"),
                model=stiffarm.Model.paper(),
            )
            np.testing.assert_array_equal(some.position_by_stiffness, full.position_by_stiffness)
            np.testing.assert_array_equal(some.position, full.position)
            assert some.quaternion_by_stiffness is None and some.tendon_force is None
            one = arm.forward(stiffness, tendon, outputs="position", model=stiffarm.Model.paper())
            np.testing.assert_array_equal(
                one.position, arm.forward(stiffness, tendon, model=stiffarm.Model.paper()).position
            )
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
        paper.hardware_segment().forward(
            paper.FIG3_STIFFNESS, 20.0, outputs=outputs, model=stiffarm.Model.paper()
        )
    assert info.value.argument == "outputs"
    with pytest.raises(error):
        paper.hardware_arm().jacobian(
            paper.TABLE1["II"], 40.0, outputs=outputs, model=stiffarm.Model.paper()
        )


# -- out=: fields written into the caller's arrays ------------------------------


@pytest.mark.parametrize("case", range(4))
@pytest.mark.parametrize("threads", [1, 2])
def test_out_arrays_receive_the_full_calls_values_and_are_returned(case, threads):
    arm, stiffness, tendon, options = _cases()[case]
    previous = stiffarm.get_threads()
    stiffarm.set_threads(threads)
    try:
        full = arm.forward(stiffness, tendon, **options)
        # Stale values everywhere: each must be overwritten.
        out = {
            name: np.full_like(getattr(full, name), np.nan)
            for name in ("position", "spring_forces", "energy")
        }
        pose = arm.forward(stiffness, tendon, **options, out=out)
        for name, array in out.items():
            assert getattr(pose, name) is array
            np.testing.assert_array_equal(array, getattr(full, name))
        np.testing.assert_array_equal(pose.quaternion, full.quaternion)
        # A loop reusing the memory, with outputs= naming only some: a field in out is
        # computed whatever outputs says.
        again = arm.forward(stiffness[::-1], tendon[::-1], **options, out=out, outputs="energy")
        assert again.quaternion is None and again.position is out["position"]
        np.testing.assert_array_equal(out["position"], full.position[::-1])
    finally:
        stiffarm.set_threads(previous)


def test_out_for_the_jacobian_and_for_one_configuration():
    arm = paper.hardware_arm()
    ring = paper.TABLE1["II"]
    full = arm.jacobian(ring, 40.0, model=stiffarm.Model.paper())
    buffer = np.zeros((3, 3, 6))
    jac = arm.jacobian(
        ring, 40.0, out={"position_by_stiffness": buffer}, model=stiffarm.Model.paper()
    )
    assert jac.position_by_stiffness is buffer
    np.testing.assert_array_equal(buffer, full.position_by_stiffness)
    # A scalar field of one configuration stays the caller's 0-d array.
    energy = np.zeros(())
    pose = arm.forward(ring, 40.0, out={"energy": energy}, model=stiffarm.Model.paper())
    assert (
        pose.energy is energy
        and float(energy) == arm.forward(ring, 40.0, model=stiffarm.Model.paper()).energy
    )


@pytest.mark.parametrize(
    "out, words",
    [
        ({"position": np.zeros((9, 3))}, "got shape (9, 3), expected (10, 3)"),
        ({"position": np.zeros((10, 3), np.float32)}, "float64"),
        ({"position": [[0.0] * 3] * 10}, "native byte order, got list"),
        ({"position": np.zeros((3, 10)).T}, "C-contiguous"),
        ({"spring_forces": np.zeros((10, 1, 12))[:, :, ::2]}, "C-contiguous"),
        ({"tip": np.zeros((10, 3))}, "allowed: any of position"),
        ({"at_limit": np.zeros((10, 1), bool)}, "flag fields"),
    ],
)
def test_bad_out_arrays_are_refused_naming_the_field(out, words):
    segment = paper.hardware_segment()
    with pytest.raises(stiffarm.StiffarmError, match=None) as raised:
        segment.forward(np.ones((10, 6)), np.full(10, 20.0), out=out, model=stiffarm.Model.paper())
    assert raised.value.argument == "out" and words in str(raised.value), str(raised.value)


def test_read_only_aliased_and_non_dict_out_are_refused():
    segment = paper.hardware_segment()
    stiffness, tendon = np.ones((10, 6)), np.full(10, 20.0)
    frozen = np.zeros((10, 3))
    frozen.flags.writeable = False
    with pytest.raises(stiffarm.StiffarmError, match="cannot be written"):
        segment.forward(stiffness, tendon, out={"position": frozen}, model=stiffarm.Model.paper())
    # Writing the tendon lengths while reading them: NumPy's borrow checker refuses it.
    with pytest.raises(stiffarm.StiffarmError, match="cannot be written"):
        segment.forward(stiffness, tendon, out={"energy": tendon}, model=stiffarm.Model.paper())
    with pytest.raises(stiffarm.StiffarmError, match="dict"):
        segment.forward(stiffness, tendon, out=[np.zeros((10, 3))], model=stiffarm.Model.paper())


def test_out_arrays_sharing_memory_by_another_route_are_refused():
    # NumPy's borrow flags follow an array's base object, so two arrays made
    # from one buffer slipped through; an energy written over the next row's tendon length
    # then failed as "tendon_length ... got 0".
    segment = paper.hardware_segment()
    stiffness = np.ones((10, 6))
    buffer = bytearray(8 * 11)
    tendon = np.frombuffer(memoryview(buffer), count=10)
    tendon[:] = 20.0
    energy = np.frombuffer(memoryview(buffer), count=10, offset=8)
    with pytest.raises(stiffarm.StiffarmError, match="shares memory with tendon_length"):
        segment.forward(stiffness, tendon, out={"energy": energy}, model=stiffarm.Model.paper())
    shared = bytearray(8 * 10 * 4)
    first = np.frombuffer(memoryview(shared), count=10)
    second = np.frombuffer(memoryview(shared), count=10, offset=8)
    with pytest.raises(stiffarm.StiffarmError, match="shares memory with out"):
        segment.forward(
            stiffness,
            20.0,
            out={"energy": first, "potential": second},
            model=stiffarm.Model.paper(),
        )
    # Apart in one buffer is fine.
    apart = np.frombuffer(memoryview(shared), count=10, offset=80)
    pose = segment.forward(
        stiffness, 20.0, out={"energy": first, "potential": apart}, model=stiffarm.Model.paper()
    )
    np.testing.assert_array_equal(
        first, segment.forward(stiffness, 20.0, model=stiffarm.Model.paper()).energy
    )
    assert pose.potential is apart


def test_an_unaligned_out_array_is_an_error_not_a_panic():
    # C-contiguous but unaligned passed the check and panicked.
    segment = paper.hardware_segment()
    position = np.ndarray((10, 3), np.float64, buffer=bytearray(24 * 10 + 1), offset=1)
    with pytest.raises(stiffarm.StiffarmError, match="aligned"):
        segment.forward(
            np.ones((10, 6)), 20.0, out={"position": position}, model=stiffarm.Model.paper()
        )


def test_out_errors_name_the_dtype():
    segment = paper.hardware_segment()
    for dtype in (np.float32, ">f8"):
        with pytest.raises(stiffarm.StiffarmError, match="dtype"):
            segment.forward(
                np.ones((10, 6)),
                20.0,
                out={"energy": np.zeros(10, dtype)},
                model=stiffarm.Model.paper(),
            )


@pytest.mark.parametrize("options", [{}, EXACT], ids=["paper", "exact"])
@pytest.mark.parametrize("n_segments", [1, 3])
def test_the_vector_lanes_are_the_one_by_one_path_bit_for_bit(n_segments, options):
    """The closed forms (the paper model; the exact modes where no limit binds) run four
    configurations at a time on the vector units; fewer than four rows (and any row the lanes
    leave, such as the exact modes' force search at a limit) take the one-configuration path.
    Every field of every row must be the same bits either way, at the collision limit and with
    a slack tendon too."""
    arm = paper.hardware_arm() if n_segments == 3 else paper.hardware_segment()
    rng = np.random.default_rng(11)
    rows = 41
    stiffness = rng.uniform(0.2, 3.0, (rows, n_segments, 6))
    rest = 31.0 * n_segments
    tendon = rest * rng.uniform(0.6, 1.1, rows)
    stiffness[5] = 1.0  # uniform ring at rest: no bending at all
    tendon[5] = rest
    stiffness[7, 0, 2] = 5e4  # a dominant spring: the lanes leave it to the pivoted solve
    batch = arm.forward(stiffness, tendon, **options)
    assert batch.at_limit.any() and (batch.tendon_force == 0).any()
    for row in range(rows):
        alone = arm.forward(stiffness[row], tendon[row], **options)
        for name in stiffarm.Pose.field_names():
            ours, theirs = np.asarray(getattr(batch, name)[row]), np.asarray(getattr(alone, name))
            assert ours.tobytes() == theirs.tobytes(), (row, name)


@pytest.mark.parametrize(
    "subclass",
    [
        lambda: np.ma.masked_array(np.zeros(3), mask=[True, False, False]),
        lambda: np.matrix(np.zeros((1, 3))),
    ],
    ids=["masked array", "matrix"],
)
def test_out_takes_only_plain_arrays(subclass):
    # A masked array took the value and hid it behind its mask.
    with pytest.raises(stiffarm.StiffarmError, match=r"out\['position'\]: expected a plain"):
        paper.hardware_arm().forward(
            paper.TABLE1["I"], 60.0, out={"position": subclass()}, model=stiffarm.Model.paper()
        )
