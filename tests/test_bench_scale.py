"""`insitu bench scale`: each size in a process of its own, the sizing rule, the fitted exponents."""
import json
import subprocess
import sys

import pytest

from coupling.commands import scale


def test_the_exponent_is_the_slope_of_log_time_against_log_n():
    rows = [{"particles": n, "t": 2.0 * n ** 1.3} for n in (1e3, 1e4, 1e5)]
    assert scale.exponents(rows, "t") == pytest.approx(1.3, rel=1e-12)
    assert scale.exponents(rows[:1], "t") is None


def test_two_small_sizes_run_end_to_end_with_their_own_peak_memory(tmp_path):
    p = subprocess.run([sys.executable, "-m", "coupling.cli", "bench", "scale", "--sizes", "1500,3000",
                        "--out", str(tmp_path / "sc")], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    rows = [json.loads(line) for line in p.stdout.splitlines()]
    assert [r["bench"] for r in rows] == ["scale", "scale"]
    for want, r in zip((1500, 3000), rows):
        assert abs(r["particles"] - want) <= 0.1 * want           # the square holds about N discs
        assert r["converged"] and 0 < r["packing_s"] < r["total_s"] and 0 < r["install_s"] < r["total_s"]
        assert r["peak_rss_mb"] > 50
    assert (tmp_path / "sc" / "scale.png").stat().st_size > 0
    assert len((tmp_path / "sc" / "scale.csv").read_text().splitlines()) == 3
    assert "exponents packing_s" in p.stderr


def test_the_memory_estimate_is_within_a_factor_1_5_of_the_peak_of_a_static_installation():
    """`insitu check`'s memory figure (plan.memory_bytes) against the resident peak of a real static
    installation with calibration of 10 000 discs, measured in a process of its own."""
    from coupling.scene.plan import plan_scene
    p = subprocess.run([sys.executable, "-m", "coupling.commands.scale", "10000"], capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 0, p.stderr
    peak = json.loads(p.stdout.splitlines()[-1])["peak_rss_mb"] * 2**20
    estimate = plan_scene(scale.scene(10000)).memory_bytes
    assert peak / 1.5 <= estimate <= 1.5 * peak, (estimate / 2**20, peak / 2**20)
