"""Second derivatives against central differences of the quantities they
differentiate: ``dM/dK`` of :meth:`Arm.control_matrix`."""

import numpy as np
import pytest
import stiffarm

MODES = [
    ("paper", "project"),
    ("paper", "exact"),
    ("paper", "none"),
    ("exact", "exact"),
    ("exact", "none"),
]


def _central_control_matrix_derivative(arm, stiffness, tendon, lengths, workspace):
    """``d M_i / d k_{i,w}`` by central differences of ``control_matrix``, ``(n, 2, m, m)``."""
    n, m = stiffness.shape
    out = np.empty((n, 2, m, m))
    for i in range(n):
        for w in range(m):
            h = 1e-6 * stiffness[i, w]
            up, down = stiffness.copy(), stiffness.copy()
            up[i, w] += h
            down[i, w] -= h
            hi = arm.control_matrix(
                up, tendon, model=stiffarm.Model(lengths=lengths, collisions=workspace)
            )[i]
            lo = arm.control_matrix(
                down, tendon, model=stiffarm.Model(lengths=lengths, collisions=workspace)
            )[i]
            out[i, :, :, w] = (hi - lo) / (2 * h)
    return out


def _assert_entrywise_close(analytic, numeric):
    """Within 1e-6 of the largest entry everywhere, and entries above a thousandth of it each to
    1e-4 of their own size (a small cross-segment entry cannot hide under the largest one; the
    central differences' own error bounds how tight that can be)."""
    scale = max(np.abs(numeric).max(), 1e-12)
    assert np.abs(analytic - numeric).max() <= 1e-6 * scale
    large = np.abs(numeric) > 1e-3 * scale
    relative = np.abs(analytic - numeric)[large] / np.abs(numeric)[large]
    assert relative.max(initial=0.0) <= 1e-4, relative.max()


def _state(arm, stiffness, tendon, lengths, workspace, rng):
    """Whether a plate limit holds a segment, and whether the pose is near the kink between
    free and limited (where the derivative jumps and central differences may straddle it):
    some nearby ring, 1e-4 away, switches a segment's limit on or off."""
    at_limit = arm.forward(
        stiffness, tendon, model=stiffarm.Model(lengths=lengths, collisions=workspace)
    ).at_limit
    nearby = stiffness * (1.0 + 1e-4 * rng.choice([-1.0, 1.0], (8,) + stiffness.shape))
    switched = (
        arm.forward(
            nearby, tendon, model=stiffarm.Model(lengths=lengths, collisions=workspace)
        ).at_limit
        != at_limit
    )
    return bool(at_limit.any()), bool(switched.any())


@pytest.mark.parametrize("lengths, workspace", MODES)
@pytest.mark.parametrize("seed", range(6))
def test_control_matrix_derivative_matches_central_differences(
    seed, lengths, workspace, random_arm
):
    rng = np.random.default_rng(7000 + seed)
    at_limit = seed % 2 == 1 and workspace != "none"
    for _ in range(200):
        arm, stiffness, tendon = random_arm(
            rng, 1 + seed % 3, None, plate_factor=(3.0, 8.0) if at_limit else (1.0, 1.0)
        )
        try:
            limited, on_kink = _state(arm, stiffness, tendon, lengths, workspace, rng)
        except ValueError:
            continue  # no pose in this mode (collisions="none" beyond the closed form)
        if limited == at_limit and not on_kink:
            break
    else:  # pragma: no cover
        pytest.fail("no suitable random arm")
    analytic = arm.control_matrix_derivative(
        stiffness, tendon, model=stiffarm.Model(lengths=lengths, collisions=workspace)
    )
    assert analytic.shape == stiffness.shape[:1] + (2,) + stiffness.shape[1:] * 2
    numeric = _central_control_matrix_derivative(arm, stiffness, tendon, lengths, workspace)
    _assert_entrywise_close(analytic, numeric)


