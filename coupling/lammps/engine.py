"""Find and run the LAMMPS executable (``pip install "lammps[mpi]"`` ships ``lmp`` and MPICH)."""
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path


class LammpsError(RuntimeError):
    """LAMMPS is missing or its run failed (the message has the end of its output)."""


def _beside_python(name):
    p = Path(sys.executable).parent / name
    return str(p) if p.is_file() and os.access(p, os.X_OK) else None


def executable():
    """Path of ``lmp``: next to this Python (a virtual environment's bin), else on PATH; None if absent."""
    return _beside_python("lmp") or shutil.which("lmp")


def mpiexec():
    """Path of the MPI launcher that belongs with :func:`executable`, None if absent."""
    lmp = executable()
    if lmp is not None:
        p = Path(lmp).parent / "mpiexec"
        if p.is_file():
            return str(p)
    return shutil.which("mpiexec") or shutil.which("mpirun")


def run(folder, ranks=1, script="in.insitu", timeout=None):
    """Run ``lmp -in script`` in ``folder`` on ``ranks`` MPI ranks.

    Returns
    -------
    float
        Wall time [s].

    Raises
    ------
    LammpsError
        No ``lmp`` (or no MPI launcher for ``ranks > 1``), or LAMMPS stopped
        with an error (the last lines of its output in the message).
    """
    lmp = executable()
    if lmp is None:
        raise LammpsError('lmp: LAMMPS is not installed (pip install "lammps[mpi]")')
    cmd = [lmp, "-in", script, "-log", "log.lammps", "-screen", "none"]
    if ranks > 1:
        launcher = mpiexec()
        if launcher is None:
            raise LammpsError("mpiexec: no MPI launcher found for a run on several ranks")
        cmd = [launcher, "-n", str(int(ranks))] + cmd
    env = dict(os.environ, OMP_NUM_THREADS="1")
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=folder, env=env, capture_output=True, text=True, timeout=timeout)
    seconds = time.perf_counter() - t0
    if proc.returncode != 0:
        log = Path(folder) / "log.lammps"
        tail = (log.read_text() if log.is_file() else proc.stdout + proc.stderr).splitlines()[-15:]
        raise LammpsError(f"lmp in {folder} stopped with status {proc.returncode}:\n" + "\n".join(tail))
    return seconds
