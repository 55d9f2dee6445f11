"""Errors a user can cause; the CLI turns each into one line and exit status 2."""


class DetError(Exception):
    """Bad input to berrydet: a missing dataset, a foreign checkpoint, a bad option."""
