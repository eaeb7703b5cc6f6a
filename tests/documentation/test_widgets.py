"""``stiffarm.widgets.explore`` headless: driving its sliders changes the pose drawn, the image
shown and the readout; a closed explorer leaves nothing behind; every bad argument
is named."""

import gc
import tracemalloc
import weakref

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
import stiffarm  # noqa: E402
from stiffarm import paper  # noqa: E402
from stiffarm.widgets import explore  # noqa: E402


def _drawn_tip(explorer):
    ax = explorer.figure.axes[0]
    (tip,) = [c for c in ax.collections if c.get_gid() == "tip"]
    return np.asarray(tip._offsets3d).ravel()


def test_every_spring_and_the_tendon_have_a_slider_and_the_view_starts_at_the_pose():
    arm = paper.hardware_arm()
    explorer = explore(arm, paper.TABLE1["II"], 60.0, model=stiffarm.Model.paper())
    assert len(explorer.sliders) == 3 * 6 + 1 and "k[2,5]" in explorer.sliders
    assert explorer.image.value[:8] == b"\x89PNG\r\n\x1a\n"
    np.testing.assert_allclose(
        _drawn_tip(explorer),
        arm.forward(paper.TABLE1["II"], 60.0, model=stiffarm.Model.paper()).position,
    )
    assert "tendon force" in explorer.readout.value
    assert type(explorer.widget).__name__ == "HBox" and "19 sliders" in repr(explorer)


def test_moving_a_spring_slider_moves_the_drawn_tip_and_the_image():
    arm = paper.hardware_arm()
    explorer = explore(arm, paper.TABLE1["II"], 60.0, model=stiffarm.Model.paper())
    before_image, before_tip = explorer.image.value, _drawn_tip(explorer)
    explorer.sliders["k[0,3]"].value = 2.5
    expected = paper.TABLE1["II"].copy()
    expected[0, 3] = 2.5
    np.testing.assert_array_equal(explorer.stiffness, expected)
    tip = arm.forward(expected, 60.0, model=stiffarm.Model.paper()).position
    np.testing.assert_allclose(_drawn_tip(explorer), tip)
    assert np.linalg.norm(tip - before_tip) > 0.1  # the pose really moved
    assert explorer.image.value != before_image
    assert f"{tip[0]:.3f}" in explorer.readout.value


def test_the_tendon_slider_and_ring_factors():
    arm = paper.hardware_arm()
    explorer = explore(
        arm,
        paper.TABLE1["I"],
        80.0,
        per="ring",
        model=stiffarm.Model(lengths="paper", collisions="exact"),
    )
    assert sorted(explorer.sliders) == ["ring[0]", "ring[1]", "ring[2]", "tendon_length"]
    explorer.sliders["ring[1]"].value = 2.0
    np.testing.assert_allclose(explorer.stiffness[1], 2.0 * paper.TABLE1["I"][1])
    explorer.sliders["tendon_length"].value = 50.0
    expected = arm.forward(
        explorer.stiffness, 50.0, model=stiffarm.Model(lengths="paper", collisions="exact")
    ).position
    np.testing.assert_allclose(_drawn_tip(explorer), expected)


def test_a_setting_without_a_pose_is_reported_and_the_view_kept():
    arm = paper.hardware_arm()
    explorer = explore(arm, paper.TABLE1["II"], 60.0, model=stiffarm.Model.paper())
    image = explorer.image.value
    explorer.sliders["tendon_length"].value = 19.0  # shorter than Eq. 18 admits
    assert explorer.readout.value.startswith("<b>no pose</b>") and "tendon_length" in (
        explorer.readout.value
    )
    assert explorer.image.value == image


def test_the_start_is_kept_whatever_the_slider_range():
    # A slack tendon beyond the rest lengths' sum: the slider widens instead of clamping it.
    explorer = explore(
        paper.hardware_arm(), paper.TABLE1["II"], 100.0, model=stiffarm.Model.paper()
    )
    assert explorer.tendon_length == 100.0 == explorer.sliders["tendon_length"].value


def test_the_view_follows_the_bend():
    arm = paper.hardware_arm()
    explorer = explore(arm, paper.TABLE1["II"], 60.0, model=stiffarm.Model.paper())
    explorer.sliders["k[0,0]"].value = 0.2  # the base ring's soft side moves to +x's spring
    tip = arm.forward(explorer.stiffness, 60.0, model=stiffarm.Model.paper()).position
    azimuth = np.degrees(np.arctan2(tip[1], tip[0])) - 90.0
    assert explorer.figure.axes[0].azim == pytest.approx(azimuth)


