"""Payloads and gravity: the loaded equilibrium against the independent SciPy
minimum of the total potential (``reference_loaded``), its special cases, hand physics, the
tip stiffness against central differences of ``forward``, and what is refused."""

import pickle
import warnings

import numpy as np
import pytest
import reference_loaded as loaded
import stiffarm
from stiffarm import SpringLaw

POLYNOMIAL = (0.03, 0.002)
EXACT = dict(model=stiffarm.Model.exact())
TABLE1_II = np.array(
    [
        [1.62, 1.60, 1.60, 0.58, 0.52, 0.52],
        [2.08, 1.83, 2.35, 1.94, 2.19, 1.86],
        [1.02, 1.37, 1.41, 1.42, 1.41, 1.27],
    ]
)


def _random_case(seed, small_plates=False):
    """A random arm of 1-4 segments (linear or polynomial springs, thick heavy plates), its
    stiffness, a taut tendon and random loads; the reference's description of the same."""
    rng = np.random.default_rng(1616 + seed)
    n = 1 + seed % 4
    plate = 8.0 * (rng.uniform(1.0, 1.15) if small_plates else rng.uniform(1.0, 2.5))
    thickness = rng.uniform(0.0, 3.0)
    mass = rng.uniform(0.01, 0.1)
    polynomial = seed % 2 == 1
    law = SpringLaw.polynomial(POLYNOMIAL) if polynomial else None
    arm = stiffarm.Arm(
        n, 6, 20.0, 8.0, plate, plate_thickness=thickness, plate_mass=mass, spring_law=law
    )
    stiffness = rng.uniform(0.2, 2.5, (n, 6))
    tendon = 20.0 * n * rng.uniform(0.5, 0.9)
    if small_plates:
        # One soft side and a short tendon bend the segments onto their small plates' limits.
        stiffness[:, 2:5] = rng.uniform(0.05, 0.2, (n, 3))
        tendon = 20.0 * n * rng.uniform(0.4, 0.6)
    loads = dict(
        tip_force=rng.uniform(-1.0, 1.0, 3),
        gravity=np.array([rng.uniform(-5.0, 5.0), 0.0, -9.81]),
    )
    described = dict(
        law=("polynomial", list(POLYNOMIAL)) if polynomial else None,
        plate_mass=mass,
        thickness=thickness,
    )
    return arm, stiffness, tendon, loads, (plate, described)


def _bending(arm, pose):
    """Each segment's ``s = xi / d`` recovered from its spring lengths (Eq. 35: ``l_v = d -
    2R e_v . s``) by least squares: nothing of the solver's internals."""
    theta = arm.spring_angles
    s = []
    for i in range(arm.n_segments):
        e = np.stack([np.cos(theta[i]), np.sin(theta[i])], axis=1)
        rhs = (pose.segment_lengths[i] - pose.spring_lengths[i]) / (2 * arm.spring_radius[i])
        s.append(np.linalg.lstsq(e, rhs, rcond=None)[0])
    return np.array(s)


@pytest.mark.parametrize("small_plates", [False, True])
@pytest.mark.parametrize("seed", range(8))
def test_the_loaded_minimum_is_the_references(seed, small_plates):
    arm, stiffness, tendon, loads, (plate, described) = _random_case(seed, small_plates)
    pose = arm.forward(stiffness, tendon, **EXACT, **loads)
    position, lengths, energy, potential = loaded.brute_force_loaded(
        stiffness, 20.0, 8.0, plate, tendon, **loads, **described
    )
    # Never above the general solver's minimum, and the same one. SLSQP stops ~1e-6 mm short
    # on these flat minima (its test is on the potential, ~1e3 N mm, to rounding); the
    # stationarity test below pins the library's point closer.
    assert pose.potential <= potential + 1e-10 * abs(potential)
    assert pose.potential == pytest.approx(potential, rel=1e-10)
    assert pose.energy == pytest.approx(energy, rel=1e-6)
    np.testing.assert_allclose(pose.position, position, atol=1e-5)
    np.testing.assert_allclose(pose.segment_lengths, lengths, atol=1e-5)


