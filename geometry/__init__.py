"""geometry: plane polygons, the one home of what dem and fem both need (and neither imports from the other).

A domain is ``loops = [outer, hole1, ...]``: (m, 2) arrays of vertices [m],
each closing from its last vertex back to the first. :func:`prepare_loops`
validates and orients one (outer counter-clockwise, holes clockwise).
Numba kernels have pure-numpy references (``*_reference``) used by the tests.
"""
from .polygons import (as_loop, as_loops, boundary_distance, crossing_kernel, crossing_reference, domain_area, first_crossing,
                       inside_kernel, inside_reference, is_simple, loop_ends, points_in_domain, polygon_area,
                       prepare_loops, segments)

__all__ = ["as_loop", "as_loops", "boundary_distance", "crossing_kernel", "crossing_reference", "domain_area", "first_crossing",
           "inside_kernel", "inside_reference", "is_simple", "loop_ends", "points_in_domain", "polygon_area",
           "prepare_loops", "segments"]