def _tree(widget):
    """A widget and every widget under it: children, layout and style."""
    yield widget
    for name in ("layout", "style"):
        part = getattr(widget, name, None)
        if part is not None:
            yield part
    for child in getattr(widget, "children", ()):
        yield from _tree(child)


def _explorer_made_and_closed():
    explorer = explore(paper.hardware_arm(), paper.TABLE1["II"], 60.0, model=stiffarm.Model.paper())
    explorer.sliders["k[0,3]"].value = 2.5
    widgets = list(_tree(explorer.widget))
    explorer.close()
    return weakref.ref(explorer), widgets


def test_closed_explorers_are_collected_and_leave_no_widget_or_figure():
    figures = plt.get_fignums()
    refs, widgets = [], []
    for _ in range(5):
        ref, made = _explorer_made_and_closed()
        refs.append(ref)
        widgets += made
    gc.collect()
    assert [ref() for ref in refs] == [None] * 5  # the explorers, their Figures with them
    assert len(widgets) >= 5 * 24  # 24 widgets each, and their layouts and styles ...
    assert all(widget.comm is None for widget in widgets)  # ... closed: out of the registry
    assert plt.get_fignums() == figures


@pytest.mark.slow
def test_closed_explorers_hold_no_memory():
    _explorer_made_and_closed()  # the first one fills matplotlib's and NumPy's caches
    gc.collect()
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        for _ in range(10):
            _explorer_made_and_closed()
        gc.collect()
        grown = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    assert grown < 2e6, f"{grown / 1e6:.1f} MB kept by 10 closed explorers"  # 14 MB unclosed


def test_close_is_idempotent_and_stops_the_redraw():
    explorer = explore(paper.hardware_arm(), paper.TABLE1["II"], 60.0, model=stiffarm.Model.paper())
    assert not explorer.closed
    explorer.close()
    explorer.close()
    assert explorer.closed and "closed" in repr(explorer) and not explorer.figure.axes
    slider = explorer.sliders["k[0,3]"]
    slider.value = 2.5  # no observer left: neither the stiffness nor the readout follows
    explorer.update()
    assert explorer.stiffness[0, 3] == paper.TABLE1["II"][0, 3]


def test_the_context_manager_closes_even_on_an_error():
    with pytest.raises(KeyError):
        with explore(
            paper.hardware_arm(), paper.TABLE1["II"], 60.0, model=stiffarm.Model.paper()
        ) as explorer:
            assert explorer.image.comm is not None
            explorer.sliders["no such slider"]
    assert explorer.closed and explorer.image.comm is None and explorer.widget.comm is None


def test_a_held_slider_does_not_keep_an_explorer_closed_widget_by_widget():
    # Closing every widget by hand (as a front end may) and keeping one slider: the slider's
    # observer holds the explorer weakly, so the explorer and its Figure go.
    explorer = explore(paper.hardware_arm(), paper.TABLE1["II"], 60.0, model=stiffarm.Model.paper())
    slider, ref = explorer.sliders["k[0,3]"], weakref.ref(explorer)
    for widget in _tree(explorer.widget):
        widget.close()
    del explorer
    gc.collect()
    assert ref() is None
    slider.value = 2.5  # the observer finds no explorer, and says nothing


def test_an_open_view_stays_live_without_the_explorer():
    # display(explorer.widget), the explorer itself dropped: the open box keeps it.
    explorer = explore(paper.hardware_arm(), paper.TABLE1["II"], 60.0, model=stiffarm.Model.paper())
    box, ref = explorer.widget, weakref.ref(explorer)
    image = explorer.image.value
    del explorer
    gc.collect()
    assert ref() is not None
    box.children[0].children[3].value = 2.5  # k[0,3]
    assert ref().stiffness[0, 3] == 2.5 and box.children[1].children[0].value != image
    ref().close()
    gc.collect()
    assert ref() is None


def test_bad_arguments_are_named():
    arm = paper.hardware_arm()
    for kwargs, name in (
        (dict(per="plate"), "per"),
        (dict(k_min=2.0, k_max=1.0), "k_min"),
        (dict(k_min=0.1, k_max=1.2), "k_max"),
        (dict(k_min=0.0), "k_min"),
        (dict(exaggerate=True), "exaggerate"),
        (dict(plates="glass"), "plates"),
    ):
        with pytest.raises(stiffarm.StiffarmError, match=name):
            explore(arm, paper.TABLE1["II"], 60.0, **kwargs)
    with pytest.raises(stiffarm.StiffarmError, match="stiffness"):
        explore(arm, np.ones(6), 60.0, model=stiffarm.Model.paper())
    with pytest.raises(stiffarm.StiffarmError, match="tendon_length: expected one number"):
        explore(arm, paper.TABLE1["II"], np.array([60.0, 50.0]), model=stiffarm.Model.paper())


