"""A seed gives the same numbers: report.json (timing aside) and the hand-over, across runs and threads."""
import json
import os
import subprocess
import sys

import numpy as np

from _scenes import small_tunnel


def _run(tmp_path, name, threads):
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps(small_tunnel("dem")))
    out = tmp_path / name
    code = ("import json, sys; from coupling import run_scene; "
            f"run_scene(json.load(open({str(scene)!r})), out={str(out)!r}, progress=False).report")
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads))
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    rep = json.loads((out / "report.json").read_text())
    rep.pop("timing")
    arrays = {}
    for name in ("handover.npz", "state.npz"):
        with np.load(out / name) as z:
            arrays.update({f"{name}:{k}": z[k] for k in z.files})
    return rep, arrays


def test_same_numbers_across_runs_and_thread_counts(tmp_path):
    one, h1 = _run(tmp_path, "one", 1)
    again, h1b = _run(tmp_path, "again", 1)
    two, h2 = _run(tmp_path, "two", 2)
    for other, h in ((again, h1b), (two, h2)):
        assert json.dumps(other, sort_keys=True) == json.dumps(one, sort_keys=True)
        for k in h1:
            assert np.array_equal(h[k], h1[k]), k