def test_some_random_cases_meet_their_plate_limits():
    limited = sum(
        arm.forward(stiffness, tendon, **EXACT, **loads).at_limit.sum()
        for arm, stiffness, tendon, loads, _ in (_random_case(s, True) for s in range(8))
    )
    assert limited >= 4


@pytest.mark.parametrize("seed", [0, 1, 3, 4, 5, 6, 7])  # seed 2 meets a plate limit
def test_the_loaded_pose_is_stationary_for_the_independent_potential(seed):
    """The reference's total potential (Eq. 2 spring vectors, its own frames), differentiated
    centrally at the library's pose along every move that keeps the tendon: zero to 1e-7 N,
    which with springs of ~1 N/mm places the minimum within ~1e-7 mm of the library's."""
    arm, stiffness, tendon, loads, (plate, described) = _random_case(seed)
    pose = arm.forward(stiffness, tendon, **EXACT, **loads)
    assert not pose.at_limit.any()
    n = arm.n_segments
    z0 = np.concatenate([pose.segment_lengths, _bending(arm, pose).ravel()])
    arm_data = (stiffness, np.full(n, 20.0), np.full(n, 8.0), np.full(n, described["thickness"]))
    arm_data = arm_data + (described["law"],)
    weights = (
        np.asarray(loads["tip_force"]),
        np.asarray(loads["gravity"]),
        np.full(n, described["plate_mass"]),
    )

    def total(z):
        energy, work, _, _ = loaded.potential_parts(z, arm_data, weights)
        return energy - work

    h = 1e-5
    gradient = np.array(
        [(total(z0 + h * e) - total(z0 - h * e)) / (2 * h) for e in np.eye(z0.size)]
    )
    taut = pose.tendon_force > 0
    lengths_gradient = gradient[:n] - (gradient[:n].mean() if taut else 0.0)
    bending_gradient = gradient[n:] / (2 * 8.0)  # per mm of spring displacement
    assert np.abs(lengths_gradient).max() < 1e-7
    assert np.abs(bending_gradient).max() < 1e-7
    if taut:
        assert pose.tendon_force == pytest.approx(-gradient[:n].mean(), rel=1e-7)


@pytest.mark.parametrize("law", [None, SpringLaw.polynomial(POLYNOMIAL)])
@pytest.mark.parametrize("tendon", [40.0, 18.0, 70.0])  # free, on the limits, slack
def test_no_load_is_the_exact_mode(law, tendon):
    arm = stiffarm.Arm(3, 6, 20.0, 8.0, 9.0, plate_mass=0.05, spring_law=law)
    stiffness = np.random.default_rng(3).uniform(0.1, 2.5, (3, 6))
    plain = arm.forward(stiffness, tendon, **EXACT)
    cases = [
        dict(tip_force=[0.0, 0.0, 0.0]),
        dict(gravity=[0.0, 0.0, 0.0]),
        dict(tip_force=np.zeros(3), gravity=np.zeros(3)),
    ]
    massless = stiffarm.Arm(3, 6, 20.0, 8.0, 9.0, spring_law=law)
    for arm_used, loads in [(arm, c) for c in cases] + [(massless, dict(gravity=[0, 0, -9.81]))]:
        pose = arm_used.forward(stiffness, tendon, **EXACT, **loads)
        np.testing.assert_allclose(pose.position, plain.position, atol=1e-9)
        np.testing.assert_allclose(pose.segment_lengths, plain.segment_lengths, atol=1e-9)
        np.testing.assert_array_equal(pose.at_limit, plain.at_limit)
        assert pose.tendon_force == pytest.approx(plain.tendon_force, abs=1e-8)
        assert pose.potential == pytest.approx(pose.energy, rel=1e-12)
    if tendon == 18.0:
        assert plain.at_limit.any()
    if tendon == 70.0:
        assert plain.tendon_force == 0.0


