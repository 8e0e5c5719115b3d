"""The ``maneuver`` command: slew simulation (issues 3, 5 and 6; not implemented yet).

Until those land, the command says so and exits with status 2 instead of pretending.
"""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    print("maneuver: not implemented yet: the transient study, slew integration and viewer "
          "are open issues 3, 5 and 6 (see README, 'Status')", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
