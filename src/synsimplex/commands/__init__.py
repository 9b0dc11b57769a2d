"""CLI commands, one module each, each exposing ``register(subparsers)``.

A handler receives the parsed ``argparse.Namespace`` and returns the exit status.
Invalid user input is reported as ``error: <message naming the field and value>`` on stderr
with exit status 2 (see :func:`fail`).
"""

from __future__ import annotations

import sys


def fail(message: str, status: int = 2) -> int:
    """Print a one-line error to stderr and return the exit status."""
    print(f"error: {message}", file=sys.stderr)
    return status
