"""Spring laws: the force of a spring of tunable stiffness 1 N/mm against its
compression, for springs that are not linear (the paper's TPU springs; its first future work).
``Arm(spring_law=...)`` uses them in every mode that takes ``lengths="exact"``; ``calibrate``
can fit a polynomial law's coefficients."""

from __future__ import annotations

from typing import Tuple

import numpy as np
from numpy.typing import ArrayLike

from . import _core
from ._arrays import as_float_array, as_real
from ._errors import invalid


class SpringLaw:
    """A force law per unit tunable stiffness: a spring of stiffness ``k_v`` (N/mm) compressed
    by ``delta = rest_length - length`` (mm, compression positive) pushes with
    ``k_v f(delta)`` N and stores ``k_v W(delta)`` N mm, ``W = integral_0^delta f``, ``f(0) = 0``.

    Make one with :meth:`linear` (``f = delta``, the paper's Eq. 7), :meth:`polynomial` or
    :meth:`table`. A law must stiffen (``f' > 0``) over the compressions a pose uses, which
    keeps each segment's energy convex with one minimum; :meth:`check_stiffening` says where
    it does not.
    """

    __slots__ = ("_core", "_kind", "_parameters")

    def __init__(self) -> None:
        raise TypeError("use SpringLaw.linear(), SpringLaw.polynomial(c) or SpringLaw.table(...)")

    @classmethod
    def _make(cls, core: object, kind: str, parameters: tuple) -> SpringLaw:
        law = object.__new__(cls)
        law._core, law._kind, law._parameters = core, kind, parameters
        return law

    @classmethod
    def linear(cls) -> SpringLaw:
        """``f(delta) = delta``: the paper's linear springs (the default)."""
        return cls._make(_core.SpringLawCore.linear(), "linear", ())

    @classmethod
    def polynomial(cls, coefficients: ArrayLike) -> SpringLaw:
        """``f(delta) = delta + c[0] delta^2 + c[1] delta^3 + ...``, ``c[j]`` in mm^-(j+1).

        ``polynomial([])`` and ``polynomial([0, 0])`` are the linear law. At most 32
        coefficients (degree 33; a measured curve of more detail is a :meth:`table`), whose
        force, slope and energy must be finite for compressions up to 1000 mm either way.
        """
        c = as_float_array("coefficients", coefficients)
        if c.ndim != 1:
            raise invalid("coefficients", f"expected a 1-D sequence, got shape {c.shape}")
        values = [float(v) for v in c]
        core = _core.SpringLawCore.polynomial(values)  # validates before trimming
        while values and values[-1] == 0.0:
            values.pop()
        if not values:
            return cls.linear()
        return cls._make(core, "polynomial", (tuple(values),))

    @classmethod
    def table(cls, compression: ArrayLike, force: ArrayLike) -> SpringLaw:
        """A measured force-compression curve of a spring of stiffness 1 N/mm: compressions
        (mm) and forces (N), both strictly increasing, with ``(0, 0)`` (the rest length)
        among the points.

        Between the points: monotone piecewise-cubic Hermite interpolation (PCHIP, the slopes
        of SciPy's ``PchipInterpolator``), so the curve is C1 and never overshoots the data.
        Beyond them: extended linearly with the end slope (C1; an extrapolation, so measure
        the compressions your poses use).
        """
        x, y = as_float_array("compression", compression), as_float_array("force", force)
        for name, values in (("compression", x), ("force", y)):
            if values.ndim != 1:
                raise invalid(name, f"expected a 1-D sequence, got shape {values.shape}")
        points = (tuple(float(v) for v in x), tuple(float(v) for v in y))
        core = _core.SpringLawCore.table(list(points[0]), list(points[1]))
        return cls._make(core, "table", points)

    @property
    def coefficients(self) -> Tuple[float, ...]:
        """A polynomial law's ``c`` (mm^-(j+1)); empty for the linear law and a table."""
        return self._parameters[0] if self._kind == "polynomial" else ()

    @property
    def kind(self) -> str:
        """``"linear"``, ``"polynomial"`` or ``"table"``."""
        return self._kind

    def _evaluate(self, delta: ArrayLike, name: str) -> np.ndarray:
        """The core's ``name`` (``force``, ``slope`` or ``energy``) at ``delta``, its shape."""
        d = as_float_array("delta", delta)
        flat = np.ascontiguousarray(d).reshape(-1)
        return self._core.evaluate(flat)[name].reshape(d.shape)

    def force(self, delta: ArrayLike) -> np.ndarray:
        """``f(delta)``: the force (N) of a 1 N/mm spring at compression ``delta`` (mm), any
        shape."""
        return self._evaluate(delta, "force")

    def stiffness(self, delta: ArrayLike) -> np.ndarray:
        """``f'(delta)``: the tangent stiffness of a 1 N/mm spring (dimensionless; times
        ``k_v`` it is N/mm)."""
        return self._evaluate(delta, "slope")

    def energy(self, delta: ArrayLike) -> np.ndarray:
        """``W(delta)``: the energy (N mm) stored by a 1 N/mm spring at compression ``delta``."""
        return self._evaluate(delta, "energy")

    def check_stiffening(self, low: float, high: float) -> None:
        """Raise :class:`StiffarmError` (argument ``spring_law``) unless ``f' > 0`` over the
        compressions ``low..high`` mm, naming where it fails (exact: end points and the
        critical points of ``f'``)."""
        self._core.check_stiffening(
            as_real("low", low, unit="mm"), as_real("high", high, unit="mm")
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SpringLaw):
            return NotImplemented
        return (self._kind, self._parameters) == (other._kind, other._parameters)

    def __hash__(self) -> int:
        return hash((self._kind, self._parameters))

    def __repr__(self) -> str:
        if self._kind == "linear":
            return "SpringLaw.linear()"
        if self._kind == "polynomial":
            return f"SpringLaw.polynomial({list(self._parameters[0])})"
        x, y = self._parameters
        return f"SpringLaw.table({len(x)} points, compression {x[0]}..{x[-1]} mm)"

    def __reduce__(self):
        return (_rebuild, (self._kind, self._parameters))


def _rebuild(kind: str, parameters: tuple) -> SpringLaw:
    if kind == "linear":
        return SpringLaw.linear()
    if kind == "polynomial":
        return SpringLaw.polynomial(parameters[0])
    return SpringLaw.table(*parameters)
