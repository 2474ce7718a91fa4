"""The dynamics pass over a run's frames, for one garment on one target: its own simulation,
guided by the geometric result, segment by segment (segments.py).

At every frame the geometric retarget (steps 2-6) is the guide. Each running segment has its own
simulation state (at most two run at a frame: a segment's own, and the next one's warm-up); the
cloth written at a frame is its segment's simulation, faded into the next segment's over the
fade. Around the rest frame the written cloth fades back to the geometric result, which is the
target cloth as dressed there. The simulation itself is the solver's (dynamics.py), behind the
small protocol below, and so are the obstacles it keeps out of (the body, the garments beneath);
the caller pushes the written cloth out of them (a fade between two simulations outside a curved
surface can dip into it: retarget.Retargeter.settle).
"""

from __future__ import annotations

from typing import Callable, Protocol, Sequence

import numpy as np

from .collision import BodySurface
from .segments import FADE_FRAMES, Segments, smoothstep

#: An obstacle of one frame: a surface and the clearance (N,) kept from it.
Obstacle = tuple[BodySurface, np.ndarray]


class Solver(Protocol):
    """One garment's simulation: what the rest frame fixes (its model and material) is inside."""

    def start(self, positions: np.ndarray, velocities: np.ndarray) -> object:
        """A state at ``positions`` (N, 3) moving at ``velocities`` (N, 3) (m/s)."""

    def step(self, state: object, guide: np.ndarray, obstacles: Sequence[Obstacle]) -> object:
        """The state one frame later, guided by ``guide`` (N, 3), kept out of ``obstacles``."""

    def positions(self, state: object) -> np.ndarray:
        """The cloth (N, 3) of ``state``."""


class GuidedPass:
    """The pass of one cell over the frames a process computes, in order.

    Feed it every frame from :meth:`Segments.first_needed` of the first frame to write on, in
    order (:meth:`advance`). ``frame_seconds`` is the time from one frame to the next.
    """

    def __init__(self, solver: Solver, segments: Segments, rest_frame: int, frame_seconds: float):
        self.solver, self.segments, self.rest_frame = solver, segments, rest_frame
        self._frame_seconds = frame_seconds
        self._states: dict[int, object] = {}  # by segment index: the simulations running
        self._last: tuple[int, np.ndarray] | None = None  # the last frame's guide: a start's velocity

    def advance(self, frame: int, guide: np.ndarray, obstacles: Callable[[int], Sequence[Obstacle]]
                ) -> np.ndarray | None:
        """The cloth (N, 3) written at ``frame``, before its push out of the obstacles (None at a
        frame only read for what follows),
        from the guide (N, 3) of the frame; ``obstacles(segment)`` are what a running segment's
        simulation keeps out of (the garments beneath as that segment's simulation has them, and
        the body), asked only for the simulations stepped."""
        for segment in self.segments.running(frame):
            if segment.start == frame:
                self._states[segment.index] = self.solver.start(guide, self._start_velocity(frame, guide))
            elif segment.index in self._states:
                self._states[segment.index] = self.solver.step(self._states[segment.index], guide,
                                                               obstacles(segment.index))
        own = self.segments.of(frame).index
        for index in [index for index in self._states if index < own]:
            del self._states[index]  # that segment's frames are written
        self._last = (frame, guide)
        if own not in self._states:
            return None
        cloth = self.positions(own)
        fade = self.segments.fade(frame)
        if fade > 0.0:
            cloth = (1.0 - fade) * cloth + fade * self.positions(own + 1)
        back = self.rest_fade(frame)
        if back < 1.0:
            cloth = guide + back * (cloth - guide)
        return cloth

    def has(self, segment: int) -> bool:
        """Whether ``segment``'s simulation runs in this process at the last frame."""
        return segment in self._states

    def positions(self, segment: int) -> np.ndarray:
        """The cloth (N, 3) of a running segment's simulation at the last frame."""
        return self.solver.positions(self._states[segment])

    def rest_fade(self, frame: int) -> float:
        """How much of the simulation the cloth at ``frame`` shows: 0 at the rest frame (the
        target cloth as dressed), rising smoothly to 1 over a fade's length on either side."""
        return smoothstep(abs(frame - self.rest_frame) / FADE_FRAMES)

    def _start_velocity(self, frame: int, guide: np.ndarray) -> np.ndarray:
        """A simulation starts moving as the guide does; at the range's first frame, at rest."""
        if frame == self.segments.first:
            return np.zeros_like(guide)
        if self._last is None or self._last[0] != frame - 1:
            raise ValueError(f"the pass starts a simulation at frame {frame} without the frame before "
                             "(start from Segments.first_needed)")
        return (guide - self._last[1]) / self._frame_seconds
