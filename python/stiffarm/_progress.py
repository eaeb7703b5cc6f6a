"""Progress of long work (``reproduce``, multi-start ``calibrate``, long ``simulate``,
``reachable``): a tqdm bar where tqdm is installed and someone is watching.

``progress=None`` (the default) shows a bar when tqdm is importable and the output is
interactive (a Jupyter kernel, where ``tqdm.auto`` draws a widget, or a terminal on stderr), and
only once the work has run for half a second, so quick calls never flash one. ``False`` shows
nothing, ``True`` a bar even where the output is not interactive (``ImportError`` without tqdm).
"""

from __future__ import annotations

import sys
from typing import Any, Optional

from ._errors import invalid

#: Seconds before a bar appears: quick calls show none.
DELAY = 0.5


def _interactive() -> bool:
    ipython = sys.modules.get("IPython")
    shell = ipython.get_ipython() if ipython is not None else None  # type: ignore[attr-defined]
    if shell is not None and "IPKernelApp" in getattr(shell, "config", {}):
        return True
    isatty = getattr(sys.stderr, "isatty", None)
    return bool(isatty and isatty())


def _tqdm() -> Any:
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    return tqdm


def check(progress: Any) -> Optional[bool]:
    """``progress`` as given, once validated (``None``, ``True`` or ``False``)."""
    if progress is None or isinstance(progress, bool):
        return progress
    raise invalid("progress", f"got {progress!r}, allowed: None (automatic), True or False")


class Bar:
    """A progress bar over ``total`` units, or nothing (every method is then a no-op).

    Used as a context manager, it closes however the work ends (Ctrl-C included)."""

    def __init__(self, progress: Optional[bool], total: float, description: str, unit: str):
        self._bar = None
        show = check(progress)
        tqdm = _tqdm()
        if show and tqdm is None:
            raise ImportError("progress=True needs tqdm: pip install tqdm")
        if tqdm is not None and (show or (show is None and _interactive())):
            self._bar = tqdm(total=total, desc=description, unit=unit, delay=DELAY, leave=False)

    @property
    def shown(self) -> bool:
        """Whether there is a bar (it may not be drawn yet: see :data:`DELAY`)."""
        return self._bar is not None

    def update(self, amount: float = 1) -> None:
        if self._bar is not None:
            self._bar.update(amount)

    def reach(self, value: float) -> None:
        """Move the bar to ``value`` (of its ``total``), e.g. a simulated time."""
        if self._bar is not None and value > self._bar.n:
            self._bar.update(value - self._bar.n)

    def settle(self) -> None:
        """The work took fewer units than the most it could: the total becomes what was done."""
        if self._bar is not None and self._bar.n < self._bar.total:
            self._bar.total = self._bar.n

    def describe(self, text: str) -> None:
        if self._bar is not None:
            self._bar.set_postfix_str(text, refresh=False)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()

    def __enter__(self) -> Bar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
