"""berryrl's user-facing errors: the CLI prints them as one line and exits with status 2."""

from berrydata.errors import BerryError


class RLError(BerryError, ValueError):
    """Bad options, a bad checkpoint or a bad run folder."""
