"""A long computation of the core as a generator that yields after each of its steps (the name
of the step just done: "register the bodies"), so that the add-on can show its progress and stop
between two steps; its result is the generator's return value. :func:`finished` runs one to the
end."""

from __future__ import annotations

from typing import Generator, TypeVar

Result = TypeVar("Result")

NamedSteps = Generator[str, None, Result]


def finished(steps: NamedSteps[Result]) -> Result:
    """The result of ``steps``, all of them run."""
    while True:
        try:
            next(steps)
        except StopIteration as done:
            return done.value
