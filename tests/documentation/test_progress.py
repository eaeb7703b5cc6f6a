"""Long work reports progress through tqdm, and ``progress=False`` silences it.

A recording stand-in for ``tqdm.auto.tqdm`` shows which bars were made and how far each went.
"""

import numpy as np
import pytest
import stiffarm
from stiffarm import _progress, _reproduce, paper


class Recorder:
    made: list = []

    def __init__(self, total, desc, unit, delay, leave):
        self.total, self.desc, self.unit, self.delay, self.n = total, desc, unit, delay, 0
        self.postfix, self.closed = "", False
        Recorder.made.append(self)

    def update(self, amount):
        self.n += amount

    def set_postfix_str(self, text, refresh=True):
        self.postfix = text

    def close(self):
        self.closed = True


@pytest.fixture
def bars(monkeypatch):
    Recorder.made = []
    monkeypatch.setattr(_progress, "_tqdm", lambda: Recorder)
    return Recorder.made


def _fit(**progress):
    arm = paper.hardware_segment()
    tendon = np.linspace(30.0, 15.0, 6)
    data = stiffarm.Measurements(
        tendon,
        position=arm.forward(paper.FIG3_STIFFNESS, tendon, model=stiffarm.Model.exact()).position,
    )
    return stiffarm.calibrate(
        arm, data, 0.3, 3.0, sigma={"position": 0.01}, n_starts=3, seed=0, **progress
    )


def _simulate(**progress):
    controller = stiffarm.StiffnessController(
        paper.control_segment(), 0.05, 2.0, model=stiffarm.Model.paper()
    )
    # About a second of computation: the bar is updated with the callback's 50 ms cadence.
    return stiffarm.simulate(
        controller, np.full(6, 0.5), [0.9, 0.3, 4.5], dt=1e-5, t_max=3.0, tol=1e-9, **progress
    )


def test_a_bar_follows_each_kind_of_long_work(bars):
    fit = _fit(progress=True)
    reach = stiffarm.reachable(
        paper.hardware_arm(),
        0.5,
        2.0,
        60.0,
        n_samples=250_000,
        progress=True,
        model=stiffarm.Model.paper(),
        seed=0,
    )
    boundary = stiffarm.reachable(
        paper.control_segment(),
        0.05,
        2.0,
        5.0,
        n_directions=300,
        progress=True,
        model=stiffarm.Model.paper(),
        seed=0,
    )
    run = _simulate(progress=True)
    calibrate, sample, directions, simulate = bars
    # Three starts screened in the paper's closed form, the two best finished there and the
    # better one once more in the exact model asked for: a step of the bar each.
    assert (calibrate.desc, calibrate.total, calibrate.n) == ("calibrate", 6, 6) and fit.success
    assert (sample.total, sample.n) == (250_000, 250_000) and len(reach.samples) == 250_000
    assert (directions.total, directions.n) == (300, 300) and len(boundary.angles) == 300
    assert simulate.total == 3.0 and 0 < simulate.n <= run.t[-1]
    assert simulate.postfix.startswith("error ")
    assert all(bar.closed and bar.delay == _progress.DELAY for bar in bars)


def test_estimated_sigmas_add_their_refits_to_the_bar(bars):
    arm = paper.hardware_segment()
    tendon = np.linspace(30.0, 15.0, 8)
    position = arm.forward(paper.FIG3_STIFFNESS, tendon, model=stiffarm.Model.exact()).position
    noisy = position + np.random.default_rng(1).normal(0.0, 0.05, position.shape)
    data = stiffarm.Measurements(tendon, position=noisy)
    stiffarm.calibrate(arm, data, 0.3, 3.0, sigma=None, n_starts=1, seed=0, progress=True)
    (bar,) = bars
    # The one start (a step, though one start needs no screening fit), its fit in the closed
    # form, its finish in the exact model, then the two refits with rescaled sigmas.
    assert (bar.total, bar.n) == (5, 5) and bar.closed


