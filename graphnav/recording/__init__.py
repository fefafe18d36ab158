"""Rerun: the one package that imports rerun (recorder, its null twin, the layout)."""

__all__: list[str] = []
