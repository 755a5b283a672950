"""Log readers: the three formats, units, frames, and every kind of bad input."""

import gzip

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from app import logs
from app.logs import LogFormatError
from app.resources import SAMPLE_LOGS


def _poses(n=50, seed=0):
    rng = np.random.default_rng(seed)
    p = rng.uniform(-0.05, 0.05, size=(n, 3))
    R = Rotation.random(n, random_state=seed)
    return p, R


def _baseplace_text(kind="quaternion", n=20):
    p, R = _poses(n)
    head = (
        "t,arm,x,y,z,"
        + {
            "quaternion": "qx,qy,qz,qw",
            "matrix": ",".join(f"r{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)),
            "rotvec": "rx,ry,rz",
        }[kind]
    )
    rows = []
    for i in range(n):
        o = {"quaternion": R[i].as_quat(), "matrix": R[i].as_matrix().ravel(), "rotvec": R[i].as_rotvec()}[kind]
        rows.append(",".join([f"{i / 30:.5f}", "left" if i % 2 else "right"] + [repr(float(v)) for v in (*p[i], *o)]))
    return head + "\n" + "\n".join(rows) + "\n", p, R


@pytest.mark.parametrize("kind", ["quaternion", "matrix", "rotvec"])
def test_baseplace_csv_orientation_forms(tmp_path, kind):
    text, p, R = _baseplace_text(kind)
    f = tmp_path / "rec.csv"
    f.write_text(text)
    rec = logs.load(f, frame="world")
    assert rec.format == "baseplace" and rec.rows_read == 20
    left = rec.arm("left")
    np.testing.assert_allclose(left.positions, p[1::2], atol=1e-12)
    np.testing.assert_allclose(left.rotations, R[1::2].as_matrix(), atol=1e-9)


def test_gzip_and_default_centering(tmp_path):
    text, p, _ = _baseplace_text()
    f = tmp_path / "rec.csv.gz"
    f.write_bytes(gzip.compress(text.encode()))
    rec = logs.load(f)
    allp = np.concatenate([a.positions for a in rec.arms.values()])
    np.testing.assert_allclose(allp.mean(axis=0), [0.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(rec.transform[:3, 3], -p.mean(axis=0), atol=1e-12)
    # random orientations: no "tools come from above", so auto keeps the log's orientation and says so
    assert rec.frame == "auto" and rec.estimate.ambiguous
    np.testing.assert_allclose(rec.transform[:3, :3], np.eye(3), atol=1e-12)
    assert "the data centre sits at the world origin" in rec.transform_note
    assert any("could not be estimated" in w for w in rec.warnings)


def test_explicit_transform_and_mm(tmp_path):
    text, p, R = _baseplace_text()
    text_mm = text.splitlines()[0] + "\n" + "\n".join(
        ",".join(c if j not in (2, 3, 4) else repr(float(c) * 1000) for j, c in enumerate(line.split(",")))
        for line in text.splitlines()[1:]) + "\n"
    f = tmp_path / "rec.csv"
    f.write_text(text_mm)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", 0.4).as_matrix()
    T[:3, 3] = [0.01, 0.02, 0.03]
    rec = logs.load(f, units="mm", transform=T)
    np.testing.assert_allclose(rec.arm("left").positions, p[1::2] @ T[:3, :3].T + T[:3, 3], atol=1e-12)
    np.testing.assert_allclose(rec.arm("left").rotations, T[:3, :3] @ R[1::2].as_matrix(), atol=1e-9)
    with pytest.raises(LogFormatError, match="units='mm'"):
        logs.load(f)  # read as metres, the data spans tens of units


def test_dvrk_wide_export(tmp_path):
    p, R = _poses(30)
    q = R.as_quat()
    cols = ["time"]
    for pre in ("PSM1", "PSM2"):
        cols += [f"{pre}_position_{a}" for a in "xyz"] + [f"{pre}_orientation_{a}" for a in "xyzw"] + [f"{pre}_jaw"]
    lines = [",".join(cols)]
    for i in range(30):
        vals = [i / 30] + list(p[i]) + list(q[i]) + [0.1] + list(p[i] + 0.01) + list(q[i]) + [0.2]
        lines.append(",".join(repr(float(v)) for v in vals))
    f = tmp_path / "dvrk.csv"
    f.write_text("\n".join(lines) + "\n")
    with pytest.raises(LogFormatError, match="arm_map"):
        logs.load(f)
    rec = logs.load(f, arm_map={"PSM1": "right", "PSM2": "left"}, frame="world")
    assert rec.format == "dvrk"
    np.testing.assert_allclose(rec.arm("right").positions, p, atol=1e-12)
    np.testing.assert_allclose(rec.arm("left").positions, p + 0.01, atol=1e-12)
    np.testing.assert_allclose(rec.arm("left").t, np.arange(30) / 30)


def test_jigsaws(tmp_path):
    p, R = _poses(40)
    M = R.as_matrix().reshape(40, 9)
    rows = []
    for i in range(40):
        block = lambda off: list(p[i] + off) + list(M[i]) + [0.0] * 6 + [0.5]  # noqa: B023 (called at once)
        rows.append(" ".join(f"{v:.10e}" for v in block(1.0) + block(2.0) + block(0.0) + block(0.02)))
    f = tmp_path / "Suturing_B001.txt"
    f.write_text("\n".join(rows) + "\n")
    rec = logs.load(f, frame="world")
    assert rec.format == "jigsaws"
    np.testing.assert_allclose(rec.arm("left").positions, p, atol=1e-9)
    np.testing.assert_allclose(rec.arm("right").positions, p + 0.02, atol=1e-9)
    np.testing.assert_allclose(rec.arm("right").t[1], 1 / 30)
    bad = rows[:]
    bad[5] = " ".join(bad[5].split()[:70])
    f.write_text("\n".join(bad) + "\n")
    with pytest.raises(LogFormatError, match=r"line 6: 70 columns"):
        logs.load(f)


def test_folder_concatenates_and_sample_logs_are_world_frame():
    rec = logs.load(SAMPLE_LOGS / "operator_a" / "train")
    assert rec.frame == "world" and rec.transform_note.startswith("world frame as marked") and not rec.warnings
    assert len(rec.arm("left")) == 18900 and len(rec.arm("right")) == 18900
    assert np.all(np.diff(rec.arm("left").t) > 0)


def test_single_arm_recording_and_absent_arm(tmp_path):
    text, _, _ = _baseplace_text()
    lines = [ln for ln in text.splitlines() if ",right," not in ln]
    f = tmp_path / "one.csv"
    f.write_text("\n".join(lines) + "\n")
    rec = logs.load(f)
    assert list(rec.arms) == ["left"]
    with pytest.raises(ValueError, match="has no right arm"):
        rec.arm("right")


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda ls: ls[:1], "header only"),
        (lambda ls: [], "empty file"),
        (lambda ls: ["hello,world"] + ls[1:], "unknown format"),
        (lambda ls: ls[:3] + [ls[3] + ",7"] + ls[4:], "wrong number of columns"),
        (
            lambda ls: ls[:4] + [ls[4].replace(ls[4].split(",")[2], "abc")] + ls[5:],
            r"line 5: non-numeric value in column 'x'",
        ),
        (
            lambda ls: ls[:2] + [ls[2].replace(ls[2].split(",")[3], "nan")] + ls[3:],
            r"line 3: NaN or infinite value in column 'y'",
        ),
        (lambda ls: ls[:2] + [ls[2].replace(ls[2].split(",")[4], "inf")] + ls[3:], r"line 3: NaN or infinite"),
        (
            lambda ls: ls[:6] + [",".join(ls[6].split(",")[:5] + ["0.5", "0.5", "0.5", "0.1"])] + ls[7:],
            r"line 7: quaternion .* not unit norm",
        ),
        (
            lambda ls: ls[:3] + [ls[3].replace(",left,", ",middle,").replace(",right,", ",middle,")] + ls[4:],
            r"line 4: arm label",
        ),
        (lambda ls: [ls[0].replace("qx,qy,qz,qw", "a,b,c,d")] + ls[1:], "no orientation columns"),
        (lambda ls: [ls[0].replace("arm", "side")] + ls[1:], "missing column"),
    ],
)
def test_bad_input_messages(tmp_path, edit, message):
    text, _, _ = _baseplace_text()
    f = tmp_path / "bad.csv"
    f.write_text("\n".join(edit(text.splitlines())) + "\n")
    with pytest.raises(LogFormatError, match=message) as info:
        logs.load(f)
    assert str(f) in str(info.value)


