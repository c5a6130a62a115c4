"""Errors a user can act on: the CLI prints them as one line and exits with code 2."""


class UserError(Exception):
    """Bad input or an unusable environment (a missing folder, a mismatched config, a full disk)."""
