"""The paper's two full-size domains: every quality figure of the issue (speed: insitu bench packing)."""
import pytest

from dem.packing import pack
from dem.packing.quality import packing_statistics
from test_packing import arbitrary, square

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("loops, radius", [(square(5.0), 0.0406), (arbitrary(1.0), 0.0051)],
                         ids=["square_5m", "arbitrary"])
def test_paper_domain(loops, radius, seed):
    """Every figure, on five seeds each: the bounds hold for the method, not for one lucky seed."""
    x, r = pack(loops, radius, 0.25, seed=seed)
    st = packing_statistics(x, r, loops)
    assert st["porosity"] <= 0.10
    assert abs(st["radius"]["cv"] - 0.25) <= 0.03
    assert st["radius"]["min"] / st["radius"]["mean"] <= 0.45
    assert st["radius"]["max"] / st["radius"]["mean"] >= 1.8
    assert st["coordination_number"] >= 5.5
    assert st["max_overlap_ratio"] <= 0.10
    assert st["centres_outside"] == 0 and st["max_protrusion_ratio"] <= 0.05
    assert st["rattler_fraction"] <= 0.01
    assert st["fabric_anisotropy"] <= 0.05
    assert st["direction_peak_ratio"] <= 1.5        # square seeds 1-8: 1.15-1.41; a lattice start: ~2.5
    assert st["boundary_covered"]
