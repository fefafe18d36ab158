"""Experiments over many runs: compare, report, figures, budget, sweep, faults and
bench, sharing one executor (docs/design/layering.md)."""

__all__: list[str] = []
