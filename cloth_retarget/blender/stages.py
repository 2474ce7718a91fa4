"""A long step as a generator that yields its progress: the modal UI runs it one step per timer
tick (with Esc between steps), the command and the tests all at once, both through :class:`Driver`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Generator, Generic, TypeVar

Result = TypeVar("Result")


@dataclass(frozen=True)
class Progress:
    stage: str  #: "compile", "drape", "fit", "bake", "retarget", ...
    done: int
    total: int
    unit: str = "frame"
    subject: str = ""  #: the object the stage works on, where it is one of several ("Man Skirt")
    detail: str = ""  #: what the step just done was, where the unit does not say ("register the bodies")

    def text(self) -> str:
        """For the status bar: ``drape 'Man Skirt' frame 12/40``."""
        return f"{self.stage}{self._subject()} {self.unit} {self.done}/{self.total}{self._detail()}"

    def line(self) -> str:
        """For the command's output: ``drape 'Man Skirt' 12/40 frames``."""
        return f"{self.stage}{self._subject()} {self.done}/{self.total} {self.unit}s{self._detail()}"

    def _subject(self) -> str:
        return f" '{self.subject}'" if self.subject else ""

    def _detail(self) -> str:
        return f": {self.detail}" if self.detail else ""

    def as_dict(self) -> dict:
        return {"stage": self.stage, "done": self.done, "total": self.total, "unit": self.unit,
                "subject": self.subject, "detail": self.detail}


Steps = Generator[Progress, None, Result]


class Driver(Generic[Result]):
    """Drives a stage generator: one step per :meth:`step`, or all of it with :meth:`run`."""

    def __init__(self, steps: Steps):
        self._steps = steps
        self.progress: Progress | None = None
        self.result: Result | None = None

    def step(self) -> bool:
        """Advance one step; False once finished (then :attr:`result` holds what it returned)."""
        try:
            self.progress = next(self._steps)
            return True
        except StopIteration as finished:
            self.result = finished.value
            return False

    def run(self, on_progress: Callable[[Progress], None] | None = None) -> Result:
        try:
            while self.step():
                if on_progress is not None:
                    on_progress(self.progress)
        except BaseException:
            self.cancel()  # an interruption between two steps still cleans up now
            raise
        return self.result

    def cancel(self) -> None:
        """Stop between steps: nothing written is kept (the generator's cleanup runs)."""
        self._steps.close()
