"""The command line: the benchmark's JSON lines and exit status 2 for bad input."""
import json
import subprocess
import sys


def insitu(*args):
    return subprocess.run([sys.executable, "-m", "coupling", *args], capture_output=True, text=True)


def test_bench_dem_prints_one_json_object_per_size():
    p = insitu("bench", "dem", "--sizes", "300,600", "--steps", "150", "--threads", "1")
    assert p.returncode == 0, p.stderr
    rows = [json.loads(line) for line in p.stdout.splitlines()]
    assert [r["particles"] for r in rows] == [300, 600]
    for r in rows:
        assert set(r) == {"bench", "particles", "bonds", "steps", "seconds", "bond_updates_per_s",
                          "particle_steps_per_s", "threads"}
        assert r["bench"] == "dem" and r["steps"] == 150 and r["threads"] == 1
        # a dense bonded packing: close to three bonds per disc
        assert 2.3 * r["particles"] < r["bonds"] < 3.0 * r["particles"]
        assert abs(r["bond_updates_per_s"] - r["bonds"] * r["steps"] / r["seconds"]) \
            <= 1e-3 * r["bond_updates_per_s"]


def test_bad_input_exits_2_with_one_message():
    for args, key in ((("bench", "dem", "--sizes", "-5"), "--sizes"),
                      (("bench", "dem", "--sizes", "abc"), "--sizes"),
                      (("bench", "dem", "--threads", "99"), "--threads"),
                      (("bench", "nosuch"), "nosuch")):
        p = insitu(*args)
        assert p.returncode == 2, (args, p.stderr)
        assert key in p.stderr and "Traceback" not in p.stderr
        assert p.stdout == ""