def test_bad_rotation_matrices(tmp_path):
    text, _, _ = _baseplace_text("matrix")
    lines = text.splitlines()
    cells = lines[3].split(",")
    cells[5:14] = ["1", "0", "0", "0", "1", "0", "0", "0", "-1"]  # a reflection
    f = tmp_path / "m.csv"
    f.write_text("\n".join(lines[:3] + [",".join(cells)] + lines[4:]) + "\n")
    with pytest.raises(LogFormatError, match="line 4: rotation matrix .* reflection"):
        logs.load(f)
    cells[5:14] = ["1", "0.2", "0", "0", "1", "0", "0", "0", "1"]
    f.write_text("\n".join(lines[:3] + [",".join(cells)] + lines[4:]) + "\n")
    with pytest.raises(LogFormatError, match="line 4: rotation matrix .* not orthonormal"):
        logs.load(f)


def test_drop_bad_rows_counts_them(tmp_path):
    text, _, _ = _baseplace_text()
    lines = text.splitlines()
    lines[2] = lines[2].replace(lines[2].split(",")[2], "oops")
    lines[5] = ",".join(lines[5].split(",")[:5] + ["1", "1", "1", "1"])
    f = tmp_path / "d.csv"
    f.write_text("\n".join(lines) + "\n")
    rec = logs.load(f, on_bad_row="drop")
    assert rec.rows_read == 20 and rec.rows_dropped == 2
    assert sum(len(a) for a in rec.arms.values()) == 18
    assert any("non-numeric" in r for r in rec.drop_reasons)
    assert any("quaternion" in r for r in rec.drop_reasons)


