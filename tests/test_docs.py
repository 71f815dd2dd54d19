"""Documentation that cannot rot: the scene reference is the schema's, and every Python example runs.

Every ```python block of README.md and docs/*.md is run as written, in a
fresh interpreter whose working folder holds a copy of ``examples/`` (the
blocks use relative paths as a user's script would). The pages cite nothing
outside the repository and link only to files that exist.
"""
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def blocks():
    """(page, line, code) of every python block."""
    out = []
    for page in PAGES:
        text = page.read_text()
        for m in re.finditer(r"^```python\n(.*?)^```", text, flags=re.S | re.M):
            out.append((page.relative_to(ROOT).as_posix(), text[:m.start()].count("\n") + 1, m.group(1)))
    return out


def test_the_scene_reference_is_generated_from_the_schema():
    from coupling.scene.schema import SCHEMA, reference
    page = (ROOT / "docs" / "scene.md").read_text()
    assert page == reference(), "docs/scene.md is stale: write coupling.scene.schema.reference() into it"
    for section, keys in SCHEMA.items():
        for key in keys:
            assert f"| `{section}.{key}` |" in page


def test_there_are_examples_to_run():
    found = blocks()
    assert len(found) >= 3 and any(p == "README.md" for p, _, _ in found)


@pytest.mark.parametrize("page, line, code", blocks(), ids=[f"{p}:{n}" for p, n, _ in blocks()])
def test_every_python_example_runs_as_written(tmp_path, page, line, code):
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    p = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, f"{page}:{line}\n{code}\n{p.stderr[-3000:]}"


def test_pages_cite_nothing_outside_the_repository_and_link_to_what_exists():
    for page in PAGES:
        text = page.read_text()
        for word in ("CONTRACT.md", "DESIGN.md", "TOOLCHAIN.md", "../shared"):
            assert word not in text, (page.name, word)
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
            if "://" in target:
                continue
            assert (page.parent / target).exists(), (page.name, target)


def test_every_array_of_the_state_file_is_documented():
    from coupling.physics.state import ARRAYS
    page = (ROOT / "docs" / "formats.md").read_text()
    for key in ARRAYS:
        assert f"| `{key}` |" in page, key
