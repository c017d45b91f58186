"""``python -m tactloc.cli``."""

from tactloc.cli import entry

entry()
