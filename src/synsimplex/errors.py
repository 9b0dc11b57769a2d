"""The one base of every error synsimplex raises on bad input (docs/design.md "Errors").

Each module's error (``GraphError``, ``ShieldError``, ``SpecError``, ...) subclasses :class:`Error`
and, where it did before, ``ValueError``, so ``except synsimplex.Error`` catches any of them and
existing ``except ValueError`` callers keep working.
"""

from __future__ import annotations


class Error(Exception):
    """Base of synsimplex's input and configuration errors; the message names the field and the value."""
