"""The several-setting search and the basins it reports, on lab takes generated in
``lab_scenario.py`` (independently of the calibration's measurement model)."""

import warnings
from types import SimpleNamespace

import numpy as np
import pytest
import stiffarm
from experiment import bending_vectors
from lab_scenario import FREE, lab_take
from stiffarm.calibration import _fit, _search

#: Linear springs and thin, light plates: the fast variant of the take. The marker's axes are
#: then held at the truth (without gravity or a law, turning the tracker frame about the base
#: axis is a symmetry of linear springs: no bending vector would be identifiable), and the
#: tendon force is measured (without it nothing fixes the rings' scale).
FAST = dict(law=None, heavy=False, force_n=0.02)
BOUNDS = (0.2, 4.0)


def _fit_take(take, **options):
    truth = take.truth()
    free = tuple(name for name in FREE if name != "marker_rotation")
    held = {"marker_rotation": truth["marker_rotation"]}
    keywords = dict(free=free, sigma=take.sigma, gravity=take.gravity, progress=False)
    keywords.update(options)
    initial = keywords.pop("initial", held)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return stiffarm.calibrate(take.arm, take.data, *BOUNDS, initial=initial, **keywords)


def _gap(take, a, b):
    """The largest difference of two fits' bending vectors over every setting and segment."""
    return max(
        np.abs(bending_vectors(take.arm, a[s]) - bending_vectors(take.arm, b[s])).max()
        for s in range(len(take.data))
    )


@pytest.mark.slow
def test_searching_each_setting_alone_finds_what_joint_starts_miss(monkeypatch):
    """A take where sixteen joint starts leave one setting in another basin (0.8 off in a
    bending vector, twice the cost 310 higher); the per-setting search reaches the basin of
    the fit started at the truth in every setting."""
    take = lab_take(8, **FAST)
    from_truth = _fit_take(take, initial=take.truth(), n_starts=1)
    with_settings = _fit_take(take, seed=8)
    assert _gap(take, with_settings.stiffness, from_truth.stiffness) < 0.15
    assert with_settings.basins[0].starts >= 1
    monkeypatch.setattr(_search, "_by_setting_search", lambda problem, n_starts: False)
    joint_only = _fit_take(take, seed=8)
    assert _gap(take, joint_only.stiffness, from_truth.stiffness) > 0.3
    assert joint_only.cost > with_settings.cost + 20.0, (joint_only.cost, with_settings.cost)


def _two_basins(monkeypatch, excess):
    """A calibration whose search reports a second basin: the best fit moved along its
    most determined stiffness direction until twice its cost rises by about ``excess``."""
    take = lab_take(1, **FAST, settings=2, readings_per_setting=60)
    real = _search._search

    def search(problem, *args):
        best, state, found = real(problem, *args)
        problem.registration0, problem.marker0 = state
        column = problem.index("stiffness").reshape(-1)
        column = column[column >= 0][0]
        base = _search.data_cost(problem, best.x, {})
        step, other = 1e-3, best.x.copy()
        for _ in range(60):
            other = best.x.copy()
            other[column] += step
            if 2 * (_search.data_cost(problem, other, {}) - base) >= excess:
                break
            step *= 1.5
        copy = _search.Found(
            float(best.cost), type(best)(x=other), found[0].start, state, found[0].residuals
        )
        return best, state, [*found, copy]

    monkeypatch.setattr(_fit, "_search", search)
    return _fit_take(take, seed=0, n_starts=2)


def test_another_basin_within_the_threshold_makes_the_fit_ambiguous(monkeypatch):
    fit = _two_basins(monkeypatch, 2.0)
    assert [b.ambiguous for b in fit.basins] == [False, True]
    assert 2.0 <= fit.basins[1].excess < stiffarm.calibration._basins.ambiguity_threshold()
    assert not fit.success and fit.status == "ambiguous"
    assert "other basin" in fit.message


def test_a_basin_beyond_the_threshold_leaves_the_fit_successful(monkeypatch):
    fit = _two_basins(monkeypatch, 12.0)
    assert fit.basins[1].excess >= 12.0 and not fit.basins[1].ambiguous
    assert fit.success and fit.status == "converged"