def test_progress_false_makes_no_bar_and_the_results_are_the_same(bars):
    quiet = _fit(progress=False)
    stiffarm.reachable(
        paper.hardware_arm(),
        0.5,
        2.0,
        60.0,
        n_samples=1000,
        progress=False,
        model=stiffarm.Model.paper(),
        seed=0,
    )
    _simulate(progress=False)
    assert bars == []
    np.testing.assert_array_equal(quiet.stiffness, _fit(progress=True).stiffness)


def test_automatic_progress_needs_someone_watching(bars, monkeypatch):
    # Under pytest stderr is captured, not a terminal: no bar.
    stiffarm.reachable(
        paper.control_segment(),
        0.05,
        2.0,
        5.0,
        n_directions=30,
        model=stiffarm.Model.paper(),
        seed=0,
    )
    assert bars == []
    monkeypatch.setattr(_progress, "_interactive", lambda: True)
    stiffarm.reachable(
        paper.control_segment(),
        0.05,
        2.0,
        5.0,
        n_directions=30,
        model=stiffarm.Model.paper(),
        seed=0,
    )
    assert len(bars) == 1


def test_a_user_callback_still_runs_beside_the_bar(bars):
    seen = []
    controller = stiffarm.StiffnessController(
        paper.control_segment(), 0.05, 2.0, model=stiffarm.Model.paper()
    )
    stiffarm.simulate(
        controller, np.full(6, 0.5), [0.9, 0.3, 4.5], dt=1e-5, t_max=3.0, tol=1e-9,
        callback=lambda state: seen.append(state["t"]), progress=True,
    )  # fmt: skip
    assert seen and bars[0].n == pytest.approx(seen[-1])


def test_bad_progress_values_are_named():
    with pytest.raises(stiffarm.StiffarmError, match="progress") as error:
        stiffarm.reachable(
            paper.control_segment(),
            0.05,
            2.0,
            5.0,
            progress="yes",
            model=stiffarm.Model.paper(),
            seed=0,
        )
    assert error.value.argument == "progress"
    with pytest.raises(stiffarm.StiffarmError, match="progress"):
        _fit(progress=1)


def test_progress_true_without_tqdm_says_what_to_install(monkeypatch):
    monkeypatch.setattr(_progress, "_tqdm", lambda: None)
    with pytest.raises(ImportError, match="pip install tqdm"):
        stiffarm.reachable(
            paper.control_segment(),
            0.05,
            2.0,
            5.0,
            progress=True,
            model=stiffarm.Model.paper(),
            seed=0,
        )


def test_reproduce_steps_through_the_bar_or_lines(bars, monkeypatch, tmp_path):
    # The figures themselves are drawn by test_reproduce; here only the plumbing, with every
    # step a stand-in that reports itself.
    def step(run):
        for _ in range(2):
            run.done("a step")

    for name in ("_fig3", "_fig4", "_payload_sweep"):
        monkeypatch.setattr(_reproduce, name, step)
    monkeypatch.setattr(_reproduce, "_fig5", lambda run: step(run) or None)
    monkeypatch.setattr(_reproduce, "_control_trials", lambda run, plain: step(run))
    monkeypatch.setattr(_reproduce, "_stiffness_range", lambda run: run.done("a step"))
    _reproduce.reproduce(tmp_path, progress=True)
    assert (bars[0].total, bars[0].n) == (_reproduce.STEPS, _reproduce.STEPS)
    lines = []
    _reproduce.reproduce(tmp_path, progress=lines.append)
    assert len(lines) == _reproduce.STEPS and lines[-1].startswith(
        f"[{_reproduce.STEPS}/{_reproduce.STEPS}] summary table"
    )
    assert len(bars) == 1  # a callable gets lines, no bar
    _reproduce.reproduce(tmp_path, progress=False)
    assert len(bars) == 1


def test_the_bar_is_tqdm_s_automatic_one_when_installed():
    import tqdm.auto  # a test extra

    assert _progress._tqdm() is tqdm.auto.tqdm
