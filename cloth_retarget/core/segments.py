"""The frame range in segments, fixed by the range itself, so that a run's result does not depend
on how its frames are shared among processes or a farm's tasks.

The dynamics pass (guided.py) carries state from frame to frame, so a process that starts in the
middle of the range cannot know what came before. Instead, every segment's simulation starts
from the geometric result :data:`WARM_UP_FRAMES` frames before the segment's first frame (a
warm-up, whose frames only the segment before writes: long enough for the simulation to forget
where it started), and over the last :data:`FADE_FRAMES` of them the segment before fades into
it. Each
segment's cloth then depends only on the range and the inputs: one process, three, or a farm's
tasks in any order give the same bits, and the seam between two segments is a fade between two
smooth motions, not a jump.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: A segment's frames: a simulation runs this long between two fades.
SEGMENT_FRAMES = 48
#: Frames a segment's simulation runs before its first frame.
WARM_UP_FRAMES = 16
#: The last frames of a segment's warm-up, over which the segment before fades into it.
FADE_FRAMES = 8


@dataclass(frozen=True, order=True)
class Segment:
    """Frames ``first..last`` (inclusive) of a range, its simulation started at ``start``."""

    index: int
    first: int
    last: int
    start: int  #: where its simulation starts: its warm-up's first frame (never before the range)

    @property
    def fade_first(self) -> int:
        """The first frame that fades into the next segment (past ``last`` for the last one)."""
        return self.last + 1 - FADE_FRAMES


@dataclass(frozen=True)
class Segments:
    """The segments of the range ``first..last``: :data:`SEGMENT_FRAMES` long from the first
    frame on, the last one taking a remainder shorter than half a segment."""

    first: int
    last: int

    @property
    def all(self) -> tuple[Segment, ...]:
        count = max(1, round((self.last - self.first + 1) / SEGMENT_FRAMES))
        bounds = [self.first + i * SEGMENT_FRAMES for i in range(count)] + [self.last + 1]
        return tuple(Segment(i, bounds[i], bounds[i + 1] - 1, max(self.first, bounds[i] - WARM_UP_FRAMES))
                     for i in range(count))

    def of(self, frame: int) -> Segment:
        """The segment that writes ``frame``."""
        segments = self.all
        index = min(len(segments) - 1, max(0, (frame - self.first) // SEGMENT_FRAMES))
        return segments[index]

    def running(self, frame: int) -> tuple[Segment, ...]:
        """The segments whose simulation runs at ``frame``: its own, and the next one where the
        frame is in its warm-up."""
        own = self.of(frame)
        following = [s for s in self.all if s.index == own.index + 1 and s.start <= frame]
        return (own, *following)

    def fade(self, frame: int) -> float:
        """How much of the next segment's cloth ``frame`` shows (0 outside a fade): rising smoothly
        from 0 at the fade's first frame towards 1 at the next segment's first frame."""
        own = self.of(frame)
        if own.index == len(self.all) - 1 or frame < own.fade_first:
            return 0.0
        return smoothstep((frame - own.fade_first) / FADE_FRAMES)

    def first_needed(self, frame: int) -> int:
        """The first frame a process must compute to write frames from ``frame`` on: the frame
        before the start of the simulation of the segment that writes it (its starting velocity),
        never before the range."""
        return max(self.first, self.of(frame).start - 1)


def smoothstep(x: float) -> float:
    """0 at 0, 1 at 1, flat at both ends (3x^2 - 2x^3), clamped outside."""
    x = min(1.0, max(0.0, x))
    return x * x * (3.0 - 2.0 * x)


def segment_bounds(first: int, last: int, groups: int) -> list[tuple[int, int]]:
    """``groups`` runs of consecutive whole segments covering ``first..last`` (fewer where there
    are fewer segments), as (first frame, last frame): the chunks a shared run's tasks take."""
    segments = Segments(first, last).all
    groups = max(1, min(groups, len(segments)))
    cuts = [math.floor(i * len(segments) / groups) for i in range(groups + 1)]
    return [(segments[cuts[i]].first, segments[cuts[i + 1] - 1].last) for i in range(groups)]
