"""Interactive exploration in Jupyter: sliders for the stiffness and the tendon, a live 3-D view
and a readout of the tip (``pip install 'stiffarm[widgets]'``: ipywidgets and matplotlib).

>>> from stiffarm import paper, widgets                      # doctest: +SKIP
>>> widgets.explore(paper.hardware_arm(), paper.TABLE1["II"], 60.0)   # doctest: +SKIP

The view is a matplotlib figure rendered to an image widget on every change, so it works in any
Jupyter front end (no interactive matplotlib backend needed) and headless (the tests drive the
sliders and read the figure back).
"""

from __future__ import annotations

import html
import io
from typing import Any, Dict, Optional

import numpy as np
from numpy.typing import ArrayLike

from ._arm import Arm
from ._arrays import as_float_array, require
from ._errors import invalid
from .plotting import check_drawing

__all__ = ["Explorer", "explore"]

#: What one slider moves.
_PER = ("spring", "ring")


class Explorer:
    """Sliders, a live 3-D view and a readout of one arm (from :func:`explore`).

    Attributes:
        arm: the :class:`Arm` explored.
        stiffness: ``(n_segments, n_springs)`` the stiffness the sliders now set, N/mm.
        tendon_length: the tendon length they now set, mm.
        sliders: by name: ``"k[i,j]"`` (segment ``i``, spring ``j``, N/mm) or ``"ring[i]"``
            (a factor on segment ``i``'s starting ring), and ``"tendon_length"`` (mm).
        figure: the matplotlib Figure of the view (redrawn on every change).
        image: the ``ipywidgets.Image`` showing it.
        readout: the ``ipywidgets.HTML`` with the tip position, orientation and tendon force,
            or the error a setting raised (the last pose stays drawn).
        widget: everything, as one ipywidgets box (what Jupyter displays).
    """

    def __init__(
        self,
        arm: Arm,
        stiffness: np.ndarray,
        tendon_length: float,
        k_min: float,
        k_max: float,
        per: str,
        options: Dict[str, Any],
        draw: Dict[str, Any],
    ):
        ipywidgets: Any = require("ipywidgets", "widgets", "stiffarm.widgets")
        figure_module: Any = require("matplotlib.figure", "widgets", "stiffarm.widgets")
        self.arm = arm
        self._start = stiffness.copy()
        self.stiffness = stiffness.copy()
        self.tendon_length = float(tendon_length)
        self._per, self._options, self._draw = per, options, draw
        self.figure = figure_module.Figure(figsize=(5.5, 5.0), dpi=90)
        self.figure.add_subplot(projection="3d")
        self.sliders: Dict[str, Any] = {}
        style = dict(continuous_update=False, readout_format=".3g")
        if per == "spring":
            for index in np.ndindex(stiffness.shape):
                name = f"k[{index[0]},{index[1]}]"
                self.sliders[name] = ipywidgets.FloatSlider(
                    value=float(stiffness[index]), min=k_min, max=k_max,
                    step=(k_max - k_min) / 200, description=name, **style,
                )  # fmt: skip
        else:
            for segment in range(arm.n_segments):
                name = f"ring[{segment}]"
                self.sliders[name] = ipywidgets.FloatLogSlider(
                    value=1.0, min=-1.0, max=1.0, base=10.0, description=name, **style
                )
        rest = float(np.sum(arm.rest_length))
        # The range holds the start, so the slider never moves it (ipywidgets clamps).
        self.sliders["tendon_length"] = ipywidgets.FloatSlider(
            value=self.tendon_length, min=min(0.2 * rest, self.tendon_length),
            max=max(rest, self.tendon_length), step=rest / 400, description="tendon [mm]",
            **style,
        )  # fmt: skip
        self.image = ipywidgets.Image(format="png")
        self.readout = ipywidgets.HTML()
        for slider in self.sliders.values():
            slider.observe(lambda _change: self.update(), names="value")
        controls = ipywidgets.VBox(list(self.sliders.values()))
        self.widget = ipywidgets.HBox([controls, ipywidgets.VBox([self.image, self.readout])])
        self.update()

    def _from_sliders(self) -> None:
        if self._per == "spring":
            for index in np.ndindex(self.stiffness.shape):
                self.stiffness[index] = self.sliders[f"k[{index[0]},{index[1]}]"].value
        else:
            for segment in range(self.arm.n_segments):
                factor = self.sliders[f"ring[{segment}]"].value
                self.stiffness[segment] = factor * self._start[segment]
        self.tendon_length = float(self.sliders["tendon_length"].value)

    def update(self) -> None:
        """Read the sliders, recompute the pose, redraw the view and the readout."""
        from . import plotting

        self._from_sliders()
        try:
            pose = self.arm.forward(self.stiffness, self.tendon_length, **self._options)
        except ValueError as error:  # a setting without a pose: say why, keep the last view
            self.readout.value = f"<b>no pose</b>: {html.escape(str(error))}"
            return
        ax = self.figure.axes[0]
        ax.cla()
        # The image cannot be turned by hand: the view follows the bend as it swings.
        plotting.plot_arm(
            self.arm, self.stiffness, self.tendon_length, ax, view="auto", **self._options,
            **self._draw,
        )  # fmt: skip
        buffer = io.BytesIO()
        self.figure.savefig(buffer, format="png")
        self.image.value = buffer.getvalue()
        position = ", ".join(f"{v:.3f}" for v in pose.position)
        quaternion = ", ".join(f"{v:.4f}" for v in pose.quaternion)
        limits = [str(i) for i, hit in enumerate(pose.at_limit) if hit]
        self.readout.value = (
            f"tip <b>[{position}]</b> mm<br>quaternion [{quaternion}]<br>"
            f"tendon force <b>{float(pose.tendon_force):.4g} N</b>, energy "
            f"{float(pose.energy):.4g} N mm<br>at the plate limit: "
            f"{', '.join(limits) if limits else 'no segment'}"
        )

    def _ipython_display_(self) -> None:
        from IPython.display import display

        display(self.widget)

    def __repr__(self) -> str:
        return (
            f"Explorer({self.arm.n_segments} segments, {len(self.sliders)} sliders, "
            f"tendon {self.tendon_length:g} mm)"
        )


