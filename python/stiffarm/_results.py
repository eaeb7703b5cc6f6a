"""What every result object shares: ``result["name"]`` and ``result.keys()``, as
``scipy.optimize.OptimizeResult`` allows."""

from __future__ import annotations

from dataclasses import fields
from typing import Any, List


class Indexable:
    """Mixin of dataclass results: item access by field name."""

    def __getitem__(self, name: str) -> Any:
        """``result["x"]``: the field of that name."""
        return getattr(self, name)

    def keys(self) -> List[str]:
        """The field names."""
        return [f.name for f in fields(self)]  # type: ignore[arg-type]