def test_control_matrix_derivative_broadcasts_and_is_zero_when_slack(table1_arm):
    k = np.stack([np.ones((3, 6)), 1.0 + 0.5 * np.eye(3, 6)])
    both = table1_arm.control_matrix_derivative(k, [60.0, 50.0], model=stiffarm.Model.paper())
    assert both.shape == (2, 3, 2, 6, 6)
    np.testing.assert_array_equal(
        both[1], table1_arm.control_matrix_derivative(k[1], 50.0, model=stiffarm.Model.paper())
    )
    # A slack tendon: the segments rest straight at l0 whatever the stiffness, M = 0 stays 0.
    slack = table1_arm.control_matrix_derivative(k[1], 100.0, model=stiffarm.Model.paper())
    np.testing.assert_array_equal(slack, np.zeros_like(slack))


def _central_hessian(arm, stiffness, tendon, workspace, lengths="paper"):
    """``d2P/dtheta2`` by central differences of the analytic ``jacobian``, theta = (every k
    segment-major, l_t): ``(3, N + 1, N + 1)``."""

    def gradient(k, t):
        jac = arm.jacobian(k, t, model=stiffarm.Model(lengths=lengths, collisions=workspace))
        return np.concatenate(
            [jac.position_by_stiffness.reshape(3, -1), jac.position_by_tendon_length[:, None]],
            axis=1,
        )

    columns = []
    for index in np.ndindex(stiffness.shape):
        h = 1e-6 * stiffness[index]
        up, down = stiffness.copy(), stiffness.copy()
        up[index] += h
        down[index] -= h
        columns.append((gradient(up, tendon) - gradient(down, tendon)) / (2 * h))
    h = 1e-6 * tendon
    columns.append((gradient(stiffness, tendon + h) - gradient(stiffness, tendon - h)) / (2 * h))
    return np.stack(columns, axis=-1)


@pytest.mark.parametrize(
    "lengths, workspace",
    [("paper", "project"), ("paper", "none"), ("exact", "exact"), ("exact", "none")],
)
@pytest.mark.parametrize("seed", range(8))
def test_hessian_matches_central_differences_of_the_jacobian(seed, lengths, workspace, random_arm):
    import stiffarm

    rng = np.random.default_rng(9100 + seed)
    at_limit = seed % 2 == 1 and workspace != "none"
    for _ in range(200):
        arm, stiffness, tendon = random_arm(
            rng, 1 + seed % 3, None, plate_factor=(3.0, 8.0) if at_limit else (1.0, 1.0),
            layout=seed % 4 >= 2,
        )  # fmt: skip
        if lengths == "exact" and seed % 4 == 1:  # the exact model takes stiffening springs too
            arm = stiffarm.Arm(
                arm.n_segments, arm.n_springs, arm.rest_length, arm.spring_radius,
                arm.plate_radius, spring_law=stiffarm.SpringLaw.polynomial([0.04, 0.003]),
            )  # fmt: skip
        try:
            limited, on_kink = _state(arm, stiffness, tendon, lengths, workspace, rng)
        except ValueError:
            continue
        if limited == at_limit and not on_kink:
            break
    else:  # pragma: no cover
        pytest.fail("no suitable random arm")
    result = arm.hessian(
        stiffness, tendon, model=stiffarm.Model(lengths=lengths, collisions=workspace)
    )
    n = stiffness.size
    analytic = np.zeros((3, n + 1, n + 1))
    analytic[:, :n, :n] = result.position_by_stiffness_stiffness
    cross = result.position_by_stiffness_tendon_length.reshape(3, n)
    analytic[:, :n, n] = analytic[:, n, :n] = cross
    analytic[:, n, n] = result.position_by_tendon_length_tendon_length
    numeric = _central_hessian(arm, stiffness, tendon, workspace, lengths)
    _assert_entrywise_close(analytic, numeric)
    jac = arm.jacobian(
        stiffness, tendon, model=stiffarm.Model(lengths=lengths, collisions=workspace)
    )
    np.testing.assert_allclose(result.position_by_stiffness, jac.position_by_stiffness, atol=1e-12)
    np.testing.assert_allclose(result.position, jac.position, atol=1e-12)


