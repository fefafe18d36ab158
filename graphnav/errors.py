"""User-facing errors: the CLI prints their one-line message and exits 2."""


class UserError(Exception):
    """Bad input from the user (missing file, bad option, unreadable run log)."""
