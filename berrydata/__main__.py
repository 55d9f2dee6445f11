"""``python -m berrydata``: the berrydata command line."""

from .cli import main

main()