def test_missing_path_and_unreadable(tmp_path):
    with pytest.raises(LogFormatError, match="no such file"):
        logs.load(tmp_path / "nope.csv")
    (tmp_path / "bin.csv").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(LogFormatError, match="not a recording baseplace reads|unknown format"):
        logs.load(tmp_path / "bin.csv")
    (tmp_path / "shot.png").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(64))  # a screenshot, uploaded by mistake
    with pytest.raises(LogFormatError, match=r"shot\.png: not a recording baseplace reads \(it is a PNG image\)\. "
                                             r"It reads baseplace CSV .* and ROS bags \(\.mcap, \.db3, \.bag"):
        logs.load(tmp_path / "shot.png")
    (tmp_path / "bad.csv.gz").write_bytes(b"\x1f\x8b" + b"nonsense")
    with pytest.raises(LogFormatError, match="gzip"):
        logs.load(tmp_path / "bad.csv.gz")
    empty = tmp_path / "emptydir"
    empty.mkdir()
    with pytest.raises(LogFormatError, match="no .csv"):
        logs.load(empty)


_BASE_TEXT = _baseplace_text(n=8)[0]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    st.lists(
        st.tuples(st.integers(0, len(_BASE_TEXT) - 1), st.sampled_from(list(',\n.-eE0a x#\t"') + ["nan", "inf", ""])),
        min_size=1,
        max_size=8,
    ),
    st.booleans(),
)
def test_corrupted_files_raise_only_log_format_errors(tmp_path, edits, drop):
    text = _BASE_TEXT
    for pos, ch in edits:
        pos = min(pos, len(text))
        text = text[:pos] + ch + text[pos + 1:]
    f = tmp_path / "fuzz.csv"
    f.write_text(text)
    try:
        rec = logs.load(f, on_bad_row="drop" if drop else "error")
    except LogFormatError:
        return
    for traj in rec.arms.values():
        assert np.all(np.isfinite(traj.positions))
        np.testing.assert_allclose(
            traj.rotations @ traj.rotations.transpose(0, 2, 1),
            np.broadcast_to(np.eye(3), traj.rotations.shape),
            atol=1e-9,
        )


