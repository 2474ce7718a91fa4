"""The plan of a shared run: chunks of near-equal length, or, with the dynamics pass, runs of
whole segments, each chunk for every group of targets."""

from cloth_retarget.core.chunks import CHUNKS_PER_PROCESS, MIN_CHUNK_FRAMES, SEGMENT_CHUNKS_PER_PROCESS, Plan
from cloth_retarget.core.segments import SEGMENT_FRAMES


def covers(plan: Plan, first: int, last: int) -> bool:
    """The chunks are consecutive, none empty, and cover ``first..last`` exactly."""
    frames = [frame for chunk in plan.chunks for frame in chunk.frames]
    return frames == list(range(first, last + 1))


def test_chunks_of_near_equal_length_cover_the_range():
    plan = Plan.make(1, 1000, 3, 2)
    assert covers(plan, 1, 1000)
    assert len(plan.chunks) == CHUNKS_PER_PROCESS * 2
    assert {len(chunk.frames) for chunk in plan.chunks} == {125}
    assert plan.groups == ((0, 1, 2),)
    assert len(Plan.make(1, 3 * MIN_CHUNK_FRAMES, 1, 64).chunks) == 3, "none shorter than the least"


def test_with_the_pass_every_chunk_starts_and_ends_at_a_seam():
    # segments of 48 frames from frame 11: seams at 11, 59, 107, ... (the last takes the rest)
    first, last = 11, 11 + 20 * SEGMENT_FRAMES + 7
    seams = {first + i * SEGMENT_FRAMES for i in range(20)}
    plan = Plan.make(first, last, 1, 3, dynamics=True)
    assert covers(plan, first, last)
    assert len(plan.chunks) == SEGMENT_CHUNKS_PER_PROCESS * 3
    assert all(chunk.first in seams for chunk in plan.chunks)
    assert sorted(len(chunk.frames) // SEGMENT_FRAMES for chunk in plan.chunks) == [3, 3, 3, 3, 4, 4]


def test_with_the_pass_a_short_range_is_one_chunk_per_segment_at_most():
    plan = Plan.make(1, 2 * SEGMENT_FRAMES, 9, 8, dynamics=True)
    seam = SEGMENT_FRAMES + 1
    assert [(c.first, c.last) for c in plan.chunks] == [(1, seam - 1), (seam, 2 * SEGMENT_FRAMES)]
    assert plan.groups == (tuple(range(8)), (8,))
    assert len(plan.tasks) == 4
