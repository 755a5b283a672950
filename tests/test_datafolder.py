"""serve --data DIR: what a data folder lists and opens, and that nothing outside it is listed
or opened, however the path is written."""

import os

import pytest

from app import bagwrite
from app.datafolder import DataFolder, DataFolderError


@pytest.fixture()
def folder(tmp_path, motion50):
    """DIR with a bag folder, a bag file, logs alone and in a folder, a hidden file, and links
    both inside and out; a secret beside it."""
    data, secret = tmp_path / "data", tmp_path / "secret"
    (data / "lab" / "day1").mkdir(parents=True)
    secret.mkdir()
    (secret / "notes.csv").write_text("t,arm,x,y,z\n")
    arms, placements = motion50
    bagwrite.write(data / "lab" / "day1" / "run", arms, placements)  # a bag folder
    bagwrite.write(data / "lab" / "old.bag", arms, placements, ros1=True)
    for name in ("a.csv", "b.csv.gz", "c.txt"):
        (data / "lab" / "day1" / name).write_text("")
    (data / "single.csv").write_text("")
    (data / ".hidden.csv").write_text("")
    (data / "notes.pdf").write_text("")
    os.symlink(secret, data / "out")  # a link to a folder outside
    os.symlink(secret / "notes.csv", data / "out.csv")  # a link to a file outside
    os.symlink(data / "single.csv", data / "lab" / "same.csv")  # a link that stays inside
    return DataFolder(data)


def test_the_recordings_inside_are_listed_and_nothing_else(folder):
    assert folder.entries() == ["lab/day1/", "lab/day1/a.csv", "lab/day1/b.csv.gz", "lab/day1/c.txt",
                                "lab/day1/run/", "lab/old.bag", "lab/same.csv", "single.csv"]
    assert folder.resolve("lab/day1/run/") == folder.root / "lab" / "day1" / "run"
    assert folder.resolve("lab/same.csv") == folder.root / "single.csv"


@pytest.mark.parametrize("path, why", [
    ("../secret/notes.csv", "'..' would lead out"),
    ("lab/../../secret/notes.csv", "'..' would lead out"),
    ("lab\\..\\..\\secret\\notes.csv", "'..' would lead out"),
    ("/etc/passwd", "an absolute path"),
    ("C:\\Windows\\win.ini", "an absolute path"),
    ("~/notes.csv", "an absolute path"),
    ("out/notes.csv", "a link that leads out"),
    ("out.csv", "a link that leads out"),
    ("lab/missing.csv", "no such file or folder"),
    ("", "no path given"),
])
def test_paths_that_lead_outside_are_refused(folder, path, why):
    with pytest.raises(DataFolderError, match=why):
        folder.resolve(path)


def test_a_data_folder_must_exist(tmp_path):
    with pytest.raises(DataFolderError, match="no such folder"):
        DataFolder(tmp_path / "nowhere")
