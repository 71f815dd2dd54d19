"""The output-folder rule: insitu replaces only its own earlier output, and nothing of the user's goes.

Every case runs through the command line (``insitu run``, ``pack``, ``export``,
``bench``, ``relations``) or through :func:`coupling.report.folder.output_folder`;
a refused folder must be refused before any work (the scene's far field is
not even solved), with exit 2 and one message naming the folder.
"""
import json
import os
import subprocess
import sys

import pytest

from coupling.report import folder as fo

from _scenes import SMALL_RUN, STATIC

SCENE = SMALL_RUN.format(nu=0.19) + "{extra}" + STATIC


def insitu(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "coupling", *args], capture_output=True, text=True, cwd=cwd,
                          env=dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path)))


def tree(folder):
    """{relative path: bytes} of everything below ``folder`` (hidden files, sub-folders, links as targets)."""
    out = {}
    for root, dirs, files in os.walk(folder):
        for f in files:
            p = os.path.join(root, f)
            out[os.path.relpath(p, folder)] = open(p, "rb").read() if not os.path.islink(p) else os.readlink(p)
        for d in dirs:
            out[os.path.relpath(os.path.join(root, d), folder) + "/"] = b""
    return out


@pytest.fixture()
def place(tmp_path):
    """A user's working folder: a scene, notes, a sub-folder, a backup whose name looks like insitu's."""
    (tmp_path / "s.toml").write_text(SCENE.format(extra=""))
    (tmp_path / "notes.txt").write_text("my notes")
    (tmp_path / "mystuff").mkdir()
    (tmp_path / "mystuff" / "data.csv").write_text("1,2\n")
    (tmp_path / "mystuff" / "sub").mkdir()
    (tmp_path / ".res.old-999999-backup").mkdir()
    (tmp_path / ".res.old-999999-backup" / "keep").write_text("backup")
    (tmp_path / ".res.insitu-new-999999-abcdefgh").mkdir()            # insitu's name, not its marker
    (tmp_path / ".res.insitu-new-999999-abcdefgh" / "mine").write_text("user's")
    (tmp_path / "afile.txt").write_text("a file")
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "elsewhere" / "important.txt").write_text("keep me")
    os.symlink(tmp_path / "elsewhere", tmp_path / "link")
    return tmp_path


@pytest.mark.parametrize("out, words", [
    (".", "replaces its output folder whole"),
    ("mystuff", "did not write"),
    ("mystuff/sub/..", "did not write"),
    ("afile.txt", "is a file"),
    ("link", "did not write"),
    ("..", "replaces its output folder whole"),
])
def test_a_folder_insitu_did_not_write_is_refused_and_kept(place, out, words):
    before = tree(place)
    p = insitu("run", "s.toml", "--out", out, cwd=place)
    assert p.returncode == 2, p.stderr
    assert "Traceback" not in p.stderr and words in p.stderr and "insitu: " in p.stderr
    assert "target" not in p.stderr.split("insitu: ")[0]           # refused before any work began
    assert tree(place) == before


def test_a_folder_holding_the_scene_is_refused(place):
    (place / "proj").mkdir()
    (place / "proj" / "scene.toml").write_text(SCENE.format(extra=""))
    before = tree(place)
    for out in ("proj", str(place / "proj")):
        p = insitu("run", "proj/scene.toml", "--out", out, cwd=place)
        assert p.returncode == 2 and "an input of this run" in p.stderr, p.stderr
    # ... and an empty-looking earlier output that now holds the scene too
    p = insitu("run", str(place / "proj" / "scene.toml"), "--out", str(place), cwd=place / "mystuff")
    assert p.returncode == 2 and "an input of this run" in p.stderr, p.stderr
    assert tree(place) == before


def test_an_earlier_output_is_replaced_and_the_neighbours_stay(place):
    assert insitu("run", "s.toml", "--out", "res", cwd=place).returncode == 0
    marker = json.loads((place / "res" / fo.MARKER).read_text())
    assert marker["schema"] == fo.SCHEMA and "report.json" in marker["files"]
    first = json.loads((place / "res" / "report.json").read_text())
    neighbours = {k: v for k, v in tree(place).items() if not k.startswith("res/")}
    (place / "s.toml").write_text(SCENE.format(extra="seed = 2"))
    assert insitu("run", "s.toml", "--out", "res", cwd=place).returncode in (0, 3)      # 3: kn not calibrated
    second = json.loads((place / "res" / "report.json").read_text())
    assert second["n_particles"] != first["n_particles"]           # replaced: another packing
    after = {k: v for k, v in tree(place).items() if not k.startswith("res/")}
    assert {k: v for k, v in after.items() if k != "s.toml"} == {k: v for k, v in neighbours.items()
                                                                 if k != "s.toml"}


