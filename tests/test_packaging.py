"""After ``pip install .``: everything the commands need is installed with the package.

The wheel is built from the source tree, installed into a folder of its own
and used from an unrelated working folder, so nothing can be found through
the repository (``examples/``, ``dem/data/``) by accident.
"""
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(site folder, wheel path): the project's wheel installed on its own, without dependencies."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"                  # a copy: building writes build/ and *.egg-info beside the sources
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(".git", "build", "out", "*.egg-info", "__pycache__",
                                                              ".pytest_cache", "tests"))
    p = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp), str(src)],
                       capture_output=True, text=True)
    if p.returncode != 0:
        pytest.fail(f"pip wheel failed:\n{p.stderr[-2000:]}")
    wheel = next(tmp.glob("insitu-*.whl"))
    site = tmp / "site"
    p = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site), str(wheel)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    return site, wheel


def test_the_wheel_holds_every_module_and_data_file(installed):
    _, wheel = installed
    names = set(zipfile.ZipFile(wheel).namelist())
    sources = {p.relative_to(ROOT).as_posix() for pkg in ("dem", "fem", "coupling")
               for p in (ROOT / pkg).rglob("*") if p.suffix in (".py", ".json", ".toml") and "__pycache__" not in p.parts}
    assert sources <= names, sorted(sources - names)


def test_the_installed_package_runs_its_benches_from_anywhere(installed, tmp_path):
    site, _ = installed
    code = ("import coupling, coupling.commands.tradeoff as t; s = t.paper_square(); "
            "assert coupling.__file__.startswith(%r), coupling.__file__; "
            "print(s['name'], len(s['domain']['polygon']))" % str(site))
    p = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
                       env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)})
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == ["paper_square", "4"]
    p = subprocess.run([sys.executable, "-m", "coupling", "--version"], cwd=tmp_path, capture_output=True, text=True,
                       env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)})
    import coupling
    assert p.returncode == 0 and p.stdout.strip() == f"insitu {coupling.__version__}", p.stdout + p.stderr


def test_the_shipped_paper_square_is_the_example():
    shipped = tomllib.loads((ROOT / "coupling" / "data" / "paper_square.toml").read_text())
    example = tomllib.loads((ROOT / "examples" / "paper_square.toml").read_text())
    assert shipped == example
