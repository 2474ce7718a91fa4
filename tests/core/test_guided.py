"""The dynamics pass over the frames, segment by segment: whichever way a run's frames are shared
among processes, every frame's cloth is the same bits; a seam between segments moves no more
than an ordinary frame; the rest frame is the guide itself. Checked with a stand-in solver (a
critically damped spring to the guide) whose motion is easy to follow by hand."""

from dataclasses import dataclass

import numpy as np
import pytest

from cloth_retarget.core.guided import GuidedPass
from cloth_retarget.core.segments import FADE_FRAMES, SEGMENT_FRAMES, WARM_UP_FRAMES, Segments, segment_bounds

FPS = 24.0


@dataclass(frozen=True)
class SpringState:
    positions: np.ndarray
    velocities: np.ndarray


class SpringSolver:
    """Each vertex a critically damped spring to its guide (semi-implicit Euler): it forgets where
    it started in about a quarter of the warm-up, as the pass's simulation must."""

    stiffness, damping = 40.0, 2.0 * np.sqrt(40.0)

    def start(self, positions, velocities):
        return SpringState(positions.copy(), velocities.copy())

    def step(self, state, guide, obstacles):
        dt = 1.0 / FPS
        force = self.stiffness * (guide - state.positions) - self.damping * state.velocities
        velocities = state.velocities + dt * force
        return SpringState(state.positions + dt * velocities, velocities)

    def positions(self, state):
        return state.positions


def guide(frame: int) -> np.ndarray:
    """Three vertices swinging sideways, faster and faster: a guide whose motion never repeats."""
    phase = 0.002 * frame * frame
    return np.array([[np.sin(phase), 0.0, 0.0], [np.sin(phase + 1.0), 0.5, 0.2],
                     [0.3 * np.cos(phase), 1.0, 0.4]])


class Unfaded(Segments):
    """Segments whose cloth switches to the next segment's at its first frame, without a fade."""

    def fade(self, frame: int) -> float:
        return 0.0


def written(first: int, last: int, chunks: list[tuple[int, int]], rest: int, segments: Segments | None = None
            ) -> dict[int, np.ndarray]:
    """Every frame's cloth when each chunk is computed by a process of its own."""
    segments = segments or Segments(first, last)
    cloths = {}
    for chunk_first, chunk_last in chunks:
        cell = GuidedPass(SpringSolver(), segments, rest, 1.0 / FPS)
        for frame in range(segments.first_needed(chunk_first), chunk_last + 1):
            cloth = cell.advance(frame, guide(frame), lambda _: [])
            if frame >= chunk_first:
                cloths[frame] = cloth
    return cloths


def test_segments_cover_the_range_in_order_from_its_own_first_frame():
    segments = Segments(5, 5 + 3 * SEGMENT_FRAMES + SEGMENT_FRAMES // 3).all
    assert [s.first for s in segments] == [5 + i * SEGMENT_FRAMES for i in range(3)]
    last = 5 + 3 * SEGMENT_FRAMES + SEGMENT_FRAMES // 3
    assert segments[-1].last == last, "a short remainder joins the last segment"
    assert [s.start for s in segments] == [5] + [s.first - WARM_UP_FRAMES for s in segments[1:]]
    assert all(a.last + 1 == b.first for a, b in zip(segments, segments[1:]))


@pytest.mark.parametrize("groups", [2, 3, 5])
def test_any_sharing_of_the_frames_gives_the_same_bits(groups):
    first, last = 3, 3 + 5 * SEGMENT_FRAMES - 1
    alone = written(first, last, [(first, last)], rest=first)
    shared = written(first, last, segment_bounds(first, last, groups), rest=first)
    assert sorted(shared) == list(range(first, last + 1))
    assert all(np.array_equal(shared[frame], alone[frame]) for frame in alone)


def test_the_seams_between_segments_move_no_more_than_an_ordinary_frame():
    first, last = 1, 1 + 6 * SEGMENT_FRAMES - 1
    cloths = written(first, last, [(first, last)], rest=first)
    jerk = {frame: np.linalg.norm(cloths[frame + 1] - 2 * cloths[frame] + cloths[frame - 1], axis=1).mean()
            for frame in range(first + 1, last)}
    seams = [s.first for s in Segments(first, last).all[1:]]
    near_seams = [jerk[f] for seam in seams for f in range(seam - FADE_FRAMES - 1, seam + 2)]
    far = FADE_FRAMES + 2
    elsewhere = [value for frame, value in jerk.items()
                 if frame > first + FADE_FRAMES and all(abs(frame - seam) > far for seam in seams)]
    assert max(near_seams) <= 1.1 * max(elsewhere)
    # the fade is what makes it so: switching from one segment's simulation to the next at once jumps
    switched = written(first, last, [(first, last)], rest=first, segments=Unfaded(first, last))
    hard = [np.linalg.norm(switched[f + 1] - 2 * switched[f] + switched[f - 1], axis=1).mean() for f in seams]
    assert max(hard) > 1.1 * max(elsewhere)
    restarted = written(first, last, [(first, last)], rest=first)
    assert all(np.array_equal(restarted[f], cloths[f]) for f in cloths), "the same bits every time"


def test_the_rest_frame_is_the_guide():
    first, last, rest = 1, 3 * SEGMENT_FRAMES, 40
    cloths = written(first, last, [(first, last)], rest=rest)
    assert np.array_equal(cloths[rest], guide(rest))
    assert abs(cloths[rest + 2] - guide(rest + 2)).max() > 0, "the simulation shows away from the rest frame"


def test_a_process_must_start_from_the_frame_before_a_simulation_starts():
    segments = Segments(1, 4 * SEGMENT_FRAMES)
    cell = GuidedPass(SpringSolver(), segments, 1, 1.0 / FPS)
    start = segments.all[1].start
    with pytest.raises(ValueError, match=f"at frame {start} without the frame before"):
        cell.advance(start, guide(start), lambda _: [])
