"""Scripts for ParaView's own Python (``pvpython``), run as separate processes.

They import nothing from insitu (pvpython has its own Python and numpy):

* ``inspect_outputs.py FILE...`` prints, as JSON, what ParaView reads from each
  file: points, cells, time steps, and per array its components, their names
  and value ranges;
* ``render_tunnel.py OUT_DIR PNG`` renders the averaged stress of the final
  particle state with the interface (needs a display: ``xvfb-run -a``).

:func:`script` gives a script's path.
"""
from pathlib import Path


def script(name):
    """Path of one of the scripts (``inspect_outputs.py``, ``render_tunnel.py``)."""
    return Path(__file__).with_name(name)