def test_a_horizontally_mounted_arm_sags_towards_gravity():
    arm = stiffarm.Arm(3, plate_radius=63.0, plate_mass=0.058)
    uniform = np.ones((3, 6))
    for tendon in (80.0, 100.0):  # taut and slack
        upright = arm.forward(uniform, tendon, **EXACT)
        sagged = arm.forward(uniform, tendon, **EXACT, gravity=[-9.81, 0.0, 0.0])
        assert abs(upright.position[0]) < 1e-9
        assert sagged.position[0] < -1.0
        assert abs(sagged.position[1]) < 1e-9
        # The plates went down: the loads did positive work, the potential is below the energy.
        assert sagged.potential < sagged.energy
        assert sagged.potential < upright.potential


def _effective_axial_stiffness(ring, angles):
    """``K_eff = sum k - b^T A^-1 b`` with ``A = sum k e e^T``, ``b = sum k e``: minimising
    ``1/2 sum k (r + e . u)^2`` over the bending ``u`` leaves ``1/2 K_eff r^2``."""
    e = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    a = (e * ring[:, None]).T @ e
    b = ring @ e
    return ring.sum() - b @ np.linalg.solve(a, b)


def test_a_small_downward_tip_force_on_a_slack_tendon_shortens_it_by_the_series_compliance():
    arm = stiffarm.Arm(3, plate_radius=63.0)
    stiffness = TABLE1_II
    k_eff = np.array([_effective_axial_stiffness(r, arm.spring_angles[0]) for r in stiffness])
    series = np.sum(1.0 / k_eff)  # springs in series: one force, the compliances add
    free = arm.forward(stiffness, 100.0, **EXACT)
    assert free.tendon_force == 0.0
    force = 1e-4
    pushed = arm.forward(stiffness, 100.0, **EXACT, tip_force=[0.0, 0.0, -force])
    assert (free.position[2] - pushed.position[2]) / force == pytest.approx(series, rel=1e-4)
    # And exactly in the linearisation: the compliance along the axis.
    compliance = arm.tip_compliance(stiffness, 100.0)
    assert compliance[2, 2] == pytest.approx(series, rel=1e-9)


def _central_compliance(arm, stiffness, tendon, loads, h=1e-4):
    base = np.asarray(loads.get("tip_force", np.zeros(3)), float)
    columns = []
    for axis in range(3):
        step = np.zeros(3)
        step[axis] = h
        plus = arm.forward(stiffness, tendon, **EXACT, **{**loads, "tip_force": base + step})
        minus = arm.forward(stiffness, tendon, **EXACT, **{**loads, "tip_force": base - step})
        columns.append((plus.position - minus.position) / (2 * h))
    return np.stack(columns, axis=1)


@pytest.mark.parametrize(
    "case",
    [
        dict(law=None, loads={}),
        dict(law=None, loads=dict(tip_force=[0.3, -0.2, -1.0], gravity=[0, 0, -9.81])),
        dict(law=SpringLaw.polynomial(POLYNOMIAL), loads=dict(gravity=[-9.81, 0, 0])),
    ],
)
def test_the_tip_stiffness_is_symmetric_positive_definite_and_the_central_differences(case):
    arm = stiffarm.Arm(3, plate_radius=63.0, plate_mass=0.058, spring_law=case["law"])
    stiffness, tendon = TABLE1_II, 70.0
    stiffness_tip = arm.tip_stiffness(stiffness, tendon, **case["loads"])
    np.testing.assert_allclose(stiffness_tip, stiffness_tip.T, rtol=1e-12, atol=0)
    assert np.linalg.eigvalsh(stiffness_tip).min() > 0
    measured = _central_compliance(arm, stiffness, tendon, case["loads"])
    compliance = arm.tip_compliance(stiffness, tendon, **case["loads"])
    np.testing.assert_allclose(compliance, measured, rtol=0, atol=1e-6 * np.abs(compliance).max())
    np.testing.assert_allclose(stiffness_tip @ compliance, np.eye(3), atol=1e-9)