def test_an_earlier_output_with_a_file_of_the_user_is_refused(place):
    assert insitu("run", "s.toml", "--out", "res", cwd=place).returncode == 0
    (place / "res" / "my_notes.txt").write_text("mine")
    before = tree(place)
    p = insitu("run", "s.toml", "--out", "res", cwd=place)
    assert p.returncode == 2 and "my_notes.txt" in p.stderr, p.stderr
    assert tree(place) == before


def test_a_symlink_to_an_earlier_output_replaces_that_output(place):
    assert insitu("run", "s.toml", "--out", "elsewhere/res", cwd=place).returncode == 0
    os.symlink(place / "elsewhere" / "res", place / "reslink")
    assert insitu("run", "s.toml", "--out", "reslink", cwd=place).returncode == 0
    assert os.path.islink(place / "reslink") and (place / "elsewhere" / "res" / "report.json").is_file()
    assert (place / "elsewhere" / "important.txt").read_text() == "keep me"


def test_an_empty_folder_is_taken_and_the_umask_kept(place):
    (place / "empty").mkdir()
    p = subprocess.run([sys.executable, "-c", "import os, runpy, sys; os.umask(0o002); "
                        "sys.argv = ['insitu', 'run', 's.toml', '--out', 'empty/../fresh']; "
                        "runpy.run_module('coupling', run_name='__main__')"], cwd=place, capture_output=True,
                       text=True)
    assert p.returncode == 0, p.stderr
    assert oct((place / "fresh").stat().st_mode & 0o777) == oct(0o775)
    assert insitu("run", "s.toml", "--out", "empty", cwd=place).returncode == 0
    assert (place / "empty" / "report.json").is_file()


def test_a_name_too_long_is_refused_before_work(place):
    p = insitu("run", "s.toml", "--out", "x" * 300, cwd=place)
    assert p.returncode == 2 and "bytes long" in p.stderr, p.stderr


def test_a_mount_point_is_refused(tmp_path, monkeypatch):
    target = tmp_path / "mnt"
    target.mkdir()
    monkeypatch.setattr(fo.os.path, "ismount", lambda p: str(p) == str(target))
    with pytest.raises(fo.OutputError, match="mount point"):
        fo.check_target(target)


@pytest.mark.parametrize("args", [
    ("pack", "s.toml", "--out", "mystuff"),
    ("export", "lammps", "s.toml", "--out", "mystuff"),
    ("relations", "--out", "mystuff"),
    ("bench", "tradeoff", "--sizes", "300", "--out", "mystuff"),
    ("bench", "stability", "--sizes", "300", "--out", "afile.txt"),
    ("pack", "s.toml", "--out", "."),
])
def test_every_command_keeps_the_rule(place, args):
    before = tree(place)
    p = insitu(*args, cwd=place)
    assert p.returncode == 2, (args, p.stderr)
    assert "Traceback" not in p.stderr, p.stderr
    assert "did not write" in p.stderr or "is a file" in p.stderr or "output folder whole" in p.stderr, p.stderr
    assert tree(place) == before


def test_only_insitu_staging_folders_of_ended_runs_are_cleared(tmp_path):
    """A killed run's staging folder goes at the next run; a look-alike of the user's stays."""
    dead = 2**22 + 12345                                      # beyond pid_max: no such process
    ours = tmp_path / f".res.insitu-new-{dead}-abcdefgh"
    ours.mkdir()
    (ours / fo.STAGING).write_text(json.dumps({"pid": dead}))
    (ours / "half.vtp").write_text("half")
    alike = tmp_path / f".res.insitu-new-{dead}-ijklmnop"
    alike.mkdir()
    (alike / "mine.txt").write_text("the user's")
    alive = tmp_path / f".res.insitu-new-{os.getpid()}-qrstuvwx"
    alive.mkdir()
    (alive / fo.STAGING).write_text(json.dumps({"pid": os.getpid()}))
    with fo.output_folder(tmp_path / "res") as stage:
        (stage / "a.txt").write_text("a")
    assert not ours.exists()
    assert (alike / "mine.txt").read_text() == "the user's" and alive.exists()
    assert sorted(p.name for p in (tmp_path / "res").iterdir()) == [fo.MARKER, "a.txt"]


def test_a_failure_leaves_no_staging_folder_and_no_created_parent(tmp_path):
    with pytest.raises(RuntimeError):
        with fo.output_folder(tmp_path / "new" / "deeper" / "res") as stage:
            (stage / "a.txt").write_text("a")
            raise RuntimeError("the run failed")
    assert list(tmp_path.iterdir()) == []
