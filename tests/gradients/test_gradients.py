"""Analytical gradients (Eq. 19, 25-26 and the whole-arm Jacobian) against finite differences."""

import numpy as np
import pytest
import reference
import stiffarm
from stiffarm.paper import FIG3_STIFFNESS, TABLE1


def _free_inclination_ratio(arm, stiffness, tendon):
    """|s*| / limit of every segment's closed-form tip, from the paper's A and B."""
    matrices = arm.equilibrium_matrices(stiffness, tendon, model=stiffarm.Model.paper())
    a, b = matrices.A, matrices.B
    xi = -np.linalg.solve(a, b[..., None])[..., 0]
    d = arm.forward(stiffness, tendon, model=stiffarm.Model.paper()).segment_lengths
    return np.linalg.norm(xi, axis=-1) / (d * d / (2 * arm.plate_radius))


def _central_jacobian(arm, stiffness, tendon, workspace, lengths="paper"):
    """dP/dk, dq/dk, dP/dl, dq/dl by central differences of forward, step scaled per value."""

    def pose_vector(k, t):
        pose = arm.forward(k, t, model=stiffarm.Model(lengths=lengths, collisions=workspace))
        return np.concatenate([pose.position, pose.quaternion])

    columns = []
    for index in np.ndindex(stiffness.shape):
        h = 1e-6 * stiffness[index]
        up, down = stiffness.copy(), stiffness.copy()
        up[index] += h
        down[index] -= h
        columns.append((pose_vector(up, tendon) - pose_vector(down, tendon)) / (2 * h))
    by_k = np.array(columns).T.reshape((7,) + stiffness.shape)
    h = 1e-6 * tendon
    by_l = (pose_vector(stiffness, tendon + h) - pose_vector(stiffness, tendon - h)) / (2 * h)
    return by_k[:3], by_k[3:], by_l[:3], by_l[3:]


def _assert_close_relative(analytic, numeric, rel=1e-6):
    scale = max(np.abs(numeric).max(), 1e-12)
    assert np.abs(analytic - numeric).max() <= rel * scale, (analytic, numeric)


