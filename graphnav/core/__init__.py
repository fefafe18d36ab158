"""The shared contract: sample and estimate types and their one validation
(:mod:`~graphnav.core.measurements`), the calibrated copy's type
(:mod:`~graphnav.core.calibration`), SE(2), errors and provenance. Imports nothing of
graphnav outside this package."""
