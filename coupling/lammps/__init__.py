"""The bridge to LAMMPS: the installation written as a LAMMPS run (:mod:`.export`), its results read back
(:mod:`.results`), and the ``lmp`` executable found and run (:mod:`.engine`)."""