@pytest.mark.parametrize("seed", range(48))
def test_jacobian_matches_central_differences(seed, random_arm):
    rng = np.random.default_rng(1000 + seed)
    n_segments = 1 + seed % 4
    n_springs = [3, 4, 6, 8][(seed // 4) % 4]
    at_limit = seed % 2 == 1  # alternate: free everywhere, or some segment held by the limit
    for _draw in range(1000):  # bounded: fails, never hangs
        arm, stiffness, tendon = random_arm(
            rng, n_segments, n_springs, plate_factor=(3.0, 8.0) if at_limit else (1.0, 1.0)
        )
        ratio = _free_inclination_ratio(arm, stiffness, tendon)
        if np.any(np.abs(ratio - 1) < 1e-3):
            continue  # on the kink between free and limited: no derivative to compare
        if (ratio > 1).any() == at_limit and (ratio < 1).all() != at_limit:
            break
    else:
        raise AssertionError("no draw met the conditions in 1000 tries")
    jac = arm.jacobian(stiffness, tendon, model=stiffarm.Model.paper())
    assert arm.forward(stiffness, tendon, model=stiffarm.Model.paper()).at_limit.any() == at_limit
    p_k, q_k, p_l, q_l = _central_jacobian(arm, stiffness, tendon, "project")
    _assert_close_relative(jac.position_by_stiffness, p_k)
    _assert_close_relative(jac.quaternion_by_stiffness, q_k)
    _assert_close_relative(jac.position_by_tendon_length, p_l)
    _assert_close_relative(jac.quaternion_by_tendon_length, q_l)
    pose = arm.forward(stiffness, tendon, model=stiffarm.Model.paper())
    np.testing.assert_array_equal(jac.position, pose.position)
    np.testing.assert_array_equal(jac.quaternion, pose.quaternion)


@pytest.mark.parametrize("seed", range(6))
def test_jacobian_without_plate_limit(seed, random_arm):
    rng = np.random.default_rng(2000 + seed)
    for _draw in range(1000):  # draw until every closed-form tip is a pose well inside |xi| < d
        arm, stiffness, tendon = random_arm(rng, plate_factor=(3.0, 8.0))
        matrices = arm.equilibrium_matrices(stiffness, tendon, model=stiffarm.Model.paper())
        a, b = matrices.A, matrices.B
        xi = -np.linalg.solve(a, b[..., None])[..., 0]
        pose = arm.forward(stiffness, tendon, model=stiffarm.Model.paper())
        d = pose.segment_lengths
        # ... and every spring keeps a positive length without the plates.
        if np.all(np.linalg.norm(xi, axis=-1) < 0.9 * d) and not pose.at_limit.any():
            try:
                arm.forward(
                    stiffness, tendon, model=stiffarm.Model(lengths="paper", collisions="none")
                )
            except stiffarm.NoPoseError:
                continue
            break
    else:
        raise AssertionError("no draw met the conditions in 1000 tries")
    jac = arm.jacobian(stiffness, tendon, model=stiffarm.Model(lengths="paper", collisions="none"))
    p_k, _, p_l, _ = _central_jacobian(arm, stiffness, tendon, "none")
    _assert_close_relative(jac.position_by_stiffness, p_k)
    _assert_close_relative(jac.position_by_tendon_length, p_l)


@pytest.mark.parametrize(
    "lengths, workspace", [("paper", "exact"), ("exact", "none"), ("exact", "exact")]
)
@pytest.mark.parametrize("seed", range(8))
def test_jacobian_of_the_exact_modes(seed, lengths, workspace, random_arm):
    rng = np.random.default_rng(2500 + seed)
    for _draw in range(1000):  # bounded: fails, never hangs
        arm, stiffness, tendon = random_arm(rng, plate_factor=(1.0, 5.0))
        try:
            arm.jacobian(
                stiffness, tendon, model=stiffarm.Model(lengths=lengths, collisions=workspace)
            )
        except (ValueError, NotImplementedError):
            continue  # no pose without plates, or the whole-arm program (no Jacobian yet)
        ratio = _free_inclination_ratio(arm, stiffness, tendon)
        if np.all(np.abs(ratio - 1) > 1e-2):
            break
    else:
        raise AssertionError("no draw met the conditions in 1000 tries")
    jac = arm.jacobian(
        stiffness, tendon, model=stiffarm.Model(lengths=lengths, collisions=workspace)
    )
    p_k, q_k, p_l, q_l = _central_jacobian(arm, stiffness, tendon, workspace, lengths)
    _assert_close_relative(jac.position_by_stiffness, p_k)
    _assert_close_relative(jac.quaternion_by_stiffness, q_k)
    _assert_close_relative(jac.position_by_tendon_length, p_l)


@pytest.mark.parametrize("seed", range(10))
def test_energy_is_stationary_in_the_tip_at_equilibrium(seed, random_arm):
    """Eq. 7 (the reference's full energy) has zero gradient in each free segment's tip."""
    rng = np.random.default_rng(3000 + seed)
    arm, stiffness, tendon = random_arm(rng, plate_factor=(1.0, 1.0))
    pose = arm.forward(stiffness, tendon, model=stiffarm.Model.paper())
    frames = arm.frames(stiffness, tendon, model=stiffarm.Model.paper())
    for i in range(arm.n_segments):
        if pose.at_limit[i]:
            continue
        d = pose.segment_lengths[i]
        xi = np.linalg.solve(frames[i], frames[i + 1])[:2, 3]
        energy = lambda x: reference.segment_energy(
            reference.tip_from_xi(x, d), stiffness[i], arm.rest_length[i], arm.spring_radius[i]
        )
        h = 1e-5 * d
        gradient = [(energy(xi + h * e) - energy(xi - h * e)) / (2 * h) for e in np.eye(2)]
        # Compared with the energy's own scale per mm of tip motion.
        scale = np.sum(stiffness[i]) * (arm.rest_length[i] - d) * arm.spring_radius[i] / d + 1e-9
        assert np.abs(gradient).max() < 1e-7 * scale


@pytest.mark.parametrize("seed", range(10))
def test_tip_sensitivity_is_eq26_and_matches_finite_differences(seed, random_arm):
    rng = np.random.default_rng(4000 + seed)
    for _draw in range(1000):  # draw away from the kink between free and limited
        arm, stiffness, tendon = random_arm(
            rng, n_segments=1, plate_factor=(1.0, 1.0) if seed < 5 else (3.0, 8.0)
        )
        if np.all(np.abs(_free_inclination_ratio(arm, stiffness, tendon) - 1) > 1e-3):
            break
    else:
        raise AssertionError("no draw met the conditions in 1000 tries")
    sensitivity = arm.tip_sensitivity(stiffness, tendon, model=stiffarm.Model.paper())
    pose = arm.forward(stiffness, tendon, model=stiffarm.Model.paper())
    if not pose.at_limit[0]:
        a = arm.equilibrium_matrices(stiffness, tendon, model=stiffarm.Model.paper()).A
        m = arm.control_matrix(stiffness, tendon, model=stiffarm.Model.paper())
        np.testing.assert_allclose(sensitivity, -np.linalg.solve(a, m), rtol=1e-10, atol=1e-14)
    # One segment: its length is the tendon, so the tip's xi is the position's x, y.
    p_k, _, _, _ = _central_jacobian(arm, stiffness, tendon, "project")
    _assert_close_relative(sensitivity[0], p_k[:2, 0])


def test_control_matrix_definition_and_rank(table1_arm):
    tendon = np.linspace(90.0, 30.0, 13)
    stiffness = TABLE1["I"]
    m = table1_arm.control_matrix(stiffness, tendon, model=stiffarm.Model.paper())
    pose = table1_arm.forward(stiffness, tendon, model=stiffarm.Model.paper())
    frames = table1_arm.frames(stiffness, tendon, model=stiffarm.Model.paper())
    theta = table1_arm.spring_angles[0]  # every ring has the default angles
    e = np.stack([np.cos(theta), np.sin(theta)])  # (2, n_springs)
    for j in range(len(tendon)):
        for i in range(3):
            xi = np.linalg.solve(frames[j, i], frames[j, i + 1])[:2, 3]
            d = pose.segment_lengths[j, i]
            c = d * (31.0 - d) / (2 * 25.0)
            np.testing.assert_allclose(m[j, i], e * (xi @ e + c), rtol=1e-12, atol=1e-12)
            assert np.linalg.matrix_rank(m[j, i]) == 2  # compressed: full row rank
    # A slack tendon leaves every segment at its rest length: no bending authority.
    assert np.all(table1_arm.control_matrix(stiffness, 93.0, model=stiffarm.Model.paper()) == 0.0)
    assert np.all(
        table1_arm.jacobian(stiffness, 100.0, model=stiffarm.Model.paper()).position_by_stiffness
        == 0.0
    )


@pytest.mark.parametrize("seed", range(8))
def test_full_row_rank_of_m_for_random_compressed_segments(seed, random_arm):
    rng = np.random.default_rng(5000 + seed)
    arm, stiffness, tendon = random_arm(rng)
    m = arm.control_matrix(stiffness, tendon, model=stiffarm.Model.paper())
    singular = np.linalg.svd(m, compute_uv=False)
    assert np.all(singular[..., -1] > 1e-8 * singular[..., 0])


@pytest.mark.parametrize("seed", range(8))
def test_scaling_every_stiffness_is_a_null_direction_of_the_jacobian(seed, random_arm):
    rng = np.random.default_rng(6000 + seed)
    arm, stiffness, tendon = random_arm(rng, plate_factor=(1.0, 8.0))
    jac = arm.jacobian(stiffness, tendon, model=stiffarm.Model.paper())
    contracted = np.einsum("rnv,nv->r", jac.position_by_stiffness, stiffness)
    assert np.abs(contracted).max() < 1e-10 * max(np.abs(jac.position_by_stiffness).max(), 1.0)
    q_contracted = np.einsum("rnv,nv->r", jac.quaternion_by_stiffness, stiffness)
    assert np.abs(q_contracted).max() < 1e-12


def test_jacobian_broadcasts(table1_arm, fig3_arm):
    stiffness = np.stack([TABLE1["I"], TABLE1["II"]])[:, None]
    tendon = np.linspace(80.0, 40.0, 3)
    jac = table1_arm.jacobian(stiffness, tendon, model=stiffarm.Model.paper())
    assert jac.position_by_stiffness.shape == (
        2,
        3,
        3,
        3,
        6,
    ) and jac.position_by_tendon_length.shape == (2, 3, 3)
    assert jac.quaternion_by_stiffness.shape == (2, 3, 4, 3, 6)
    single = table1_arm.jacobian(TABLE1["II"], tendon[2], model=stiffarm.Model.paper())
    np.testing.assert_array_equal(jac.position_by_stiffness[1, 2], single.position_by_stiffness)
    assert table1_arm.control_matrix(stiffness, tendon, model=stiffarm.Model.paper()).shape == (
        2,
        3,
        3,
        2,
        6,
    )
    assert table1_arm.tip_sensitivity(stiffness, tendon, model=stiffarm.Model.paper()).shape == (
        2,
        3,
        3,
        2,
        6,
    )
    one = fig3_arm.jacobian(FIG3_STIFFNESS, [20.0, 15.0], model=stiffarm.Model.paper())
    assert one.position_by_stiffness.shape == (2, 3, 1, 6)


def _central_differences(arm, stiffness, tendon, **mode):
    """Central differences of position, quaternion and tendon force by every stiffness and the
    tendon, shaped like the Jacobian's fields."""

    def outputs(k, l):
        pose = arm.forward(k, l, **mode)
        return np.concatenate([pose.position, pose.quaternion, [pose.tendon_force]])

    by_k = np.zeros((8,) + stiffness.shape)
    for index in np.ndindex(stiffness.shape):
        h = 1e-6 * stiffness[index]
        up, down = stiffness.copy(), stiffness.copy()
        up[index] += h
        down[index] -= h
        by_k[(slice(None),) + index] = (outputs(up, tendon) - outputs(down, tendon)) / (2 * h)
    h = 1e-6 * tendon
    by_l = (outputs(stiffness, tendon + h) - outputs(stiffness, tendon - h)) / (2 * h)
    return by_k, by_l


@pytest.mark.parametrize("n_segments", [1, 2, 3, 4])
def test_exact_mode_jacobian_with_limits_binding(n_segments, random_arm):
    # With Model.exact() where plate limits bind (the whole-arm
    # problem): implicit differentiation of every segment's axial balance, against central
    # differences of forward. Small plates so that the limits bind early.
    rng = np.random.default_rng(40 + n_segments)
    checked = 0
    for _ in range(400):
        arm, stiffness, tendon = random_arm(
            rng, n_segments=n_segments, plate_factor=(1.0, 1.5), layout=bool(rng.integers(2))
        )
        mode = dict(model=stiffarm.Model.exact())
        pose = arm.forward(stiffness, tendon, **mode)
        sine = np.linalg.norm(_local_bending(arm, stiffness, tendon, mode), axis=-1)
        bound = np.minimum(pose.segment_lengths / (2 * arm.plate_radius), 1.0)
        if not pose.at_limit.any() or np.any(sine > 0.95) or np.any(pose.segment_lengths < 1e-3):
            continue
        # FD straddles a kink where a limit is about to (de)activate: keep clear of it.
        if np.any(~pose.at_limit & (sine > 0.999 * bound)):
            continue
        jac = arm.jacobian(stiffness, tendon, **mode)
        by_k, by_l = _central_differences(arm, stiffness, tendon, **mode)
        analytic_k = np.concatenate(
            [
                jac.position_by_stiffness,
                jac.quaternion_by_stiffness,
                jac.tendon_force_by_stiffness[None],
            ]
        )
        analytic_l = np.concatenate(
            [
                jac.position_by_tendon_length,
                jac.quaternion_by_tendon_length,
                [jac.tendon_force_by_tendon_length],
            ]
        )
        scale = np.abs(by_k[:7]).max()
        np.testing.assert_allclose(analytic_k[:7], by_k[:7], atol=2e-6 * scale)
        np.testing.assert_allclose(analytic_k[7], by_k[7], atol=2e-6 * np.abs(by_k[7]).max())
        np.testing.assert_allclose(analytic_l, by_l, atol=2e-6 * np.abs(by_l).max())
        checked += 1
        if checked == 3:
            break
    assert checked == 3


def _local_bending(arm, stiffness, tendon, mode):
    """Each segment's s = xi / d in its own frame (chord direction), from the frames."""
    frames = arm.frames(stiffness, tendon, **mode)
    s = []
    for i in range(arm.n_segments):
        local = np.linalg.solve(frames[i], frames[i + 1])
        chord = local[:3, 3] - local[:3, 2] * arm.plate_thickness[i]
        s.append(chord[:2] / max(np.linalg.norm(chord), 1e-300))
    return np.array(s)


def test_gradient_functions_validate_like_forward(table1_arm):
    bad = TABLE1["I"].copy()
    bad[1, 1] = -1.0
    for function in (
        table1_arm.jacobian,
        table1_arm.control_matrix,
        table1_arm.control_matrix_derivative,
        table1_arm.tip_sensitivity,
    ):
        with pytest.raises(ValueError, match="stiffness at segment 2, spring 2"):
            function(bad, 50.0)
        # The options are one Model now: what is not one is refused by name, like forward's.
        with pytest.raises(stiffarm.InvalidOptionError, match="model: expected a stiffarm.Model"):
            function(TABLE1["I"], 50.0, model="exact")


def test_tip_sensitivity_of_closed_segments_is_zero_not_nan(table1_arm):
    # A segment closed by the tendon (lengths and workspace 'exact') gave NaN.
    sensitivity = table1_arm.tip_sensitivity(TABLE1["II"], 10.0, model=stiffarm.Model.exact())
    pose = table1_arm.forward(TABLE1["II"], 10.0, model=stiffarm.Model.exact())
    assert np.all(np.isfinite(sensitivity))
    closed = pose.segment_lengths == 0
    assert closed.any() and np.all(sensitivity[closed] == 0)
