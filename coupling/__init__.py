"""coupling: the only place where the continuum (fem) and the particles (dem) meet.

``run_scene`` (the Python API of ``insitu run``) installs the virgin stress of
a scene and returns a ``RunResult`` (``.report``, ``.state``); ``load_state``
reads an installed state back from an output folder (an ``InstalledState``:
``.assembly``, ``.law``, ``.damping``, ``.handover``, ``.solver()``);
``handover`` builds, writes and loads the interface to the far field;
``excavate_scene`` (the Python API of ``insitu excavate``) excavates the
scene's opening in stages and returns an ``ExcavationResult``.

The names are imported on first use, so that ``insitu`` starts (and answers a
Ctrl-C) before numpy, numba and scikit-fem are loaded.
"""
import importlib

__version__ = "0.2.0"

_LAZY = {"run_scene": ("commands.run", "run_scene"), "RunResult": ("commands.run", "RunResult"),
         "load_state": ("physics.state", "load"), "InstalledState": ("physics.state", "InstalledState"),
         "handover": ("physics.handover", None), "excavate_scene": ("commands.excavate", "excavate_scene"),
         "ExcavationResult": ("commands.excavate", "ExcavationResult")}

__all__ = ["__version__", *_LAZY]


def __getattr__(name):
    if name not in _LAZY:
        raise AttributeError(f"module 'coupling' has no attribute {name!r}")
    module, attr = _LAZY[name]
    mod = importlib.import_module(f".{module}", __name__)
    return mod if attr is None else getattr(mod, attr)
