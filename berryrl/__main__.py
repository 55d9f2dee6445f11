"""``python -m berryrl``: the berryrl command line."""

from .cli import main

main()
