"""``stiffarm.widgets.explore`` headless: driving its sliders changes the pose drawn, the image
shown and the readout (issue 19)."""

import matplotlib

matplotlib.use("Agg")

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
    explorer = explore(arm, paper.TABLE1["II"], 60.0)
    assert len(explorer.sliders) == 3 * 6 + 1 and "k[2,5]" in explorer.sliders
    assert explorer.image.value[:8] == b"\x89PNG\r\n\x1a\n"
    np.testing.assert_allclose(_drawn_tip(explorer), arm.forward(paper.TABLE1["II"], 60.0).position)
    assert "tendon force" in explorer.readout.value
    assert type(explorer.widget).__name__ == "HBox" and "19 sliders" in repr(explorer)


def test_moving_a_spring_slider_moves_the_drawn_tip_and_the_image():
    arm = paper.hardware_arm()
    explorer = explore(arm, paper.TABLE1["II"], 60.0)
    before_image, before_tip = explorer.image.value, _drawn_tip(explorer)
    explorer.sliders["k[0,3]"].value = 2.5
    expected = paper.TABLE1["II"].copy()
    expected[0, 3] = 2.5
    np.testing.assert_array_equal(explorer.stiffness, expected)
    tip = arm.forward(expected, 60.0).position
    np.testing.assert_allclose(_drawn_tip(explorer), tip)
    assert np.linalg.norm(tip - before_tip) > 0.1  # the pose really moved
    assert explorer.image.value != before_image
    assert f"{tip[0]:.3f}" in explorer.readout.value


def test_the_tendon_slider_and_ring_factors():
    arm = paper.hardware_arm()
    explorer = explore(arm, paper.TABLE1["I"], 80.0, per="ring", workspace="exact")
    assert sorted(explorer.sliders) == ["ring[0]", "ring[1]", "ring[2]", "tendon_length"]
    explorer.sliders["ring[1]"].value = 2.0
    np.testing.assert_allclose(explorer.stiffness[1], 2.0 * paper.TABLE1["I"][1])
    explorer.sliders["tendon_length"].value = 50.0
    expected = arm.forward(explorer.stiffness, 50.0, workspace="exact").position
    np.testing.assert_allclose(_drawn_tip(explorer), expected)


def test_a_setting_without_a_pose_is_reported_and_the_view_kept():
    arm = paper.hardware_arm()
    explorer = explore(arm, paper.TABLE1["II"], 60.0)
    image = explorer.image.value
    explorer.sliders["tendon_length"].value = 19.0  # shorter than Eq. 18 admits
    assert explorer.readout.value.startswith("<b>no pose</b>") and "tendon_length" in (
        explorer.readout.value
    )
    assert explorer.image.value == image


def test_the_start_is_kept_whatever_the_slider_range():
    # A slack tendon beyond the rest lengths' sum: the slider widens instead of clamping it.
    explorer = explore(paper.hardware_arm(), paper.TABLE1["II"], 100.0)
    assert explorer.tendon_length == 100.0 == explorer.sliders["tendon_length"].value


def test_the_view_follows_the_bend():
    arm = paper.hardware_arm()
    explorer = explore(arm, paper.TABLE1["II"], 60.0)
    explorer.sliders["k[0,0]"].value = 0.2  # the base ring's soft side moves to +x's spring
    tip = arm.forward(explorer.stiffness, 60.0).position
    azimuth = np.degrees(np.arctan2(tip[1], tip[0])) - 90.0
    assert explorer.figure.axes[0].azim == pytest.approx(azimuth)


def test_bad_arguments_are_named():
    arm = paper.hardware_arm()
    for kwargs, name in (
        (dict(per="plate"), "per"),
        (dict(k_min=2.0, k_max=1.0), "k_max"),
        (dict(k_min=1.0, k_max=1.2), "stiffness"),
        (dict(k_min=0.0), "k_min"),
        (dict(exaggerate=True), "exaggerate"),
        (dict(plates="glass"), "plates"),
    ):
        with pytest.raises(stiffarm.StiffarmError, match=name):
            explore(arm, paper.TABLE1["II"], 60.0, **kwargs)
    with pytest.raises(stiffarm.StiffarmError, match="stiffness"):
        explore(arm, np.ones(6), 60.0)
    with pytest.raises(stiffarm.StiffarmError, match="one length"):
        explore(arm, paper.TABLE1["II"], np.array([60.0, 50.0]))
