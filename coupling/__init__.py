"""coupling: the only place where the continuum (fem) and the particles (dem) meet.

``run_scene`` (CONTRACT.md's Python API) does what ``insitu run`` does;
``handover`` builds, writes and loads the interface for a later excavation
coupling (``handover.load(folder)``).
"""
from . import handover
from .run import run_scene

__all__ = ["handover", "run_scene"]
