"""What every result object shares, one idiom for the whole package: a frozen dataclass with a
short ``repr``, an HTML table in Jupyter, ``result["name"]`` and ``result.keys()`` as
``scipy.optimize.OptimizeResult`` allows, and no unpacking by position (adding a field never
breaks a caller). Results of something that can fail to converge also carry ``success``,
``status`` and ``message``."""

from __future__ import annotations

from dataclasses import fields
from typing import Any, Iterator, List, Tuple, Type, TypeVar

from . import _display

R = TypeVar("R", bound="Result")


class Result:
    """Mixin of every result dataclass: display, item access by field name, field names."""

    def _headline(self) -> str:
        return ""

    def __repr__(self) -> str:
        return _display.text(type(self).__name__, self._headline(), _display.field_items(self))

    def _repr_html_(self) -> str:
        return _display.html_table(
            type(self).__name__, self._headline(), _display.field_items(self)
        )

    def __getitem__(self, name: str) -> Any:
        """``result["x"]``: the field of that name (``KeyError`` for another name)."""
        if name not in self.field_names():
            raise KeyError(name)
        return getattr(self, name)

    def __iter__(self) -> Iterator[Any]:
        # Results read by name only: a field added later must not shift a caller's unpacking.
        raise TypeError(
            f"a {type(self).__name__} is not iterable: read its fields by name "
            f"(result.keys(): {', '.join(self.field_names())})"
        )

    def keys(self) -> List[str]:
        """The field names, in order."""
        return list(self.field_names())

    @classmethod
    def field_names(cls) -> Tuple[str, ...]:
        """The public field names of this result type, in order."""
        return tuple(f.name for f in fields(cls) if not f.name.startswith("_"))  # type: ignore[arg-type]

    @classmethod
    def _from_fields(cls: Type[R], values: dict) -> R:
        """The result from the core's outputs by name, without the frozen dataclass's
        per-field ``__setattr__`` (a third of the Python wrapper's cost for one
        configuration). ``values`` must hold every field."""
        result = object.__new__(cls)
        result.__dict__.update(values)
        return result
