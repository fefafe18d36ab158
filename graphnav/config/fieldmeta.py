"""The metadata of a config field: its unit, its one-line description and its bounds.

Every leaf field of a config section carries ``field(metadata=meta(unit, doc, ...))``:
the loader checks the bounds (``gt``/``ge``/``lt``/``le``, :func:`graphnav.config.loader`),
the generated reference (``docs/reference/config.md``, :mod:`graphnav.config.reference`)
prints all of it. The leaf packages (vision, control) write the same keys as a plain dict.
"""

from __future__ import annotations

from typing import Any

__all__ = ["BOUND_KEYS", "DIMENSIONLESS", "meta"]

#: The bound keys and their comparison, as the loader applies them.
BOUND_KEYS = {"gt": ">", "ge": ">=", "lt": "<", "le": "<="}
#: The unit of a ratio, a count, a switch, a choice or a name.
DIMENSIONLESS = "dimensionless"


def meta(unit: str, doc: str, **bounds: float) -> dict[str, Any]:
    """``{"unit": unit, "doc": doc, **bounds}``; ValueError for an empty unit or doc, a
    doc of more than one line, or a bound key other than gt/ge/lt/le."""
    if not unit or not doc.strip() or "\n" in doc:
        raise ValueError(f"meta: a unit and a one-line doc are needed, got {unit!r}, {doc!r}")
    unknown = sorted(set(bounds) - set(BOUND_KEYS))
    if unknown:
        raise ValueError(f"meta: unknown bound {unknown[0]!r} (known: gt, ge, lt, le)")
    return {"unit": unit, "doc": doc, **bounds}
