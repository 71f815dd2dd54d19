"""The staged excavation of an opening in an installed DEM zone, coupled to the elastic far field.

| module | holds |
|---|---|
| :mod:`.opening` | the outline, its wall, the convergence probes |
| :mod:`.rock` | the far field as master nodes of the zone's boundary particles, and its fields afterwards |
| :mod:`.stages` | the β-method stages: the core taken out, its forces on the wall scaled by λ, each relaxed |
"""
