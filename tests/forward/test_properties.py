"""Property-based tests of the Python API (hypothesis): random geometry, stiffness, tendon
lengths and batch shapes."""

import numpy as np
import stiffarm
from hypothesis import assume, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

MODES = [
    dict(model=stiffarm.Model.paper()),
    dict(model=stiffarm.Model(lengths="paper", collisions="exact")),
    dict(model=stiffarm.Model(lengths="exact", collisions="exact")),
    dict(model=stiffarm.Model(lengths="paper", collisions="none")),
]


@st.composite
def arms(draw):
    n_segments = draw(st.integers(1, 4))
    n_springs = draw(st.sampled_from([3, 4, 5, 6, 8, 12]))
    rest = draw(arrays(float, n_segments, elements=st.floats(5.0, 40.0)))
    radius = draw(arrays(float, n_segments, elements=st.floats(2.0, 30.0)))
    factor = draw(arrays(float, n_segments, elements=st.floats(1.0, 4.0)))
    return stiffarm.Arm(n_segments, n_springs, rest, radius, radius * factor)


@st.composite
def configurations(draw):
    arm = draw(arms())
    batch = draw(st.lists(st.integers(0, 3), max_size=2).map(tuple))
    stiffness = draw(
        arrays(float, batch + (arm.n_segments, arm.n_springs), elements=st.floats(0.2, 3.0))
    )
    share = draw(arrays(float, batch, elements=st.floats(0.3, 1.2)))
    return arm, stiffness, share * arm.rest_length.sum()


@given(configurations(), st.sampled_from(MODES))
def test_forward_returns_finite_results_or_a_value_error(config, modes):
    arm, stiffness, tendon = config
    try:
        pose = arm.forward(stiffness, tendon, **modes)
    except ValueError as error:
        assert str(error)  # a message, never an empty error
        return
    batch = np.shape(tendon)
    assert pose.position.shape == batch + (3,)
    for field in (pose[name] for name in pose.keys()):
        assert np.all(np.isfinite(field))
    taut = tendon < arm.rest_length.sum()
    np.testing.assert_allclose(
        pose.segment_lengths.sum(axis=-1)[taut], np.asarray(tendon)[taut], rtol=1e-9
    )


@given(
    st.integers(1, 3),
    st.sampled_from([3, 4, 6]),
    st.lists(
        st.sampled_from([np.nan, np.inf, -np.inf, -1.0, 0.0, 1e-300, 1e-100, 1e100, 1e300, 2.0]),
        min_size=1,
        max_size=30,
    ),
    st.sampled_from([np.nan, np.inf, -5.0, 0.0, 1e-9, 20.0, 1e9]),
)
def test_awkward_values_never_crash(n_segments, n_springs, values, tendon):
    arm = stiffarm.Arm(n_segments, n_springs, 20.0, 5.0, 8.0)
    size = n_segments * n_springs
    stiffness = np.resize(np.array(values), size).reshape(n_segments, n_springs)
    for modes in MODES:
        try:
            pose = arm.forward(stiffness, tendon, **modes)
        except ValueError:
            continue
        assert all(np.all(np.isfinite(field)) for field in (pose[name] for name in pose.keys()))


@given(configurations(), st.floats(0.1, 10.0), st.sampled_from(MODES[:3]))
def test_rolls_and_scales(config, factor, modes):
    arm, stiffness, tendon = config
    try:
        pose = arm.forward(stiffness, tendon, **modes)
    except ValueError:
        assume(False)
    assume(pose.position.size > 0)
    rolled = arm.forward(np.roll(stiffness, 1, axis=-1), tendon, **modes)
    angle = 2 * np.pi / arm.n_springs
    turn = np.array(
        [[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]]
    )
    scale = 1 + np.abs(pose.position).max()
    np.testing.assert_allclose(rolled.position, pose.position @ turn.T, atol=1e-7 * scale)
    scaled = arm.forward(stiffness * factor, tendon, **modes)
    np.testing.assert_allclose(scaled.position, pose.position, atol=1e-7 * scale)
    np.testing.assert_allclose(
        scaled.tendon_force, factor * pose.tendon_force, rtol=1e-7, atol=1e-9
    )


