"""Interactive exploration in Jupyter: sliders for the stiffness and the tendon, a live 3-D view
and a readout of the tip (``pip install 'stiffarm[widgets]'``: ipywidgets and matplotlib).

>>> from stiffarm import paper, widgets                      # doctest: +SKIP
>>> widgets.explore(paper.hardware_arm(), paper.TABLE1["II"], 60.0)   # doctest: +SKIP

The view is a matplotlib figure rendered to an image widget on every change, so it works in any
Jupyter front end (no interactive matplotlib backend needed) and headless (the tests drive the
sliders and read the figure back).

An explorer holds a Figure and some twenty widgets; like any widget it lives until it is closed
(the front end may show it at any time), so close it when done: ``explorer.close()``, or
``with widgets.explore(...) as explorer:``.
"""

from __future__ import annotations

import html
import io
import weakref
from typing import Any, Dict, List, Optional

import numpy as np
from numpy.typing import ArrayLike

from ._arm import DEFAULT_MODEL, Arm
from ._arrays import as_choice, as_float_array, as_real, require
from ._core import Model
from ._errors import invalid
from .plotting import check_drawing

__all__ = ["Explorer", "explore"]

#: What one slider moves.
_PER = ("spring", "ring")

#: The stiffness the core accepts, N/mm: the sliders' range stays within it.
_K_RANGE = (1e-100, 1e100)


