"""What goes wrong, said in one line: the user's input (:class:`RetargetError`), or else a fault
of ours, whose traceback goes to the system console beside its one line."""

from __future__ import annotations

import sys
import traceback


class RetargetError(Exception):
    """A problem with the user's input, said in one line that names it (the object, the frame,
    the vertex, the option)."""


def one_line(error: BaseException) -> str:
    """What to tell the user of ``error``: its own line for a :class:`RetargetError`; for any
    other, its type and message, its traceback printed to the system console (stderr) first."""
    if isinstance(error, RetargetError):
        return str(error)
    traceback.print_exception(type(error), error, error.__traceback__, file=sys.stderr)
    return (f"{type(error).__name__}: {error} (a fault of Cloth Retarget: its traceback is in the system "
            "console)")
