"""Broadcasting, dtypes and memory layouts of the vectorised API."""

import pickle

import numpy as np
import pytest
import stiffarm
from stiffarm.paper import FIG3_STIFFNESS, TABLE1

FIELDS_TRAILING = {
    "position": (3,),
    "quaternion": (4,),
    "segment_tips": (3, 3),
    "segment_lengths": (3,),
    "tendon_force": (),
    "energy": (),
    "at_limit": (3,),
    "spring_lengths": (3, 6),
}


def _check_shapes(pose, batch):
    for name, trailing in FIELDS_TRAILING.items():
        assert np.shape(getattr(pose, name)) == batch + trailing, name


def _stack(arm, stiffness, tendon):
    """Reference: one call per configuration, stacked."""
    return [arm.forward(k, t, model=stiffarm.Model.paper()) for k, t in zip(stiffness, tendon)]


def test_single_configuration_shapes(table1_arm):
    pose = table1_arm.forward(TABLE1["I"], 50.0, model=stiffarm.Model.paper())
    _check_shapes(pose, ())
    assert isinstance(pose.tendon_force, np.floating) and isinstance(pose.energy, np.floating)
    assert pose.at_limit.dtype == bool


def test_scalar_tendon_with_batched_stiffness(table1_arm):
    stiffness = np.stack([TABLE1["I"], TABLE1["II"], TABLE1["I"] * 2])
    pose = table1_arm.forward(stiffness, 50.0, model=stiffarm.Model.paper())
    _check_shapes(pose, (3,))
    for j, single in enumerate(_stack(table1_arm, stiffness, [50.0] * 3)):
        np.testing.assert_array_equal(pose.position[j], single.position)


def test_batched_tendon_with_one_stiffness(table1_arm):
    tendon = np.linspace(93, 30, 5)
    pose = table1_arm.forward(TABLE1["II"], tendon, model=stiffarm.Model.paper())
    _check_shapes(pose, (5,))
    for j, t in enumerate(tendon):
        np.testing.assert_array_equal(
            pose.position[j],
            table1_arm.forward(TABLE1["II"], t, model=stiffarm.Model.paper()).position,
        )


def test_two_batch_axes_broadcast(table1_arm):
    stiffness = np.stack([TABLE1["I"], TABLE1["II"]])[:, None]  # (2, 1, 3, 6)
    tendon = np.linspace(90, 35, 4)  # (4,)
    pose = table1_arm.forward(stiffness, tendon, model=stiffarm.Model.paper())
    _check_shapes(pose, (2, 4))
    for i in range(2):
        for j in range(4):
            single = table1_arm.forward(stiffness[i, 0], tendon[j], model=stiffarm.Model.paper())
            np.testing.assert_array_equal(pose.segment_tips[i, j], single.segment_tips)
    frames = table1_arm.frames(stiffness, tendon, model=stiffarm.Model.paper())
    assert frames.shape == (2, 4, 4, 4, 4)
    matrices = table1_arm.equilibrium_matrices(stiffness, tendon, model=stiffarm.Model.paper())
    a, b = matrices.A, matrices.B
    assert a.shape == (2, 4, 3, 2, 2) and b.shape == (2, 4, 3, 2)


def test_one_segment_arm_takes_rings(fig3_arm):
    ring = fig3_arm.forward(FIG3_STIFFNESS, 20.0, model=stiffarm.Model.paper())
    full = fig3_arm.forward(
        FIG3_STIFFNESS[None, :], 20.0, model=stiffarm.Model.paper()
    )  # (1, n_springs): the full form
    assert ring.position.shape == full.position.shape == (3,)
    np.testing.assert_array_equal(ring.position, full.position)
    batch = fig3_arm.forward(
        np.stack([FIG3_STIFFNESS] * 4), 20.0, model=stiffarm.Model.paper()
    )  # (4, n_springs)
    assert batch.position.shape == (4, 3) and batch.segment_lengths.shape == (4, 1)
    one = fig3_arm.forward(
        FIG3_STIFFNESS[None, None, :], [20.0], model=stiffarm.Model.paper()
    )  # a batch of one
    assert one.position.shape == (1, 3)


