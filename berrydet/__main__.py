"""``python -m berrydet``: the berrydet command line."""

from .cli import main

main()
