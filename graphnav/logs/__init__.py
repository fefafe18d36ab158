"""The run log, graphnav's one interchange format (:mod:`.runlog`), and its stored
camera frames (:mod:`.images`)."""

__all__: list[str] = []
