"""``python -m tactloc.cli``."""

from tactloc.cli import main

main()
