"""The ``cloth_retarget`` command (``blender -b SCENE.blend -c cloth_retarget ...`` or
``python -m cloth_retarget SCENE.blend ...``): its flags and run (command.py), the job from flags
and job files (job_file.py), and the other processes a run shares its frames with (processes.py).
Only calls the Blender layer (``..blender``)."""

from .command import PROG, main

__all__ = ["PROG", "main"]
