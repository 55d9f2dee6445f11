"""Errors a user can cause. The CLI turns each into one line and exit status 2."""


class BerryError(Exception):
    """Base class: a problem with the user's input, reported as one line."""


class RecipeError(BerryError, ValueError):
    """A recipe (TOML or flags) names an unknown key or holds a bad value."""


class DatasetError(BerryError):
    """A dataset folder is missing, foreign, incomplete or malformed."""


class RendererError(BerryError):
    """A rendering backend cannot be used here (no OpenGL library, context or device)."""
