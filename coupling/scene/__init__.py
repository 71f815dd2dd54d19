"""The scene: its keys (:mod:`.schema`), reading and validating a file (:mod:`.load`), and what a run of it
will model, checked before any work (:mod:`.plan`)."""
from .load import domain_loops, input_files, load_scene
from .schema import MAX_LENGTH, MAX_STRESS, MIN_STRESS, SCHEMA, SceneError

__all__ = ["MAX_LENGTH", "MAX_STRESS", "MIN_STRESS", "SCHEMA", "SceneError", "domain_loops", "input_files",
           "load_scene"]
