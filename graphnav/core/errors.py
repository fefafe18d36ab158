"""User-facing errors: the CLI prints their one-line message and exits 2."""

__all__ = ["EstimatorError", "UserError"]


class UserError(Exception):
    """Bad input from the user (missing file, bad option, unreadable run log)."""


class EstimatorError(RuntimeError):
    """A back-end could not continue on valid input (e.g. the smoother's GTSAM solve
    failed even after re-initialising its window). The CLI prints the one-line
    message and exits 1 (not a user error)."""
