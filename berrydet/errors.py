"""Errors a user can cause; the CLI turns each into one line and exit status 2."""

from berrydata.errors import BerryError


class DetError(BerryError):
    """Bad input to berrydet: a missing dataset, a foreign checkpoint, a bad option."""
