"""``modal-db`` subcommands of the modal database (issue 4): none yet.

:func:`add_database_commands` registers them on the ``modal-db`` parser; it adds nothing until
the database lands, so the command line does not advertise what does not exist.
"""

from __future__ import annotations


def add_database_commands(sub) -> None:
    """Register ``build``, ``info``, ``verify`` and ``plot`` on the subparsers ``sub``."""
    return None
