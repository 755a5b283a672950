"""Bag containers as recorders leave them: every storage and compression read the same, and
files that end early (a killed recorder, a full disk), lost their index or their metadata.yaml
read up to where they end, with a warning that says where."""

import numpy as np
import pytest

from app import bagwrite, logs, replay
from app.logs import bagfile
from app.logs.recording import Trajectory


def _write(tmp_path, motion50, name="bag", **kwargs):
    arms, placements = motion50
    path = tmp_path / (name + (".bag" if kwargs.get("ros1") else ""))
    written = bagwrite.write(path, arms, placements, suj_rate_hz=5.0, **kwargs)
    return path, written


def _replays_exactly(rec, written, prefix: bool = False):
    """Every sample kept is the written one, and replaying the motion at the recorded set-up
    gives back its joint values; prefix: the samples are the first ones written."""
    for arm, traj in rec.arms.items():
        q, t = written[arm]
        idx = np.searchsorted(t, traj.t)
        np.testing.assert_allclose(t[idx], traj.t, atol=1e-9)
        if prefix:
            assert idx.tolist() == list(range(len(idx)))
        p = rec.placements[arm]
        r = replay.replay(traj, (p["x"], p["y"], np.radians(p["theta_deg"])), p["height_m"])
        assert r.reachable.all()
        np.testing.assert_allclose(r.q, q[idx], atol=1e-9)


@pytest.mark.parametrize("variant", [dict(), dict(compression="zstd"), dict(storage="sqlite3"), dict(ros1=True),
                                     dict(ros1=True, compression="lz4"), dict(ros1=True, compression="bz2")],
                         ids=["mcap", "mcap-zstd", "sqlite3", "ros1", "ros1-lz4", "ros1-bz2"])
def test_every_container_keeps_every_sample(tmp_path, motion50, variant):
    path, written = _write(tmp_path, motion50, **variant)
    rec = logs.load(path)
    assert rec.samples == {"left": (600, 600), "right": (600, 600)} and not rec.warnings
    _replays_exactly(rec, written)


@pytest.mark.parametrize("compression", [None, "zstd"], ids=["chunks", "zstd-chunks"])
def test_a_truncated_mcap_reads_what_it_holds_and_says_where_it_ends(tmp_path, motion50, compression):
    path, written = _write(tmp_path, motion50, compression=compression)
    mcap = next(path.glob("*.mcap"))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: int(0.6 * len(data))])  # a recorder killed: no summary, no end magic, a chunk cut off
    rec = logs.load(path)
    warning = rec.warnings[0]
    assert warning.startswith(f"{mcap.name}: the file ends early, at byte ") and "no summary or end magic" in warning
    held = float(warning.split("the recording's first ")[1].split(" s")[0])
    for arm, traj in rec.arms.items():
        assert 0.4 * 600 < len(traj) < 0.7 * 600, arm
        assert traj.t[-1] == pytest.approx(held, abs=0.3)  # the warning says up to when
    _replays_exactly(rec, written, prefix=True)


def test_a_ros1_bag_without_its_index_reads_every_chunk(tmp_path, motion50):
    path, written = _write(tmp_path, motion50, ros1=True)
    data = bytearray(path.read_bytes())
    at = data.index(b"index_pos=") + len(b"index_pos=")
    index_pos = int.from_bytes(data[at: at + 8], "little")
    data[at: at + 8] = bytes(8)  # as the recorder left it until it closed the bag
    unindexed = tmp_path / "unindexed.bag"
    unindexed.write_bytes(data[:index_pos])
    rec = logs.load(unindexed)
    assert any("the bag has no index" in n for n in rec.notes)
    assert rec.warnings and "no index: the recorder stopped before closing it" in rec.warnings[0]
    assert rec.samples == {"left": (600, 600), "right": (600, 600)}
    _replays_exactly(rec, written)
    cut = tmp_path / "cut.bag"
    cut.write_bytes(data[: int(0.7 * index_pos)])  # and killed mid-chunk
    rec = logs.load(cut)
    assert "a chunk cut off by the file's end" in rec.warnings[0]
    assert all(0.4 * 600 < len(t) < 0.8 * 600 for t in rec.arms.values())
    _replays_exactly(rec, written, prefix=True)


def test_a_sqlite3_bag_without_metadata_yaml_reads_its_storage_file(tmp_path, motion50):
    path, written = _write(tmp_path, motion50, storage="sqlite3")
    (path / "metadata.yaml").unlink()
    assert bagfile.is_bag(path)
    rec = logs.load(path)
    assert any("no metadata.yaml" in n and ".db3" in n for n in rec.notes), rec.notes
    assert rec.samples == {"left": (600, 600), "right": (600, 600)}
    _replays_exactly(rec, written)


def test_a_corrupt_chunk_is_named_and_the_others_are_read(tmp_path, motion50):
    arms, placements = motion50
    long = {arm: Trajectory(np.arange(4800) / 50.0, np.tile(t.positions, (8, 1)), np.tile(t.rotations, (8, 1, 1)))
            for arm, t in arms.items()}  # chunks close at 1 MB: several of them
    path = tmp_path / "bag"
    written = bagwrite.write(path, long, placements, compression="zstd")
    mcap = next(path.glob("*.mcap"))
    data = bytearray(mcap.read_bytes())
    second = data.index(b"zstd", data.index(b"zstd") + 4) + 4 + 8  # the second chunk's records (the first
    data[second + 40: second + 400] = bytes(360)  # declares the topics)
    mcap.write_bytes(data)
    rec = logs.load(path)
    assert any("a chunk cannot be decompressed (zstd" in w for w in rec.warnings), rec.warnings
    assert all(0.5 * 4800 < len(t) < 4800 for t in rec.arms.values())
    _replays_exactly(rec, written)


def test_reading_reports_its_progress(tmp_path, motion50):
    path, _ = _write(tmp_path, motion50)
    seen = []
    logs.read(path, progress=seen.append)
    assert seen[-1] == 1.0 and all(0.0 <= f <= 1.0 for f in seen) and seen == sorted(seen)


def test_a_file_compressed_whole_reads_as_its_bag(tmp_path, motion50):
    """rosbag2's file-level compression (``bag_0.mcap.zstd``), in a folder or alone."""
    zstd = bagfile._zstd()  # Python's own from 3.14, else the backport
    path, written = _write(tmp_path, motion50)
    mcap = next(path.glob("*.mcap"))
    packed = tmp_path / "packed"
    packed.mkdir()
    (packed / f"{mcap.name}.zstd").write_bytes(zstd.compress(mcap.read_bytes()))
    for source in (packed, packed / f"{mcap.name}.zstd"):
        rec = logs.load(source)
        assert rec.samples == {"left": (600, 600), "right": (600, 600)} and not rec.warnings
        _replays_exactly(rec, written)