def explore(
    arm: Arm,
    stiffness: ArrayLike,
    tendon_length: float,
    *,
    k_min: Optional[float] = None,
    k_max: Optional[float] = None,
    per: str = "spring",
    lengths: str = "paper",
    workspace: str = "project",
    plates: str = "outline",
    exaggerate: float = 1.0,
) -> Explorer:
    """Sliders for the stiffness and the tendon of ``arm``, a live 3-D view and a readout of
    the tip position and tendon force; display the result in Jupyter.

    Args:
        arm: the :class:`Arm`.
        stiffness: the starting ``(n_segments, n_springs)`` N/mm (``(n_springs,)`` for one
            segment).
        tendon_length: the starting tendon length, mm (the slider spans 20-100% of the rest
            lengths' sum, widened to hold the start).
        k_min: the spring sliders' lowest stiffness, N/mm (default: a quarter of the
            smallest starting one).
        k_max: their highest (default: twice the largest starting one).
        per: ``"spring"``, one slider per spring, or ``"ring"``, one per segment scaling its
            starting ring by a factor from 0.1 to 10 (which leaves its bend unchanged in the
            paper's model, where only the ratios bend a segment, and changes how the tendon
            shortens the segments).
        lengths: the model, as in :meth:`Arm.forward`.
        workspace: the plate limit, as in :meth:`Arm.forward`.
        plates: as in :func:`stiffarm.plotting.plot_arm`.
        exaggerate: as in :func:`stiffarm.plotting.plot_arm`.

    Returns:
        an :class:`Explorer` (its ``sliders`` can be set from code too).
    """
    if not isinstance(arm, Arm):
        raise invalid("arm", f"expected an Arm, got {type(arm).__name__}")
    if not isinstance(per, str) or per not in _PER:
        raise invalid("per", f"got {per!r}, allowed: {', '.join(map(repr, _PER))}")
    check_drawing(plates, exaggerate, "auto")
    tendon = as_float_array("tendon_length", tendon_length)
    if tendon.ndim != 0:
        raise invalid("tendon_length", f"expected one length in mm, got shape {tendon.shape}")
    ring = as_float_array("stiffness", stiffness)
    shape = (arm.n_segments, arm.n_springs)
    if ring.shape == shape[1:] and arm.n_segments == 1:
        ring = ring.reshape(shape)
    if ring.shape != shape:
        raise invalid("stiffness", f"expected N/mm of shape {shape}, got {ring.shape}")
    # One pose at the start: every input checked by the core before any widget exists.
    arm.forward(ring, tendon, lengths=lengths, workspace=workspace)
    low = float(ring.min()) / 4.0 if k_min is None else float(k_min)
    high = float(ring.max()) * 2.0 if k_max is None else float(k_max)
    if not (np.isfinite(low) and low > 0.0):
        raise invalid("k_min", f"got {low!r}, allowed: a finite stiffness > 0 N/mm")
    if not (np.isfinite(high) and high > low):
        raise invalid("k_max", f"got {high!r}, allowed: finite and > k_min = {low:g} N/mm")
    if np.any(ring < low) or np.any(ring > high):
        raise invalid("stiffness", f"the starting ring must lie within [{low:g}, {high:g}] N/mm")
    options = dict(lengths=lengths, workspace=workspace)
    return Explorer(
        arm, ring, float(tendon), low, high, per, options,
        dict(plates=plates, exaggerate=exaggerate),
    )  # fmt: skip
