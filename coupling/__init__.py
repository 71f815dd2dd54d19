"""coupling: the only place where the continuum (fem) and the particles (dem) meet.

``run_scene`` (the Python API of ``insitu run``) installs the virgin stress of
a scene; ``handover`` builds, writes and loads the interface for a later
excavation coupling (``handover.load(folder)``).

The names are imported on first use, so that ``insitu`` starts (and answers a
Ctrl-C) before numpy, numba and scikit-fem are loaded.
"""
import importlib

__version__ = "0.2.0"

_LAZY = {"run_scene": ("commands.run", "run_scene"), "handover": ("physics.handover", None)}

__all__ = ["__version__", *_LAZY]


def __getattr__(name):
    if name not in _LAZY:
        raise AttributeError(f"module 'coupling' has no attribute {name!r}")
    module, attr = _LAZY[name]
    mod = importlib.import_module(f".{module}", __name__)
    return mod if attr is None else getattr(mod, attr)