def test_non_contiguous_float32_and_integer_inputs(table1_arm):
    base = table1_arm.forward(TABLE1["I"], np.array([60.0, 45.0]), model=stiffarm.Model.paper())
    big = np.zeros((6, 2 * 3, 12))
    big[::3, ::2, ::2] = TABLE1["I"]  # strided view of shape (2, 3, 6)
    view = big[::3, ::2, ::2]
    assert not view.flags.c_contiguous
    np.testing.assert_array_equal(
        table1_arm.forward(view, [60.0, 45.0], model=stiffarm.Model.paper()).position, base.position
    )
    fortran = np.asfortranarray(np.stack([TABLE1["I"]] * 2))
    np.testing.assert_array_equal(
        table1_arm.forward(fortran, [60.0, 45.0], model=stiffarm.Model.paper()).position,
        base.position,
    )
    k32 = TABLE1["I"].astype(np.float32)
    pose32 = table1_arm.forward(k32, np.float32(60.0), model=stiffarm.Model.paper())
    np.testing.assert_array_equal(
        pose32.position,
        table1_arm.forward(k32.astype(np.float64), 60.0, model=stiffarm.Model.paper()).position,
    )
    integer = table1_arm.forward(
        np.ones((3, 6), dtype=np.int64) * 2, 60, model=stiffarm.Model.paper()
    )
    np.testing.assert_allclose(integer.position, [0, 0, 60.0], atol=1e-12)
    listed = table1_arm.forward(TABLE1["I"].tolist(), 60.0, model=stiffarm.Model.paper())
    np.testing.assert_array_equal(listed.position, base.position[0])


def test_empty_batch(table1_arm):
    pose = table1_arm.forward(np.zeros((0, 3, 6)), 50.0, model=stiffarm.Model.paper())
    _check_shapes(pose, (0,))
    assert table1_arm.frames(TABLE1["I"], np.zeros((2, 0)), model=stiffarm.Model.paper()).shape == (
        2,
        0,
        4,
        4,
        4,
    )


def test_large_batch_matches_small_calls(fig3_arm):
    rng = np.random.default_rng(0)
    stiffness = rng.uniform(0.5, 2.0, (20000, 6))
    tendon = rng.uniform(12.0, 31.0, 20000)
    pose = fig3_arm.forward(stiffness, tendon, model=stiffarm.Model.paper())
    for j in rng.choice(20000, 25, replace=False):
        single = fig3_arm.forward(stiffness[j], tendon[j], model=stiffarm.Model.paper())
        np.testing.assert_array_equal(pose.position[j], single.position)
        np.testing.assert_array_equal(pose.at_limit[j], single.at_limit)


def test_arm_and_pose_pickle(table1_arm):
    arm = pickle.loads(pickle.dumps(table1_arm))
    assert arm == table1_arm and hash(arm) == hash(table1_arm)
    pose = table1_arm.forward(TABLE1["I"], 50.0, model=stiffarm.Model.paper())
    again = pickle.loads(pickle.dumps(pose))
    np.testing.assert_array_equal(again.position, pose.position)
    np.testing.assert_array_equal(
        arm.forward(TABLE1["I"], 50.0, model=stiffarm.Model.paper()).position, pose.position
    )


def test_per_segment_geometry():
    arm = stiffarm.Arm(2, 4, rest_length=[20.0, 30.0], spring_radius=[4.0, 6.0], plate_radius=7.0)
    np.testing.assert_array_equal(arm.plate_radius, [7.0, 7.0])
    pose = arm.forward(
        np.ones((2, 4)), 50.0, model=stiffarm.Model.paper()
    )  # uniform: each segment keeps its share
    np.testing.assert_allclose(pose.segment_lengths, [20.0, 30.0])
    pose = arm.forward(np.ones((2, 4)), 40.0, model=stiffarm.Model.paper())
    np.testing.assert_allclose(pose.segment_lengths, [15.0, 25.0])
    assert "rest_length=[20.0, 30.0]" in repr(arm)
    with pytest.raises(ValueError):
        arm.rest_length[0] = 1.0  # read-only


def test_gil_is_released_during_a_large_batch(fig3_arm):
    import threading
    import time

    stiffness = np.random.default_rng(1).uniform(0.5, 2.0, (1_000_000, 6))
    tendon = np.full(1_000_000, 20.0)
    fig3_arm.forward(stiffness[:1000], tendon[:1000], model=stiffarm.Model.paper())  # warm up
    window = {}

    def worker():
        window["start"] = time.perf_counter()
        fig3_arm.forward(stiffness, tendon, model=stiffarm.Model.paper())
        window["end"] = time.perf_counter()

    ticks = []
    thread = threading.Thread(target=worker)
    thread.start()
    while thread.is_alive():
        ticks.append(time.perf_counter())
    thread.join()
    start, end = window["start"], window["end"]
    inside = [t for t in ticks if start + 0.2 * (end - start) < t < end - 0.2 * (end - start)]
    # With the GIL held through the Rust call, this thread could not run at all in that window.
    assert len(inside) > 100, (len(inside), end - start)
