"""Error types shared by both packages.

`InputError` marks a problem with what the user gave us (a file, an argument, an array): command-line tools turn it
into a one-line message on stderr and exit code 2. It subclasses `ValueError`, so library callers that catch
`ValueError` (the contract for bad arrays) also catch it.
"""

from __future__ import annotations

__all__ = ["InputError"]


class InputError(ValueError):
    """Bad user input: a missing/corrupt/truncated file, a wrong dtype or shape, an impossible argument."""
