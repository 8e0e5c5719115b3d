"""``maneuver`` subcommands of the viewer (issue 6): none registered yet.

:func:`add_view_commands` registers them on the ``maneuver`` parser; it adds nothing until the
viewer lands, so the command line does not advertise what does not exist.
"""

from __future__ import annotations


def add_view_commands(sub) -> None:
    """Register the viewer's subcommands (``view``, ...) on the subparsers ``sub``."""
    return None
