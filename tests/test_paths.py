"""Writes go to the user's data folder, never into the installed package; reads prefer the
user's copy."""

import hashlib

import pytest

from rsg.cli import main
from rsg.paths import (
    SHIPPED_CLASSIFIER,
    SHIPPED_LIBRARY,
    classifier_to_read,
    library_to_read,
    library_to_write,
    user_home,
)


def digest(folder) -> str:
    """One hash of every file under ``folder`` (names and contents)."""
    h = hashlib.sha256()
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        h.update(str(path.relative_to(folder)).encode() + path.read_bytes())
    return h.hexdigest()


def test_the_user_folder_follows_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("RSG_HOME", str(tmp_path / "home"))
    assert user_home() == tmp_path / "home"
    monkeypatch.delenv("RSG_HOME")
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    assert user_home() == tmp_path / "xdg" / "rsg"


def test_reading_uses_the_shipped_files_until_the_user_has_a_copy(tmp_path):
    assert library_to_read() == SHIPPED_LIBRARY and classifier_to_read() == SHIPPED_CLASSIFIER
    copy = library_to_write()
    assert copy == user_home() / "library" and library_to_read() == copy
    assert digest(copy) == digest(SHIPPED_LIBRARY)
    assert library_to_write() == copy  # copied once


def test_a_folder_of_other_files_is_not_taken_for_a_library():
    (user_home() / "library").mkdir(parents=True)
    (user_home() / "library" / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="holds files but no skill library"):
        library_to_write()
    assert (user_home() / "library" / "notes.txt").read_text() == "mine"


def test_training_without_a_path_leaves_the_shipped_graph_as_it_was(capsys):
    shipped = digest(SHIPPED_LIBRARY)
    with pytest.raises(SystemExit) as refused:  # the probe: argparse refuses, nothing saved
        main(["train", "graph", "--steps", "-5"])
    assert refused.value.code == 2
    assert main(["train", "graph", "--steps", "2"]) == 0
    assert digest(SHIPPED_LIBRARY) == shipped
    assert f"saved to {user_home() / 'library' / 'graph'}" in capsys.readouterr().out
    assert library_to_read() == user_home() / "library"


def test_retraining_perception_writes_the_users_classifier_and_reads_it_back(capsys):
    from perception.offline import OfflineTerrainModel
    from rsg.paths import user_classifier

    shipped = SHIPPED_CLASSIFIER.read_bytes()
    assert main(["train", "perception", "--per-class", "1"]) == 0
    assert SHIPPED_CLASSIFIER.read_bytes() == shipped  # the probe: the shipped file untouched
    out = capsys.readouterr().out
    assert f"saved to {user_classifier()}" in out and "roughness gains" in out
    assert classifier_to_read() == user_classifier()
    assert (set(OfflineTerrainModel().weights["classes"])
            == set(OfflineTerrainModel(SHIPPED_CLASSIFIER).weights["classes"]))
