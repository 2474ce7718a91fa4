"""PC2 files byte for byte, and the quality measures on cases with known answers."""

import struct

import numpy as np
import pytest

from cloth_retarget.core.files import Outputs
from cloth_retarget.core.pc2 import PC2Writer, read_pc2, write_pc2
from cloth_retarget.core.quality import QualityAccumulator, penetration


def test_pc2_round_trip(tmp_path):
    samples = np.random.default_rng(0).normal(size=(5, 7, 3)).astype(np.float32)
    path = write_pc2(tmp_path / "cloth.pc2", samples, start_frame=11)
    read, start, sampling = read_pc2(path)
    assert np.array_equal(read, samples) and start == 11.0 and sampling == 1.0


def test_pc2_byte_layout(tmp_path):
    samples = np.arange(2 * 3 * 3, dtype=np.float32).reshape(2, 3, 3)
    data = write_pc2(tmp_path / "a.pc2", samples, start_frame=1, sampling=0.5).read_bytes()
    assert data[:12] == b"POINTCACHE2\0"
    assert struct.unpack("<iiffi", data[12:32]) == (1, 3, 1.0, 0.5, 2)
    assert len(data) == 32 + 2 * 3 * 12
    assert struct.unpack("<3f", data[32 + 12 : 32 + 24]) == (3.0, 4.0, 5.0)  # sample 0, point 1


def test_a_failed_write_leaves_no_file_and_keeps_the_old_one(tmp_path):
    path = tmp_path / "cloth.pc2"
    write_pc2(path, np.zeros((1, 2, 3), np.float32), start_frame=1)
    before = path.read_bytes()
    with pytest.raises(RuntimeError):
        with Outputs() as outputs:
            PC2Writer(outputs.open(path), 2, start_frame=1).write(np.ones((2, 3)))
            raise RuntimeError("cancelled")
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["cloth.pc2"]


def test_penetration_counts_only_deeper_than_a_millimetre():
    assert penetration(np.array([0.01, -0.0009, -0.002, -0.05])) == (2, 0.05)


def test_measures_of_a_known_motion():
    rest = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]])
    edges = np.array([[0, 1], [1, 2], [0, 2]])
    quality = QualityAccumulator(edges, rest, rest, target_body_height=2.0, source_body_height=1.0)
    for t in range(4):
        stretched = rest * (1 + 0.1 * (t % 2))  # every other frame 10 % larger
        quality.add_frame(t + 1, stretched, np.full(3, 0.01), rest, rest, rest)
    summary = quality.summary()
    assert summary["stretch"] == pytest.approx(0.05)
    assert summary["source_stretch"] == 0.0
    # second difference of the flicker: |(+/-)2 * 0.1 * x| averaged over the vertices, / height 2
    mean_norm = np.linalg.norm(rest, axis=1).mean()
    assert summary["jitter"] == pytest.approx(0.2 * mean_norm / 2.0)
    assert summary["penetration_rate"] == 0.0


def test_written_files_get_the_usual_permissions(tmp_path):
    import os

    umask = os.umask(0o022)
    try:
        path = write_pc2(tmp_path / "shared.pc2", np.zeros((1, 1, 3), np.float32), start_frame=1)
    finally:
        os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o644, "a render node running as another user can read it"


def test_chunks_of_frames_measured_apart_join_into_the_one_pass_summary():
    from cloth_retarget.core.quality import join, summary

    rng = np.random.default_rng(7)
    rest = rng.normal(size=(30, 3))
    edges = np.array([[i, i + 1] for i in range(29)])
    frames = [(rest + rng.normal(scale=0.01, size=rest.shape), rng.normal(scale=0.01, size=30),
               rest + rng.normal(scale=0.005, size=rest.shape)) for _ in range(11)]

    def measured(first: int, last: int) -> QualityAccumulator:
        quality = QualityAccumulator(edges, rest, rest, 1.7, 1.6)
        for frame in range(first, last + 1):
            cloth, signed, source = frames[frame - 1]
            quality.add_frame(frame, cloth, signed, rest, source, rest)
        return quality

    whole = measured(1, 11)
    parts = [measured(1, 4).finish(), measured(5, 5).finish(), measured(6, 11).finish()]
    joined = join(parts)
    assert joined.measures == whole.finish().measures  # every jitter across the seams filled in
    assert summary(joined, 30, (1.7, 1.6)) == whole.summary()  # exactly, not approximately
    with pytest.raises(ValueError, match="do not follow"):
        join([parts[0], parts[2]])


def test_a_file_written_at_the_commit_finds_the_files_before_it_in_place(tmp_path):
    seen = []
    with Outputs() as outputs:
        outputs.write(tmp_path / "cloth.pc2", b"new cloth")
        outputs.at_commit(tmp_path / "scene.blend",
                          lambda path: (seen.append((tmp_path / "cloth.pc2").read_bytes()),
                                                                  path.write_bytes(b"new scene")))
        assert not (tmp_path / "cloth.pc2").exists() and not seen  # nothing is in place before the commit
    assert seen == [b"new cloth"] and (tmp_path / "scene.blend").read_bytes() == b"new scene"
    assert outputs.committed == [tmp_path / "cloth.pc2", tmp_path / "scene.blend"]


def test_a_failure_in_the_middle_of_a_commit_puts_every_file_back(tmp_path):
    (tmp_path / "cloth.pc2").write_bytes(b"old cloth")
    (tmp_path / "scene.blend").write_bytes(b"old scene")

    def fail(path):
        path.write_bytes(b"half a scene")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        with Outputs() as outputs:
            outputs.write(tmp_path / "report.json", b"new report")  # a destination that was not there
            outputs.write(tmp_path / "cloth.pc2", b"new cloth")
            outputs.at_commit(tmp_path / "scene.blend", fail)
    assert (tmp_path / "cloth.pc2").read_bytes() == b"old cloth"
    assert (tmp_path / "scene.blend").read_bytes() == b"old scene"
    assert sorted(path.name for path in tmp_path.iterdir()) == ["cloth.pc2", "scene.blend"]
    assert outputs.committed == []