def test_the_hessian_undoes_the_gradient_along_the_stiffness(table1_arm):
    # A common factor moves nothing: J(k) k = 0 for every k, so (d/dk)(J k) = H k + J = 0.
    k = np.array(
        [[1.62, 1.60, 1.60, 0.58, 0.52, 0.52], [2.08, 1.83, 2.35, 1.94, 2.19, 1.86],
         [1.02, 1.37, 1.41, 1.42, 1.41, 1.27]]
    )  # fmt: skip
    for tendon in (80.0, 50.0, 30.0):  # free, and with segments on the plate limit
        result = table1_arm.hessian(k, tendon, model=stiffarm.Model.paper())
        undone = result.position_by_stiffness_stiffness @ k.reshape(-1)
        gradient = result.position_by_stiffness.reshape(3, -1)
        np.testing.assert_allclose(undone, -gradient, atol=1e-9 * np.abs(gradient).max())
        # ... and d/dl_t (J k) = 0: the cross terms are orthogonal to the stiffness.
        cross = result.position_by_stiffness_tendon_length.reshape(3, -1) @ k.reshape(-1)
        np.testing.assert_allclose(cross, 0.0, atol=1e-9 * np.abs(gradient).max())
    symmetric = result.position_by_stiffness_stiffness
    np.testing.assert_array_equal(symmetric, np.swapaxes(symmetric, -1, -2))


def test_the_hessian_broadcasts_and_refuses_the_paper_lengths_on_the_exact_disc(table1_arm):
    import stiffarm

    k = 1.0 + 0.3 * np.random.default_rng(0).random((4, 3, 6))
    batch = table1_arm.hessian(k, 55.0, model=stiffarm.Model.paper())
    assert batch.position_by_stiffness_stiffness.shape == (4, 3, 18, 18)
    assert batch.position_by_stiffness.shape == (4, 3, 3, 6)
    one = table1_arm.hessian(k[2], 55.0, model=stiffarm.Model.paper())
    np.testing.assert_array_equal(
        batch.position_by_stiffness_stiffness[2], one.position_by_stiffness_stiffness
    )
    assert "Hessian(batch 4)" in repr(batch) and len(repr(batch)) < 2000
    with pytest.raises(stiffarm.InvalidOptionError, match="'project' or 'none'") as error:
        table1_arm.hessian(k, 55.0, model=stiffarm.Model(lengths="paper", collisions="exact"))
    assert error.value.argument == "model"  # a combination the Hessian is not built for
    # The exact model's, batched the same way.
    exact = table1_arm.hessian(k, 55.0, model=stiffarm.Model.exact())
    np.testing.assert_array_equal(
        exact.position_by_stiffness_stiffness[2],
        table1_arm.hessian(
            k[2], 55.0, model=stiffarm.Model.exact()
        ).position_by_stiffness_stiffness,
    )
    slack = table1_arm.hessian(k[0], 100.0, model=stiffarm.Model.paper())
    assert not np.any(slack.position_by_stiffness_stiffness)


def test_a_segment_folded_flat_has_no_hessian():
    import stiffarm

    # Plates smaller than half the segment let it fold flat (|s| = 1), where
    # rounding made 1 - |s|^2 negative and every entry came back NaN instead of an error.
    folded = stiffarm.Arm(1, 6, 40.0, 2.0, 2.0)
    ring = [5.0, 0.1, 0.1, 0.1, 0.1, 0.1]
    with pytest.raises(stiffarm.NotDifferentiableError, match="folded flat"):
        folded.jacobian(ring, 35.0, model=stiffarm.Model.paper())
    with pytest.raises(stiffarm.NotDifferentiableError, match="folded flat"):
        folded.hessian(ring, 35.0, model=stiffarm.Model.paper())
    middle = stiffarm.Arm(3, 6, [20.0, 40.0, 20.0], 2.0, 2.0)
    rings = np.ones((3, 6))
    rings[1] = ring
    assert middle.forward(rings, 60.0, model=stiffarm.Model.paper()).at_limit.tolist() == [
        False,
        True,
        False,
    ]
    with pytest.raises(stiffarm.NotDifferentiableError, match="segment 2"):
        middle.hessian(rings, 60.0, model=stiffarm.Model.paper())


