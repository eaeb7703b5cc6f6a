"""The controller's stiffness task: on the paper's three-segment hardware arm it
drives the tip stiffness along a direction to a target while the tip stays put, checked
independently with `Arm.tip_stiffness` and `Arm.forward` on the trajectory it returns."""

import pickle

import numpy as np
import pytest
import stiffarm

EXACT = dict(model=stiffarm.Model.exact())
BOUNDS = (0.05, 2.0)
TENDON = 60.0
X = np.array([1.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def hardware():
    arm = stiffarm.paper.hardware_arm()
    ring = np.minimum(stiffarm.paper.TABLE1["I"], BOUNDS[1])
    return arm, ring, arm.forward(ring, TENDON, **EXACT).position


def _along(arm, ring, hold="length"):
    return float(X @ arm.tip_stiffness(ring, TENDON, **EXACT, hold=hold) @ X)


# (factor of the start's stiffness along x, gain): 0.3 at gain 1 once put a segment on its
# plate limit, where K_tip jumped away from the goal and the run stalled;
# 10 at gain 5 needs the limit, where the jump helps.
@pytest.mark.parametrize("factor, gain", [(0.5, 1.0), (1.25, 1.0), (0.3, 1.0), (10.0, 5.0)])
def test_the_controller_reaches_a_stiffness_along_x_without_leaving_the_tip(
    hardware, factor, gain, capsys
):
    arm, ring, target = hardware
    wanted = factor * _along(arm, ring)
    controller = stiffarm.StiffnessController(
        arm, *BOUNDS, stiffness_goal=(X, [wanted]), stiffness_gain=gain
    )
    assert controller.model == stiffarm.Model.exact()  # the default, which a target needs
    result = stiffarm.simulate(controller, ring, target, tendon_length=TENDON, t_max=120)
    with capsys.disabled():
        print(f"\nstiffness along x x{factor} (gain {gain}): {result.status} at "
              f"t = {result.t[-1]:.2f} s, "
              f"largest tip error {result.error.max():.2g} mm")  # fmt: skip
    assert result.success, result.message
    final = result.stiffness[-1]
    # The stiffness reached, and every recorded tip within the position tolerance, both
    # recomputed from the recorded springs.
    assert _along(arm, final) == pytest.approx(wanted, rel=0.0101)
    tips = arm.forward(result.stiffness, TENDON, **EXACT).position
    assert np.linalg.norm(tips - target, axis=-1).max() < 0.05
    np.testing.assert_allclose(result.position, tips, atol=1e-9)
    errors = [abs(np.log(_along(arm, k) / wanted)) for k in result.stiffness[::50]]
    np.testing.assert_allclose(result.stiffness_error[::50], errors, rtol=1e-9)
    assert result.stiffness_error[0] == pytest.approx(abs(np.log(1 / factor)), rel=1e-9)
    assert "stiffness error" in repr(result)
    limited = arm.forward(result.stiffness, TENDON, **EXACT).at_limit.any(axis=-1)
    assert limited.any() == (factor == 10.0)


def test_an_unreachable_stiffness_stalls_with_the_tip_held(hardware):
    arm, ring, target = hardware
    # Far below any stable pose's: the softest configurations are near a fold, where the tip
    # is most sensitive to the springs; the guard keeps it near the target regardless.
    controller = stiffarm.StiffnessController(
        arm, *BOUNDS, stiffness_goal=(X, [0.01 * _along(arm, ring)])
    )
    result = stiffarm.simulate(controller, ring, target, tendon_length=TENDON, t_max=60)
    # Not converged, and the reason says the tip is within tol but the stiffness is not.
    assert result.status in ("stalled", "time_limit") and not result.success
    assert "within tol" in result.message and "stiffness" in result.message
    assert result.error.max() < 0.05
    # It went most of the way (from ln 100 = 4.6): the task was not dropped.
    assert result.stiffness_error[-1] < 0.5 * result.stiffness_error[0]


def test_without_a_target_nothing_changes(hardware):
    arm, ring, target = hardware
    plain = stiffarm.StiffnessController(arm, *BOUNDS)
    action = plain.action(ring, target, tendon_length=TENDON)
    assert action.stiffness_error is None and plain.stiffness_goal is None
    shaped = stiffarm.StiffnessController(arm, *BOUNDS, model=stiffarm.Model.exact(),
                                          stiffness_goal=(X, [_along(arm, ring)]))  # fmt: skip
    # At the target stiffness and position already: no rate at all.
    met = shaped.action(ring, target, tendon_length=TENDON)
    assert met.stiffness_error == pytest.approx(0.0, abs=1e-12)
    assert np.abs(met.stiffness_rate).max() < 1e-9


def test_the_stiffness_task_is_checked_and_pickles(hardware):
    arm, ring, target = hardware
    make = lambda **kw: stiffarm.StiffnessController(arm, *BOUNDS, **kw)
    bad = [
        # The paper's lengths have no tip stiffness: the model is what to change.
        (dict(stiffness_goal=(X, [1.0]), model=stiffarm.Model.paper()), "model"),
        (dict(stiffness_goal=(X, [-1.0])), "tip_stiffness|stiffness_goal"),
        (dict(stiffness_goal=np.eye(2)), "stiffness_goal"),
        (dict(stiffness_goal=(X, [1.0]), stiffness_gain=-1.0), "stiffness_gain"),
        (dict(stiffness_goal=(X, [1.0]), shaping_tol=0.0), "shaping_tol"),
        (dict(stiffness_goal=(X, [1.0]), hold="winch"), "hold"),
        (dict(stiffness_weights=[1.0]), "stiffness_weights"),
        (dict(stiffness_goal=(X, [1.0]), stiffness_weights=[1.0, 2.0]), "stiffness_weights"),
        # Checked without a target too (a typo is never silently ignored).
        (dict(hold="winch"), "hold"),
        (dict(stiffness_gain="abc"), "stiffness_gain"),
        (dict(shaping_tol=None), "shaping_tol"),
        (dict(model=5), "model"),
        (dict(model="exact"), "model"),
        (dict(model=None), "model"),
    ]
    for kwargs, argument in bad:
        with pytest.raises(stiffarm.StiffarmError) as error:
            make(**kwargs)
        assert error.value.argument is not None
        assert __import__("re").fullmatch(argument, error.value.argument), (kwargs, error.value)
    one = stiffarm.paper.control_segment()
    with pytest.raises(stiffarm.InvalidOptionError, match="several segments"):
        stiffarm.StiffnessController(one, *BOUNDS, stiffness_goal=(X, [1.0]), hold="force")
    controller = make(stiffness_goal=np.diag([1.0, 2.0, 50.0]), stiffness_gain=0.5,
                      hold="force", shaping_tol=0.02)  # fmt: skip
    copy = pickle.loads(pickle.dumps(controller))
    assert repr(copy) == repr(controller)
    for name in ("model", "stiffness_gain"):
        assert getattr(copy, name) == getattr(controller, name)
    np.testing.assert_array_equal(copy.stiffness_goal[1], controller.stiffness_goal[1])
    first = controller.action(ring, target, tendon_length=TENDON)
    again = copy.action(ring, target, tendon_length=TENDON)
    np.testing.assert_array_equal(first.stiffness_rate, again.stiffness_rate)


def test_a_large_gain_under_the_rate_limit_still_shapes(hardware):
    # With the default rate limit clipping a large drift, slowing the drift
    # itself changed nothing and the task was dropped (the run stalled at once, the ring
    # unchanged). The guard now slows the drift's part of the realised step.
    arm, ring, target = hardware
    wanted = 0.3 * _along(arm, ring, "force")
    controller = stiffarm.StiffnessController(
        arm, *BOUNDS, hold="force", stiffness_goal=(X, [wanted]), stiffness_gain=5.0
    )
    result = stiffarm.simulate(controller, ring, target, tendon_length=TENDON, t_max=60)
    assert result.success, result.message
    assert _along(arm, result.stiffness[-1], "force") == pytest.approx(wanted, rel=0.0101)
    tips = arm.forward(result.stiffness, TENDON, **EXACT).position
    assert np.linalg.norm(tips - target, axis=-1).max() < 0.05