def test_a_force_controlled_tendon_is_softer_than_a_held_one():
    arm = stiffarm.Arm(3, plate_radius=63.0)
    held = arm.tip_stiffness(TABLE1_II, 70.0, hold="length")
    free = arm.tip_stiffness(TABLE1_II, 70.0, hold="force")
    # Releasing a constraint only softens: K_held - K_free is positive semi-definite.
    assert np.linalg.eigvalsh(held - free).min() > -1e-9 * np.abs(held).max()
    # Slack, the hold does not matter.
    np.testing.assert_allclose(
        arm.tip_stiffness(TABLE1_II, 100.0, hold="length"),
        arm.tip_stiffness(TABLE1_II, 100.0, hold="force"),
        rtol=1e-12,
    )


def test_softening_the_springs_on_one_side_lowers_the_tip_stiffness_that_way():
    arm = stiffarm.Arm(3, plate_radius=63.0)
    uniform = np.ones((3, 6))
    # Spring 1 (index 0) sits on +x: it resists the bending about y that moves the tip along x
    # (its lever arm is R cos 0), and none about x (R sin 0 = 0). Straight on a slack tendon,
    # softening it lowers the stiffness along x and leaves the one along y.
    softened = uniform.copy()
    softened[:, 0] = 0.4
    before = arm.tip_stiffness(uniform, 100.0)
    after = arm.tip_stiffness(softened, 100.0)
    assert after[0, 0] < 0.9 * before[0, 0]
    assert after[1, 1] == pytest.approx(before[1, 1], rel=1e-9)
    # The +x side (springs 1, 2 and 6): lower along x too.
    side = uniform.copy()
    side[:, [0, 1, 5]] = 0.4
    assert arm.tip_stiffness(side, 100.0)[0, 0] < before[0, 0]


def test_loads_broadcast_like_the_tendon_length():
    arm = stiffarm.Arm(2, plate_radius=63.0, plate_mass=0.05)
    stiffness = TABLE1_II[:2]
    forces = np.random.default_rng(4).uniform(-1, 1, (4, 1, 3))
    tendons = np.array([45.0, 55.0, 70.0])
    pose = arm.forward(stiffness, tendons, **EXACT, tip_force=forces, gravity=[0, 0, -9.81])
    assert pose.position.shape == (4, 3, 3)
    assert pose.potential.shape == (4, 3)
    one = arm.forward(stiffness, 55.0, **EXACT, tip_force=forces[2, 0], gravity=[0, 0, -9.81])
    np.testing.assert_array_equal(pose.position[2, 1], one.position)
    assert arm.tip_stiffness(stiffness, tendons, tip_force=forces).shape == (4, 3, 3, 3)


def test_what_loads_refuse():
    arm = stiffarm.Arm(2, plate_radius=63.0, plate_mass=0.05)
    stiffness = TABLE1_II[:2]
    with pytest.raises(stiffarm.InvalidOptionError, match="lengths='exact'") as error:
        arm.forward(stiffness, 50.0, gravity=[0, 0, -9.81], model=stiffarm.Model.paper())
    assert error.value.argument == "model"  # loads need exact lengths: change the model
    with pytest.raises(stiffarm.StiffarmError, match="tip_force") as error:
        arm.forward(stiffness, [50.0, 51.0], **EXACT, tip_force=[[0, 0, 1], [0, np.nan, 1]])
    assert error.value.batch_index == (1,)
    with pytest.raises(ValueError, match="gravity"):
        arm.forward(stiffness, 50.0, **EXACT, gravity=[0, 0, -9.81, 0])
    with pytest.raises(stiffarm.InvalidOptionError, match="hold"):
        arm.tip_stiffness(stiffness, 50.0, hold="winch")
    with pytest.raises(stiffarm.StiffarmError, match="plate_mass"):
        stiffarm.Arm(2, plate_mass=-1.0)
    with pytest.raises(ValueError, match="plate_mass"):
        stiffarm.Arm(2, plate_mass=[0.1, 0.2, 0.3])
    # A taut single segment with its tendon length held cannot move along its axis.
    single = stiffarm.Arm(1, plate_radius=63.0)
    with pytest.raises(stiffarm.NotDifferentiableError, match="rigid"):
        single.tip_stiffness(TABLE1_II[0], 20.0)
    compliance = single.tip_compliance(TABLE1_II[0], 20.0)
    assert np.linalg.eigvalsh(compliance).min() < 1e-9 * np.linalg.eigvalsh(compliance).max()
    assert np.linalg.eigvalsh(single.tip_stiffness(TABLE1_II[0], 20.0, hold="force")).min() > 0


