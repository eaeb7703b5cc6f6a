"""One convention per kind of argument: seeds as NumPy and SciPy take them, keyword-only
options after the physics inputs."""

import inspect

import numpy as np
import pytest
import stiffarm
from stiffarm import paper


def _sample(seed):
    return stiffarm.reachable(paper.hardware_arm(), 0.3, 3.0, 60.0, n_samples=50, seed=seed)


def _noisy_run(seed):
    segment = paper.control_segment()
    controller = stiffarm.StiffnessController(segment, 0.05, 2.0, model=stiffarm.Model.paper())
    return stiffarm.simulate(
        controller, paper.FIG5_INITIAL["case 1"], paper.FIG5_GOAL, t_max=0.5,
        plant=segment, measurement_noise=0.1, seed=seed, progress=False,
    )  # fmt: skip


@pytest.mark.parametrize("run, field", [(_sample, "samples"), (_noisy_run, "stiffness")])
def test_a_seed_is_none_an_integer_or_a_generator(run, field):
    # An integer and a Generator are reproducible; a Generator's stream is used and advanced.
    np.testing.assert_array_equal(run(7)[field], run(7)[field])
    first = run(np.random.default_rng(3))[field]
    np.testing.assert_array_equal(first, run(np.random.default_rng(3))[field])
    rng = np.random.default_rng(3)
    run(rng)
    assert not np.array_equal(run(rng)[field], first)
    # None draws fresh entropy: two runs differ.
    assert not np.array_equal(run(None)[field], run(None)[field])


@pytest.mark.parametrize("bad", [True, -1, 1.5, "7", np.random.RandomState(0)])
def test_a_seed_that_is_none_of_those_is_named(bad):
    with pytest.raises(stiffarm.StiffarmError) as info:
        _sample(bad)
    assert info.value.argument == "seed"


PUBLIC = {
    stiffarm.Arm.forward: 3, stiffarm.Arm.frames: 3, stiffarm.Arm.jacobian: 3,
    stiffarm.Arm.hessian: 3, stiffarm.Arm.tip_stiffness: 3, stiffarm.Arm.tip_compliance: 3,
    stiffarm.Arm.tip_stiffness_jacobian: 3, stiffarm.Arm.control_matrix: 3,
    stiffarm.Arm.control_matrix_derivative: 3, stiffarm.Arm.tip_sensitivity: 3,
    stiffarm.Arm.stability: 3, stiffarm.Arm.equilibrium_matrices: 3, stiffarm.Arm.energy: 3,
    stiffarm.StiffnessController: 3, stiffarm.StiffnessController.rate: 3,
    stiffarm.StiffnessController.action: 3, stiffarm.simulate: 3, stiffarm.solve_stiffness: 4,
    stiffarm.stiffness_range: 5, stiffarm.reachable: 4, stiffarm.calibrate: 4,
    stiffarm.expected_uncertainty: 4,
}  # fmt: skip


@pytest.mark.parametrize("function, positional", PUBLIC.items(), ids=lambda f: str(f))
def test_options_are_keyword_only_after_the_physics_inputs(function, positional):
    parameters = list(inspect.signature(function).parameters.values())
    kinds = [p.kind for p in parameters]
    assert kinds[:positional] == [inspect.Parameter.POSITIONAL_OR_KEYWORD] * positional
    assert all(kind == inspect.Parameter.KEYWORD_ONLY for kind in kinds[positional:])
    # Every function that computes physics takes the model, with the one default.
    names = [p.name for p in parameters]
    if "model" in names:
        assert parameters[names.index("model")].default == stiffarm.Model.exact()