def test_a_basin_reads_by_name():
    take = lab_take(3, **FAST, settings=2, readings_per_setting=40)
    fit = _fit_take(take, seed=1, n_starts=3)
    basin = fit.basins[0]
    assert isinstance(basin, stiffarm.Basin)
    assert basin.keys() == ["cost", "excess", "stiffness", "parameters", "starts", "ambiguous"]
    assert basin["stiffness"].shape == fit.stiffness.shape
    np.testing.assert_allclose(basin.parameters["registration"], fit.registration, atol=1e-9)
    with pytest.raises(TypeError, match="not iterable"):
        list(basin)


def test_the_screening_sees_every_kth_sample_and_gives_the_samples_back(monkeypatch):
    # Every k-th sample of every setting while the block runs (at most _SCREEN_SAMPLES per
    # setting), all of them after, even when the block raises; nothing thinned when asked not.
    take = lab_take(3, **FAST, settings=2)
    problem = _fit_take(take, initial=take.truth(), n_starts=1, max_nfev=1)._problem
    lengths = [len(data) for data in problem.settings]
    monkeypatch.setattr(_search, "_SCREEN_SAMPLES", 40)
    every = -(-max(lengths) // 40)
    assert every >= 2
    with _search._thinned(problem) as k:
        assert k == every
        for data, length in zip(problem.settings, lengths):
            assert len(data) == -(-length // every)
        inside = problem.settings[0].tendon_length.copy()
    whole = take.data[0].tendon_length
    assert np.array_equal(inside, whole[::every])
    assert [len(data) for data in problem.settings] == lengths
    with pytest.raises(RuntimeError), _search._thinned(problem):
        raise RuntimeError
    assert [len(data) for data in problem.settings] == lengths
    with _search._thinned(problem, False) as k:
        assert k == 1 and [len(data) for data in problem.settings] == lengths


def test_a_law_under_gravity_is_screened_in_its_own_model_and_keeps_max_nfev():
    # The closed form has neither laws nor loads: a lab take is screened in the model asked
    # for, and the medium pass and the converging fits together stay within max_nfev.
    take = lab_take(3, settings=1, readings_per_setting=40)
    problem = _fit_take(take, initial=take.truth(), n_starts=1, max_nfev=1)._problem
    assert _search._screening(problem) == problem.model
    fit = _fit_take(take, n_starts=2, max_nfev=7, seed=0)
    assert fit.status == "max_evaluations" and fit.nfev <= 7 * 4  # polish: up to 3 restarts


@pytest.mark.slow
def test_the_valley_walk_goes_down_a_displaced_fit_and_keeps_its_budget():
    # A law's fit displaced from its optimum along every parameter: the walk (Gauss-Newton
    # steps shortened by a line search) must take back nearly all the cost the displacement
    # added, stay within the bounds, and spend no more evaluations than it is given.
    take = lab_take(3, settings=1, readings_per_setting=40)
    fit = _fit_take(take, initial=take.truth(), n_starts=1)
    problem, optimum = fit._problem, fit._theta
    lower, upper = problem.vector("lower"), problem.vector("upper")
    rng = np.random.default_rng(4)
    displaced = np.clip(
        optimum + 0.03 * problem.vector("scale") * rng.standard_normal(optimum.size), lower, upper
    )
    _, evaluate = _search._objective(problem, optimum, fit._options)

    def start():
        return SimpleNamespace(x=displaced.copy(), cost=evaluate(displaced), nfev=0)

    added = start().cost - fit.cost
    assert added > 5.0  # the displacement is more than noise
    walked = _search._walk(problem, start(), optimum, fit._options)
    assert walked.cost <= fit.cost + 0.05 * added
    assert np.all((walked.x >= lower) & (walked.x <= upper))
    assert 0 < walked.nfev <= _search._WALK_EVALUATIONS
    short = _search._walk(problem, start(), optimum, dict(fit._options, max_nfev=6))
    assert short.nfev <= 6 and short.cost < start().cost