class _Redraw:
    """A slider's observer: redraws its explorer, which it holds weakly so that the sliders
    (kept by whoever holds one, or by the widget registry until closed) never keep the
    explorer, its Figure and its other widgets alive."""

    __slots__ = ("_explorer",)

    def __init__(self, explorer: Explorer):
        self._explorer = weakref.ref(explorer)

    def __call__(self, _change: object) -> None:
        explorer = self._explorer()
        if explorer is not None:
            explorer.update()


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
        widget: everything, as one ipywidgets box (what Jupyter displays). While it is open it
            keeps the explorer alive, so a displayed view stays live however it was displayed.
        closed: whether :meth:`close` has run.

    Close an explorer when done with it (:meth:`close`, or ``with explore(...) as
    explorer:``): until then the widget registry keeps its widgets, and through them its
    Figure, for the session (a few MB each).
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
        self._closed = False
        self._made: List[Any] = []  # every widget made here, for close()
        self._redraw = _Redraw(self)
        self.sliders: Dict[str, Any] = {}
        self.figure = figure_module.Figure(figsize=(5.5, 5.0), dpi=90)
        try:
            self._build(ipywidgets, k_min, k_max)
            self.update()
        except BaseException:  # no half-built explorer left in the widget registry
            self.close()
            raise

    def _make(self, kind: Any, *args: Any, **kwargs: Any) -> Any:
        widget = kind(*args, **kwargs)
        self._made.append(widget)
        return widget

    def _build(self, ipywidgets: Any, k_min: float, k_max: float) -> None:
        self.figure.add_subplot(projection="3d")
        style = dict(continuous_update=False, readout_format=".3g")
        if self._per == "spring":
            for index in np.ndindex(self.stiffness.shape):
                name = f"k[{index[0]},{index[1]}]"
                self.sliders[name] = self._make(
                    ipywidgets.FloatSlider, value=float(self.stiffness[index]), min=k_min,
                    max=k_max, step=(k_max - k_min) / 200, description=name, **style,
                )  # fmt: skip
        else:
            for segment in range(self.arm.n_segments):
                name = f"ring[{segment}]"
                self.sliders[name] = self._make(
                    ipywidgets.FloatLogSlider, value=1.0, min=-1.0, max=1.0, base=10.0,
                    description=name, **style,
                )  # fmt: skip
        rest = float(np.sum(self.arm.rest_length))
        # The range holds the start, so the slider never moves it (ipywidgets clamps).
        self.sliders["tendon_length"] = self._make(
            ipywidgets.FloatSlider, value=self.tendon_length,
            min=min(0.2 * rest, self.tendon_length), max=max(rest, self.tendon_length),
            step=rest / 400, description="tendon [mm]", **style,
        )  # fmt: skip
        self.image = self._make(ipywidgets.Image, format="png")
        self.readout = self._make(ipywidgets.HTML)
        for slider in self.sliders.values():
            slider.observe(self._redraw, names="value")
        controls = self._make(ipywidgets.VBox, list(self.sliders.values()))
        view = self._make(ipywidgets.VBox, [self.image, self.readout])
        self.widget = self._make(ipywidgets.HBox, [controls, view])
        # The box keeps the explorer (the observers hold it weakly): a view displayed with
        # display(explorer.widget) stays live while the box is open; close() cuts this.
        self.widget._stiffarm_explorer = self

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has run (the widgets are closed and the Figure cleared)."""
        return self._closed

    def close(self) -> None:
        """Close every widget the explorer made (the sliders, the image, the readout, the boxes
        and their layout and style widgets), stop observing the sliders and clear the Figure,
        so that nothing of the explorer outlives the last reference to it. Idempotent; a closed
        explorer no longer redraws (its ``stiffness`` and ``tendon_length`` keep their last
        values)."""
        if self._closed:
            return
        self._closed = True
        for slider in self.sliders.values():
            try:
                slider.unobserve(self._redraw, names="value")
            except ValueError:  # never observed (construction stopped before)
                pass
        for widget in reversed(self._made):
            widget.__dict__.pop("_stiffarm_explorer", None)
            parts = [getattr(widget, name, None) for name in ("layout", "style")]
            widget.close()
            for part in parts:
                if part is not None and hasattr(part, "close"):
                    part.close()
        self._made.clear()
        self.figure.clear()

    def __enter__(self) -> Explorer:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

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
        """Read the sliders, recompute the pose, redraw the view and the readout (nothing once
        closed)."""
        from . import plotting

        if self._closed:
            return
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

        display(repr(self) if self._closed else self.widget)

    def __repr__(self) -> str:
        return (
            f"Explorer({self.arm.n_segments} segments, {len(self.sliders)} sliders, "
            f"tendon {self.tendon_length:g} mm{', closed' if self._closed else ''})"
        )


def explore(
    arm: Arm,
    stiffness: ArrayLike,
    tendon_length: float,
    *,
    k_min: Optional[float] = None,
    k_max: Optional[float] = None,
    per: str = "spring",
    model: Model = DEFAULT_MODEL,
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
        k_min: the spring sliders' lowest stiffness, N/mm, from 1e-100 to the smallest
            starting one (default: a quarter of it, within that range).
        k_max: their highest, N/mm, from the largest starting one to 1e100 (default: twice
            it, within that range).
        per: ``"spring"``, one slider per spring, or ``"ring"``, one per segment scaling its
            starting ring by a factor from 0.1 to 10 (which leaves its bend unchanged in the
            paper's model, where only the ratios bend a segment, and changes how the tendon
            shortens the segments).
        model: the :class:`Model`, as in :meth:`Arm.forward`.
        plates: as in :func:`stiffarm.plotting.plot_arm`.
        exaggerate: as in :func:`stiffarm.plotting.plot_arm`.

    Returns:
        an :class:`Explorer` (its ``sliders`` can be set from code too; close it when done, or
        use it as a context manager).

    Raises:
        StiffarmError: naming the argument and what it allows, for any bad argument: ``arm``
            not an :class:`Arm`; ``stiffness`` not real numbers of the arm's shape or not
            finite and within [1e-100, 1e100] N/mm; ``tendon_length`` not one finite number
            > 0 mm, or shorter than Eq. 18 admits (``TendonTooShortError``); ``k_min`` or
            ``k_max`` not one finite number in their ranges above (and ``k_max > k_min``);
            ``per`` not one of its options or ``model`` not a :class:`Model`
            (``InvalidOptionError``); ``plates`` or ``exaggerate`` as in
            :func:`stiffarm.plotting.plot_arm`. Bools, strings and
            ``None`` are refused wherever a number is expected.
    """
    if not isinstance(arm, Arm):
        raise invalid("arm", f"expected an Arm, got {type(arm).__name__}")
    per = as_choice("per", per, _PER)
    check_drawing(plates, exaggerate, "auto")
    tendon = as_real("tendon_length", tendon_length, low=0.0, low_open=True, unit="mm")
    ring = as_float_array("stiffness", stiffness)
    shape = (arm.n_segments, arm.n_springs)
    if ring.shape == shape[1:] and arm.n_segments == 1:
        ring = ring.reshape(shape)
    if ring.shape != shape:
        raise invalid("stiffness", f"expected N/mm of shape {shape}, got {ring.shape}")
    # One pose at the start: the values, the options' combination and Eq. 18 checked by the
    # core before any widget exists.
    arm.forward(ring, tendon, model=model)
    smallest, largest = float(ring.min()), float(ring.max())
    if k_min is None:
        low = max(smallest / 4.0, _K_RANGE[0])
    else:
        low = as_real("k_min", k_min, low=_K_RANGE[0], unit="N/mm")
        if low > smallest:
            raise invalid(
                "k_min",
                f"got {low:g} N/mm, above the smallest starting stiffness; allowed: "
                f">= {_K_RANGE[0]:g} and <= {smallest:g} N/mm",
            )
    if k_max is None:
        high = min(largest * 2.0, _K_RANGE[1])
    else:
        high = as_real("k_max", k_max, low=0.0, low_open=True, high=_K_RANGE[1], unit="N/mm")
        if high < largest:
            raise invalid(
                "k_max",
                f"got {high:g} N/mm, below the largest starting stiffness; allowed: "
                f">= {largest:g} and <= {_K_RANGE[1]:g} N/mm",
            )
    if not high > low:  # both given, at a uniform starting ring
        raise invalid("k_max", f"got {high:g} N/mm, allowed: > k_min = {low:g} N/mm")
    options = dict(model=model)
    return Explorer(
        arm, ring, float(tendon), low, high, per, options,
        dict(plates=plates, exaggerate=exaggerate),
    )  # fmt: skip