_K = paper.TABLE1["II"]  # from 0.52 to 2.35 N/mm
# None is k_min's and k_max's default; complex numbers are refused by the shared coercion, whose
# message names no range.
_NOT_NUMBERS = ("a", b"1", True, False, np.nan, -np.inf, np.ones(2), np.ones((1, 2)), [])
_K_MIN = r"allowed: one finite number >= 1e-100 N/mm"
_K_MAX = r"allowed: one finite number > 0 and <= 1e\+100 N/mm"
_TENDON = r"allowed: one finite number > 0 mm"
_SHAPE = r"expected N/mm of shape \(3, 6\), got "


def _case(argument, message, **kwargs):
    return pytest.param(kwargs, argument, message, id=f"{argument}={kwargs!r}"[:60])


_CASES = [
    *(_case("k_min", _K_MIN, k_min=v) for v in _NOT_NUMBERS),
    *(_case("k_max", _K_MAX, k_max=v) for v in _NOT_NUMBERS),
    *(_case("tendon_length", _TENDON, tendon_length=v) for v in _NOT_NUMBERS + (None,)),
    *(_case(a, r"expected real numbers, got .* complex", **{a: 1 + 2j})
      for a in ("k_min", "k_max", "tendon_length")),
    _case("k_min", r"got -1.0, " + _K_MIN, k_min=-1.0),
    _case("k_min", r"got 1e-200, " + _K_MIN, k_min=1e-200),  # below the core's range
    _case("k_min", r"above the smallest starting stiffness; allowed: >= 1e-100 and <= 0.52 N/mm",
          k_min=1.0),
    _case("k_max", r"got -1.0, " + _K_MAX, k_max=-1.0),
    _case("k_max", r"got 1e\+300, " + _K_MAX, k_max=1e300),
    _case("k_max", r"below the largest starting stiffness; allowed: >= 2.35 and <= 1e\+100 N/mm",
          k_max=1.0),
    _case("k_max", r"got 1 N/mm, allowed: > k_min = 1 N/mm",
          stiffness=np.ones((3, 6)), k_min=1.0, k_max=1.0),
    _case("tendon_length", r"got -3.0, " + _TENDON, tendon_length=-3.0),
    # Eq. 18 (the paper's lengths) refuses a tendon this short; the exact lengths close segments.
    _case("tendon_length", r"\(Eq\. 18\) .* > 20\.43", tendon_length=19.0,
          model=stiffarm.Model.paper()),
    _case("stiffness", r"got None", stiffness=None),
    _case("stiffness", r"expected real numbers", stiffness="a"),
    _case("stiffness", _SHAPE + r"\(\)", stiffness=True),
    _case("stiffness", _SHAPE + r"\(\)", stiffness=np.nan),
    _case("stiffness", _SHAPE + r"\(2, 3, 6\)", stiffness=np.ones((2, 3, 6))),
    _case("stiffness", r"segment 1, spring 1: got NaN, allowed: finite, within \[1e-100",
          stiffness=np.where(np.eye(3, 6) > 0, np.nan, _K)),
    _case("stiffness", r"segment 1, spring 1: got -1.62, allowed", stiffness=-_K),
    _case("arm", r"expected an Arm, got NoneType", arm=None),
    _case("arm", r"expected an Arm, got str", arm="hardware"),
    *(_case("per", r"allowed: 'spring', 'ring'", per=v) for v in (None, True, "plate", 1.0)),
    *(_case("model", r"expected a stiffarm.Model", model=v) for v in (None, True, "a", 1.0)),
    *(_case("plates", r"allowed: 'full', 'outline', 'none'", plates=v) for v in (None, True, 1.0)),
    *(_case("exaggerate", r"allowed: a finite factor >= 1", exaggerate=v)
      for v in _NOT_NUMBERS + (None, 1 + 2j, -1.0, 0.5)),
]  # fmt: skip


@pytest.mark.parametrize("kwargs, argument, message", _CASES)
def test_every_argument_refuses_what_it_does_not_allow_by_name(kwargs, argument, message):
    call = dict(arm=paper.hardware_arm(), stiffness=_K, tendon_length=60.0)
    call.update(kwargs)
    with pytest.raises(stiffarm.StiffarmError, match=message) as info:
        explore(**call)
    assert info.value.argument == argument and str(info.value).startswith(f"{argument}")