def _central_tip_stiffness_jacobian(arm, stiffness, tendon, hold):
    """``dK_tip / dk`` by central differences of ``tip_stiffness``, ``(3, 3, n, m)``. The step is
    1e-4 of each stiffness: ``K_tip`` inverts a compliance whose axial eigenvalue is about 1e-4
    of the others with the tendon's length held, so smaller steps amplify the solver's last
    digits (1e-6 steps: 2e-6 apart, 1e-4: 1.5e-8, 1e-3: the truncation, 6e-7)."""
    out = np.empty((3, 3) + stiffness.shape)
    for index in np.ndindex(stiffness.shape):
        h = 1e-4 * stiffness[index]
        up, down = stiffness.copy(), stiffness.copy()
        up[index] += h
        down[index] -= h
        difference = arm.tip_stiffness(up, tendon, hold=hold) - arm.tip_stiffness(
            down, tendon, hold=hold
        )
        out[(slice(None), slice(None)) + index] = difference / (2 * h)
    return out


# (segments, on the plate limit, hold, spring law, uneven rings and thick plates): one segment on
# its limit has two free motions only, and one taut segment with its tendon's length held none
# axially (no K_tip).
TIP_CASES = [
    (1, False, "force", None, False),
    (1, False, "force", "stiffening", True),
    (2, False, "length", None, True),
    (2, True, "length", "stiffening", False),
    (3, False, "length", "table", False),
    (3, True, "length", None, True),
    (2, True, "force", "table", True),
    (3, True, "force", "stiffening", False),
]


@pytest.mark.parametrize("case", range(len(TIP_CASES)))
def test_tip_stiffness_jacobian_matches_central_differences(case, random_arm):
    import stiffarm

    rng = np.random.default_rng(7200 + case)
    n_segments, at_limit, hold, law_kind, layout = TIP_CASES[case]
    law = {
        None: None,
        "stiffening": stiffarm.SpringLaw.polynomial([0.04, 0.003]),
        "table": stiffarm.SpringLaw.table([-3.0, 0.0, 2.0, 5.0, 9.0], [-2.5, 0.0, 2.3, 6.5, 14.0]),
    }[law_kind]
    for _ in range(200):
        arm, stiffness, tendon = random_arm(
            rng, n_segments, 6, plate_factor=(3.0, 8.0) if at_limit else (1.0, 1.0),
            layout=layout,
        )  # fmt: skip
        if law is not None:
            arm = stiffarm.Arm(
                arm.n_segments, 6, arm.rest_length, arm.spring_radius, arm.plate_radius,
                spring_angles=arm.spring_angles, plate_thickness=arm.plate_thickness,
                spring_law=law,
            )  # fmt: skip
        try:
            limited, on_kink = _state(arm, stiffness, tendon, "exact", "exact", rng)
            arm.tip_stiffness(stiffness, tendon, hold=hold)
        except ValueError:
            continue  # no stable pose, or a tip rigid along a direction
        if limited == at_limit and not on_kink:
            break
    else:  # pragma: no cover
        pytest.fail("no suitable random arm")
    analytic = arm.tip_stiffness_jacobian(stiffness, tendon, hold=hold)
    assert analytic.shape == (3, 3) + stiffness.shape
    np.testing.assert_array_equal(analytic, np.swapaxes(analytic, 0, 1))
    numeric = _central_tip_stiffness_jacobian(arm, stiffness, tendon, hold)
    _assert_entrywise_close(analytic, numeric)