def test_a_loaded_arm_pickles_and_compares_with_its_masses():
    arm = stiffarm.Arm(2, plate_radius=63.0, plate_mass=[0.05, 0.02])
    assert pickle.loads(pickle.dumps(arm)) == arm
    assert arm != stiffarm.Arm(2, plate_radius=63.0)
    assert "plate_mass=[0.05, 0.02]" in repr(arm)
    np.testing.assert_array_equal(arm.plate_mass, [0.05, 0.02])
    assert not arm.plate_mass.flags.writeable


@pytest.mark.parametrize(
    "case",
    [
        dict(law=None, plate=63.0, tendon=70.0, loads=dict(tip_force=[0.3, -0.2, -1.0])),
        dict(law=SpringLaw.polynomial(POLYNOMIAL), plate=63.0, tendon=70.0, loads={}),
        dict(
            law=SpringLaw.polynomial(POLYNOMIAL),
            plate=26.0,
            tendon=30.0,
            loads=dict(gravity=[-9.81, 0, 0], tip_force=[0, 0.5, 0]),
        ),
    ],
)
def test_the_jacobian_under_loads_and_laws_is_the_central_differences(case):
    arm = stiffarm.Arm(3, plate_radius=case["plate"], plate_mass=0.058, spring_law=case["law"])
    stiffness, tendon = TABLE1_II, case["tendon"]
    jac = arm.jacobian(stiffness, tendon, **EXACT, **case["loads"])
    pose = arm.forward(stiffness, tendon, **EXACT, **case["loads"])
    if case["plate"] == 26.0:
        assert pose.at_limit.any()
    np.testing.assert_allclose(jac.position, pose.position, rtol=0, atol=1e-12)

    def at(k, t):
        p = arm.forward(k, t, **EXACT, **case["loads"])
        return np.concatenate([p.position, p.quaternion, [p.tendon_force]])

    h = 1e-6
    columns = []
    for index in np.ndindex(3, 6):
        step = np.zeros((3, 6))
        step[index] = h
        columns.append((at(stiffness + step, tendon) - at(stiffness - step, tendon)) / (2 * h))
    by_stiffness = np.stack(columns, axis=1)
    by_tendon = (at(stiffness, tendon + h) - at(stiffness, tendon - h)) / (2 * h)
    analytic = np.concatenate(
        [
            jac.position_by_stiffness.reshape(3, 18),
            jac.quaternion_by_stiffness.reshape(4, 18),
            jac.tendon_force_by_stiffness.reshape(1, 18),
        ]
    )
    scale = np.abs(analytic).max(axis=1, keepdims=True)
    np.testing.assert_allclose(analytic, by_stiffness, rtol=0, atol=1e-6 * scale.max())
    analytic_tendon = np.concatenate(
        [
            jac.position_by_tendon_length,
            jac.quaternion_by_tendon_length,
            [jac.tendon_force_by_tendon_length],
        ]
    )
    np.testing.assert_allclose(analytic_tendon, by_tendon, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(
        jac.position_by_tip_force, arm.tip_compliance(stiffness, tendon, **case["loads"])
    )
    # The turn under an extra tip force: central differences of the loaded pose in the force.
    base_force = np.asarray(case["loads"].get("tip_force", np.zeros(3)), dtype=float)
    gravity = case["loads"].get("gravity")
    turn = []
    for axis in range(3):
        step = np.zeros(3)
        step[axis] = h
        plus, minus = (
            arm.forward(
                stiffness, tendon, **EXACT, tip_force=base_force + sign * step, gravity=gravity
            )
            for sign in (1.0, -1.0)
        )
        turn.append(
            np.append(plus.quaternion - minus.quaternion, plus.tendon_force - minus.tendon_force)
            / (2 * h)
        )
    turn = np.stack(turn, axis=1)
    np.testing.assert_allclose(jac.quaternion_by_tip_force, turn[:4], atol=1e-7)
    np.testing.assert_allclose(jac.tendon_force_by_tip_force, turn[4], atol=1e-6)
    # Without loads or laws the fields are absent, as the docstring says.
    plain = stiffarm.Arm(3).jacobian(stiffness, tendon, model=stiffarm.Model.paper())
    assert plain.position_by_tip_force is None and plain.tendon_force_by_tip_force is None


def test_calibration_uses_the_nonlinear_jacobian_unchanged():
    """``calibrate`` on an arm with a stiffening law (its Jacobian by implicit
    differentiation): noise-free positions and forces of a tendon sweep are explained to a
    micrometre. A nonlinear law also identifies more of the rings than the linear one (whose
    bending sees each ring only through A^-1 b)."""
    sigma = {"position": 0.001, "force": 0.001}
    sweep = np.linspace(93.0, 33.0, 30)

    def fit(arm):
        clean = arm.forward(TABLE1_II, sweep, **EXACT)
        data = stiffarm.Measurements(
            sweep, position=clean.position, tendon_force=clean.tendon_force
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # weak higher harmonics may end on a bound
            result = stiffarm.calibrate(
                arm, data, 0.3, 3.0, sigma=sigma, initial=TABLE1_II * 1.05, n_starts=1
            )
        return result, clean

    nonlinear, clean = fit(
        stiffarm.Arm(3, plate_radius=63.0, spring_law=SpringLaw.polynomial([0.03]))
    )
    predicted = nonlinear.arm.forward(nonlinear.stiffness, sweep, **EXACT)
    assert np.abs(predicted.position - clean.position).max() < 1e-3
    assert np.abs(predicted.tendon_force - clean.tendon_force).max() < 1e-3
    linear, _ = fit(stiffarm.Arm(3, plate_radius=63.0))
    assert nonlinear.rank > linear.rank


@pytest.mark.parametrize("plate", [63.0, 26.0])  # free, and segment 1 on its plate limit
def test_a_force_controlled_tendon_adds_the_tendons_own_compliance(plate):
    """Maxwell-Betti: with the tendon force held instead of its length, the tip also moves by
    the extra length the tendon pays out, ``C_force = C_length - p p^T / (dF/dl_t)`` with ``p =
    dP/dl_t`` (= dF/dF_tip by reciprocity). Two independent paths: the full Hessian's inverse,
    and the Jacobian's implicit derivatives."""
    arm = stiffarm.Arm(3, plate_radius=plate, plate_mass=0.058)
    loads = dict(tip_force=[0.4, -0.3, -1.5], gravity=[-9.81, 0.0, 0.0])
    tendon = 30.0 if plate == 26.0 else 70.0
    pose = arm.forward(TABLE1_II, tendon, **EXACT, **loads)
    assert pose.tendon_force > 0 and (plate == 63.0 or pose.at_limit.any())
    jac = arm.jacobian(TABLE1_II, tendon, **EXACT, **loads)
    held = arm.tip_compliance(TABLE1_II, tendon, **loads, hold="length")
    free = arm.tip_compliance(TABLE1_II, tendon, **loads, hold="force")
    p = jac.position_by_tendon_length
    expected = held - np.outer(p, p) / jac.tendon_force_by_tendon_length
    np.testing.assert_allclose(free, expected, rtol=0, atol=1e-9 * np.abs(free).max())
    assert np.abs(free - held).max() > 1e-3 * np.abs(held).max()  # the hold matters here


def test_a_pose_unstable_under_a_force_controlled_tendon_says_so():
    # A tension that grows as the tendon lengthens (dF/dl_t > 0):
    # stable with the length held, a runaway with the force held.
    arm = stiffarm.Arm(1, 6, 20.0, 8.0, 15.8)
    force = [-1.4, -83.3, -90.3]
    jac = arm.jacobian(np.ones(6), 12.8, **EXACT, tip_force=force)
    assert jac.tendon_force_by_tendon_length > 0
    arm.tip_compliance(np.ones(6), 12.8, tip_force=force)  # held: fine
    with pytest.raises(stiffarm.InvalidOptionError, match="force held") as error:
        arm.tip_compliance(np.ones(6), 12.8, tip_force=force, hold="force")
    assert error.value.argument == "hold"


def test_an_axial_load_past_buckling_bends_the_arm_to_a_stable_pose():
    """A straight, symmetric arm under a push along its axis: below the buckling load it stays
    straight; beyond it the straight pose is a saddle, and the solve leaves it for a bent pose
    of lower potential (the direction a symmetric arm picks is arbitrary)."""
    arm = stiffarm.Arm(3, 6, 20.0, 8.0, 30.0, plate_thickness=4.0)
    uniform = np.ones((3, 6))
    below = arm.forward(uniform, 300.0, **EXACT, tip_force=[0, 0, -1.0])
    np.testing.assert_allclose(below.position[:2], 0.0, atol=1e-9)
    for push in (3.0, 4.5):
        bent = arm.forward(uniform, 300.0, **EXACT, tip_force=[0, 0, -push])
        assert np.hypot(*bent.position[:2]) > 10.0
        # The straight pose under the same push: every segment 6 k f = push shorter.
        straight_lengths = np.full(3, 20.0 - push / 6.0)
        straight_potential = 3 * 0.5 * 6 * (push / 6.0) ** 2 + push * (straight_lengths.sum() + 12)
        assert bent.potential < straight_potential
        # And a stable one: a positive definite tip compliance (slack tendon).
        assert (
            np.linalg.eigvalsh(arm.tip_compliance(uniform, 300.0, tip_force=[0, 0, -push])).min()
            > 0
        )


def test_the_loaded_pose_follows_its_branch_as_the_load_grows():
    """Loads are applied quasi-statically from the unloaded pose (continuation): scaling a load
    moves the tip continuously, not between far-apart equilibria (a hostile review saw the tip
    jump ~50 mm back and forth over 0.5% load steps before)."""
    arm = stiffarm.Arm(2, 6, 20.0, 8.0, 12.9477, plate_thickness=1.694, plate_mass=0.0527)
    stiffness = np.array(
        [
            [1.1523, 2.2163, 0.1714, 0.0147, 0.1031, 2.2468],
            [0.278, 1.266, 0.1719, 0.0978, 0.209, 0.2886],
        ]
    )
    force = np.array([19.5904, 2.3343, -12.0186])
    scales = np.arange(0.56, 0.68, 0.005)
    tips = np.array(
        [
            arm.forward(
                stiffness, 27.2198, **EXACT, tip_force=force * s, gravity=[0, 0, -9.81]
            ).position
            for s in scales
        ]
    )
    assert np.linalg.norm(np.diff(tips, axis=0), axis=1).max() < 2.0


def test_a_closed_segment_is_a_pose_with_and_without_loads():
    """A tendon short enough closes a soft segment (d = 0) in the exact modes; the loaded solve
    starts from it, keeps it closed without a load, and opens it when a pull asks."""
    arm = stiffarm.Arm(3, 6, 20.0, 8.0, 15.964)
    stiffness = np.array(
        [
            [0.6818, 0.5680, 0.2593, 0.2696, 0.2538, 0.3153],
            [2.5104, 1.5775, 0.4293, 1.5987, 1.6508, 1.5149],
            [0.6591, 1.3315, 2.6190, 1.1820, 1.5368, 2.7942],
        ]
    )
    tendon = 27.0793
    plain = arm.forward(stiffness, tendon, **EXACT)
    assert plain.segment_lengths[0] == 0.0
    zero = arm.forward(stiffness, tendon, **EXACT, tip_force=[0, 0, 0])
    np.testing.assert_allclose(zero.position, plain.position, atol=1e-9)
    assert zero.segment_lengths[0] == 0.0 and zero.at_limit[0]
    assert np.linalg.eigvalsh(arm.tip_compliance(stiffness, tendon)).min() >= -1e-12
    # A sideways push that bends the arm opens the closed segment (its plates tilt apart along
    # their limit); the reference minimum of the total potential agrees.
    pull = dict(tip_force=[-10.0, 0.0, 0.0])
    opened = arm.forward(stiffness, tendon, **EXACT, **pull)
    assert opened.segment_lengths[0] > 0.2
    # SLSQP from an equal split stalls on the closed segment's bound with SciPy 1.17 (a
    # potential 0.6 N mm higher): the reference keeps the lowest of a few fixed starts.
    position, lengths, _, potential = min(
        (
            loaded.brute_force_loaded(
                stiffness, 20.0, 8.0, 15.964, tendon, **pull, start_lengths=start
            )
            for start in (None, [1.0, 12.5, 13.5], [3.0, 12.0, 12.0])
        ),
        key=lambda result: result[3],
    )
    assert opened.potential <= potential + 1e-9 * abs(potential)
    np.testing.assert_allclose(opened.segment_lengths, lengths, atol=1e-4)


def test_a_segment_folded_flat_without_load_is_named_under_load():
    # Plates smaller than half the segment (2 R_o = 10 < d = 30): Eq. 3 no longer bounds the
    # bending and the unloaded pose folds flat (|s| = 1), where nothing has a derivative.
    arm = stiffarm.Arm(1, 6, 40.0, 5.0, 5.0)
    ring = np.array([3.0, 3.0, 0.05, 0.05, 0.05, 3.0])
    flat = arm.forward(ring, 30.0, **EXACT)
    assert flat.position[2] == pytest.approx(0.0, abs=1e-9)
    for call in (
        lambda: arm.forward(ring, 30.0, **EXACT, tip_force=[1e-9, 0.0, 0.0]),
        lambda: arm.tip_compliance(ring, 30.0),
        lambda: arm.jacobian(ring, 30.0, **EXACT),
    ):
        with pytest.raises(stiffarm.NotDifferentiableError, match="folded flat"):
            call()


def test_near_a_fold_the_pose_changes_branch_once():
    """A second review's case: one segment under an axial push and sideways gravity, scaled
    through the fold of its near-straight branch. Each stage must move the tip as the branch's
    tangent predicts, so the pose leaves that branch once, at the fold, instead of alternating
    between two stable equilibria 8 mm apart (14 switches before)."""
    arm = stiffarm.Arm(
        1, 6, 15.6178, 7.75047, 7.98857, plate_thickness=2.16757, plate_mass=0.0171583
    )
    ring = np.array([2.18620, 0.762284, 1.22885, 0.851890, 1.25005, 0.297594])
    force = np.array([0.0, 0.0, -69.972])
    gravity = np.array([-4.8403, 6.82034, -5.12743])
    scales = np.arange(0.3915, 0.3970, 2e-5)
    pose = arm.forward(
        np.broadcast_to(ring, (scales.size, 6)),
        11.70455,
        **EXACT,
        tip_force=scales[:, None] * force,
        gravity=scales[:, None] * gravity,
    )
    switches = np.count_nonzero(np.diff(pose.at_limit[:, 0].astype(int)))
    assert switches <= 1
    jumps = np.linalg.norm(np.diff(pose.position, axis=0), axis=1)
    assert np.count_nonzero(jumps > 1.0) <= 1