def _dvrk_file(tmp_path, prefixes=("PSM1", "PSM2", "MTML"), time=True, n=30):
    p, R = _poses(n)
    q = R.as_quat()
    cols = ["time"] if time else []
    for pre in prefixes:
        cols += [f"{pre}_position_{a}" for a in "xyz"] + [f"{pre}_orientation_{a}" for a in "xyzw"]
    lines = [",".join(cols)]
    for i in range(n):
        vals = ([i / 30] if time else []) + [v for _ in prefixes for v in (*p[i], *q[i])]
        lines.append(",".join(repr(float(v)) for v in vals))
    f = tmp_path / "dvrk.csv"
    f.write_text("\n".join(lines) + "\n")
    return f


def test_dvrk_hints_name_psm_groups_and_masters_are_refused_unless_asked(tmp_path):
    f = _dvrk_file(tmp_path)
    with pytest.raises(LogFormatError) as exc:
        logs.load(f)
    assert "PSM1, PSM2 are not mapped" in str(exc.value) and "MTML" not in str(exc.value)
    assert "--arm-map PSM1=right --arm-map PSM2=left; the dVRK's usual assignment" in str(exc.value)
    with pytest.raises(LogFormatError, match=r"MTML is a master console \(MTM\) column group"):
        logs.load(f, arm_map={"MTML": "left"})
    rec = logs.load(f, arm_map={"MTML": "left"}, allow_masters=True, frame="world")
    assert list(rec.arms) == ["left"]
    only_masters = _dvrk_file(tmp_path, prefixes=("MTML", "MTMR"))
    with pytest.raises(LogFormatError, match=r"no patient-side \(PSM\) column groups"):
        logs.load(only_masters)


def test_dvrk_without_time_column_says_how_times_were_made(tmp_path):
    rec = logs.load(_dvrk_file(tmp_path, prefixes=("PSML", "PSMR"), time=False), frame="world")
    assert "no time column: samples taken as 30 Hz" in rec.summary()
    np.testing.assert_allclose(rec.arm("left").t[:3], [0, 1 / 30, 2 / 30])
    assert "no time column" not in logs.load(_dvrk_file(tmp_path, prefixes=("PSML",)), frame="world").summary()


def test_forcing_the_dvrk_format_on_another_layout_says_so(tmp_path):
    text, _, _ = _baseplace_text()
    f = tmp_path / "rec.csv"
    f.write_text(text)
    with pytest.raises(LogFormatError, match="not the dVRK export layout"):
        logs.load(f, format="dvrk")


def test_units_too_small_for_millimetres_warn(tmp_path):
    text, _, _ = _baseplace_text()
    f = tmp_path / "rec.csv"
    f.write_text(text)  # metres
    rec = logs.load(f, units="mm", frame="world")
    assert any("implausibly small" in w and "drop units='mm'" in w for w in rec.warnings), rec.warnings
    assert not any("implausibly small" in w for w in logs.load(f, frame="world").warnings)


def test_tool_point_conventions(tmp_path):
    text, p, R = _baseplace_text()
    f = tmp_path / "rec.csv"
    f.write_text(text)
    dvrk = logs.load(f, frame="world")
    jaw = logs.load(f, frame="world", tool_point="jaw-tip")
    z = dvrk.arm("left").rotations[:, :, 2]
    np.testing.assert_allclose(dvrk.arm("left").positions - jaw.arm("left").positions, 0.0102 * z, atol=1e-12)
    assert jaw.frame_info()["tool_point"] == "jaw-tip"
    np.testing.assert_allclose(logs.load(f, frame="world", tool_point=0.005).arm("left").positions,
                               dvrk.arm("left").positions - 0.005 * z, atol=1e-12)
    with pytest.raises(LogFormatError, match="tool_point"):
        logs.load(f, tool_point="tip")


def test_frame_options_exclude_each_other_and_test_logs_take_the_training_frame(tmp_path):
    a = logs.load(SAMPLE_LOGS / "operator_a" / "train", frame="auto")
    b = logs.load(SAMPLE_LOGS / "operator_a" / "test", frame_of=a)
    assert b.frame == f"frame of {a.source}" and b.transform_note.startswith(f"the frame of {a.source} (auto)")
    np.testing.assert_allclose(b.transform, a.transform)
    with pytest.raises(LogFormatError, match="give one of"):
        logs.load(SAMPLE_LOGS / "operator_a" / "test", frame="auto", rotate="z=90")
    r = logs.load(SAMPLE_LOGS / "operator_a" / "test", rotate="z=90")
    assert r.frame == "custom" and "rotated by z=90" in r.transform_note
