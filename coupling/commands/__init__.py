"""The commands behind ``insitu``: each takes a scene (or sizes) and writes one output folder.

``run``, ``check``, ``pack``, ``export`` (LAMMPS), ``relations``, ``bench`` (with ``tradeoff``'s sweeps).
"""