def test_a_common_factor_scales_the_tip_stiffness(table1_arm):
    # k -> c k moves nothing and scales every force, so K_tip(c k) = c K_tip(k): Euler's
    # theorem for this degree-one function gives sum_w k_w dK/dk_w = K_tip.
    k = np.array(
        [[1.62, 1.60, 1.60, 0.58, 0.52, 0.52], [2.08, 1.83, 2.35, 1.94, 2.19, 1.86],
         [1.02, 1.37, 1.41, 1.42, 1.41, 1.27]]
    )  # fmt: skip
    for tendon in (80.0, 50.0, 30.0):
        stiffness = table1_arm.tip_stiffness(k, tendon)
        derivative = table1_arm.tip_stiffness_jacobian(k, tendon)
        np.testing.assert_allclose(
            np.einsum("rciv,iv->rc", derivative, k),
            stiffness,
            rtol=0,
            atol=1e-9 * abs(stiffness).max(),
        )


def test_tip_stiffness_jacobian_broadcasts_and_refuses_what_it_cannot_do(table1_arm):
    import stiffarm

    k = 1.0 + 0.3 * np.random.default_rng(1).random((4, 3, 6))
    batch = table1_arm.tip_stiffness_jacobian(k, [[60.0], [50.0]])
    assert batch.shape == (2, 4, 3, 3, 3, 6)
    np.testing.assert_array_equal(batch[1, 2], table1_arm.tip_stiffness_jacobian(k[2], 50.0))
    with pytest.raises(stiffarm.InvalidOptionError, match="lengths='exact'"):
        table1_arm.tip_stiffness_jacobian(
            k[0], 50.0, model=stiffarm.Model(lengths="paper", collisions="exact")
        )
    with pytest.raises(stiffarm.InvalidOptionError, match="hold") as error:
        table1_arm.tip_stiffness_jacobian(k[0], 50.0, hold="winch")
    assert error.value.argument == "hold"
    one = stiffarm.Arm(1, 6, 30.0, 10.0, 10.0)
    with pytest.raises(stiffarm.NotDifferentiableError, match="rigid along a direction"):
        one.tip_stiffness_jacobian(np.ones(6), 25.0)
    assert one.tip_stiffness_jacobian(np.ones(6), 25.0, hold="force").shape == (3, 3, 1, 6)


_LONG_ARM_HESSIAN = """
import resource, sys
import numpy as np
import stiffarm
n, mode, extra = int(sys.argv[1]), sys.argv[2], float(sys.argv[3])
arm = stiffarm.Arm(n, 6, plate_radius=63.0)
k = np.ones((n, 6)); k[:, 0] = 1.5
output = 3 * (n * 6 + 1) ** 2 * 8  # bytes of the result, the second derivatives' part
size = int([l for l in open("/proc/self/status") if l.startswith("VmSize")][0].split()[1]) * 1024
limit = size + int(extra * output)
resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
model = dict(model=stiffarm.Model.paper() if mode == "paper" else stiffarm.Model.exact())
try:
    h = arm.hessian(k, 20.0 * n, **model)
    print("ok", bool(np.all(np.isfinite(h.position_by_stiffness_stiffness))))
except MemoryError as error:
    print("MemoryError", error)
"""


def _long_arm_hessian(n, mode, extra):
    import subprocess
    import sys

    run = subprocess.run(
        [sys.executable, "-c", _LONG_ARM_HESSIAN, str(n), mode, str(extra)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr[-2000:]  # an abort is SIGABRT, -6
    return run.stdout.strip()


@pytest.mark.parametrize("mode, room", [("paper", 3.0), ("exact", 5.0)])
def test_a_long_arms_hessian_fits_in_a_few_times_its_output(mode, room):
    # 200 segments once aborted allocating 11.5 MB of an 8.9 GB scratch (n^4) under a 4 GB
    # limit; the scratch is now a fraction of the 35 MB output. The address space allowed
    # beyond the interpreter's: the output, the paper model's scratch (0.63 of it) and the
    # allocator's slack, 3x; the exact model also reserves its solvers' dense working set up
    # front (1.5x their measured peak, 78 MB here), 5x.
    assert _long_arm_hessian(200, mode, room) == "ok True"


def test_a_hessian_too_large_for_memory_is_a_memory_error_not_an_abort():
    # Room for less than the output: refused with MemoryError, the interpreter alive.
    assert _long_arm_hessian(200, "paper", 0.5).startswith("MemoryError")