@given(configurations(), st.floats(-1, 1), st.floats(-1, 1))
def test_exact_bending_is_minimal_against_perturbations(config, dx, dy):
    arm, stiffness, tendon = config
    stiffness, tendon = (
        stiffness.reshape(-1, arm.n_segments, arm.n_springs)[:1],
        np.ravel(tendon)[:1],
    )
    assume(stiffness.shape[0] == 1)
    try:
        pose = arm.forward(
            stiffness, tendon, model=stiffarm.Model(lengths="paper", collisions="exact")
        )
    except ValueError:
        assume(False)
    frames = arm.frames(
        stiffness, tendon, model=stiffarm.Model(lengths="paper", collisions="exact")
    )[0]
    for i in range(arm.n_segments):
        d = pose.segment_lengths[0, i]
        xi = np.linalg.solve(frames[i], frames[i + 1])[:2, 3]
        if np.hypot(*xi) > 0.95 * d:
            continue  # near a full fold (possible where d > 2 R_o) z is ill-conditioned
        limit = min(d * d / (2 * arm.plate_radius[i]), d)
        best = arm.energy_landscape(stiffness[0, i], i, d, xi[0], xi[1])
        other = xi + 0.05 * limit * np.array([dx, dy])
        if np.hypot(*other) > limit:
            other *= limit / np.hypot(*other) * (1 - 1e-12)
        assume(np.hypot(*other) < d)
        worse = arm.energy_landscape(stiffness[0, i], i, d, other[0], other[1])
        assert worse >= best - 1e-9 * (1 + best)


@given(
    arrays(float, 6, elements=st.floats(0.3, 1.2)),
    st.floats(-1, 1),
    st.floats(-1, 1),
    st.floats(4.0, 9.0),
    st.floats(1e-3, 0.5),
    st.sampled_from(["qp", "pinv", "lyapunov"]),
    st.one_of(st.none(), st.floats(0.01, 2.0)),
)
def test_every_controller_step_respects_the_bounds(k, x, y, z, dt, method, rate_limit):
    segment = stiffarm.paper.control_segment()
    ctrl = stiffarm.StiffnessController(
        segment,
        0.3,
        1.2,
        method=method,
        rate_limit=rate_limit,
        uniformity=0.5,
        model=stiffarm.Model.paper(),
    )
    try:
        kdot = ctrl.rate(k, [x, y, z], dt=dt)[0]
    except ValueError:
        return
    assert np.all(np.isfinite(kdot))
    nxt = k + dt * kdot
    assert nxt.min() >= 0.3 * (1 - 1e-12) and nxt.max() <= 1.2 * (1 + 1e-12)
    if rate_limit is not None:
        assert np.abs(kdot).max() <= rate_limit * (1 + 1e-12)


@given(configurations())
def test_jacobian_matches_central_differences_on_random_draws(config):
    arm, stiffness, tendon = config
    stiffness = stiffness.reshape(-1, arm.n_segments, arm.n_springs)
    tendon = np.ravel(tendon)
    assume(stiffness.shape[0] >= 1)
    k, t = stiffness[0], float(tendon[0])
    try:
        jac = arm.jacobian(k, t, model=stiffarm.Model.paper())
        base = arm.forward(k, t, model=stiffarm.Model.paper())
    except ValueError:
        assume(False)
    frames = arm.frames(k, t, model=stiffarm.Model.paper())
    for i in range(arm.n_segments):  # away from a full fold, where z is ill-conditioned
        local = np.linalg.solve(frames[i], frames[i + 1])[:3, 3]
        assume(np.hypot(*local[:2]) < 0.95 * np.linalg.norm(local))
    index = (0, 0)
    h = 1e-6 * k[index]
    up, down = k.copy(), k.copy()
    up[index] += h
    down[index] -= h
    a, b = (
        arm.forward(up, t, model=stiffarm.Model.paper()),
        arm.forward(down, t, model=stiffarm.Model.paper()),
    )
    assume(np.array_equal(a.at_limit, base.at_limit) and np.array_equal(b.at_limit, base.at_limit))
    fd = (a.position - b.position) / (2 * h)
    scale = max(np.abs(jac.position_by_stiffness).max(), 1e-9)
    roundoff = 10 * np.finfo(float).eps * np.abs(base.position).max() / h  # the FD's own noise
    np.testing.assert_allclose(
        jac.position_by_stiffness[:, 0, 0], fd, atol=max(1e-5 * scale, roundoff)
    )
