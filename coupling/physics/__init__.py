"""The physics of the hand-off: target stress, inverse displacement, packed zone, installation strategies,
calibration, statistics, installation end to end, and the hand-over to the far field.

| module | holds |
|---|---|
| :mod:`.target` | the virgin stress the zone must carry, and where the zone is |
| :mod:`.inverse` | strain from stress, the displacement map, the stress-free loops |
| :mod:`.zone` | the packed stress-free zone and each particle's target place |
| :mod:`.dem_setup` | the scene's DEM objects: assembly, law, damping, solver, step counts |
| :mod:`.strategies` | the table of installation strategies (A, B, static) and their installers |
| :mod:`.calibration` | (kn, kt/kn) tuning and the calibration loop |
| :mod:`.statistics` | a state's stresses against its target (typed) |
| :mod:`.installation` | a scene installed end to end |
| :mod:`.handover` | the interface to the far field: weights, maps, force balance, files |
"""
