"""The ``cloth_retarget`` command (``blender -b SCENE.blend -c cloth_retarget ...`` or
``python -m cloth_retarget SCENE.blend ...``): its flags and run (command.py), the job from flags
and job files (job_file.py), and the other processes a run shares its frames with (processes.py).
Only calls the Blender layer (``..blender``)."""

#: The command's name (``blender -c cloth_retarget``), defined before the modules that print it.
PROG = "cloth_retarget"

from .command import main  # noqa: E402

__all__ = ["PROG", "main"]
