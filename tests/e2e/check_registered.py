"""Inside the real Blender: the installed extension is enabled and registered.

    blender -b [--factory-startup --addons MODULE] --python-exit-code 1 \
        --python check_registered.py -- MODULE [--in-prefs]

--in-prefs: also require MODULE among the user preferences' enabled add-ons (installed and
enabled by `extension install-file -e`; --factory-startup ignores the preferences).
--toggle: then disable it (everything unregistered, no error) and enable it again (all back).
Also: registering imported no numba, and the bundled numba then loads the compiled kernels
(compiled, or read from numba's cache in the extension's user folder) and runs them.
Prints "E2E-REGISTERED: ok ..." or raises (exit code 1).
"""

import importlib
import os
import sys
import time

import addon_utils
import bpy
import numpy

args = sys.argv[sys.argv.index("--") + 1:]
module = args[0]
problems = []


def check_registered(problems: list[str]) -> None:
    default, loaded = addon_utils.check(module)
    if not loaded:
        problems.append(f"{module} is not loaded (addon_utils.check -> default={default}, loaded={loaded})")
    for cls in ("CLOTHRETARGET_PT_main", "CLOTHRETARGET_PT_options"):
        if not hasattr(bpy.types, cls):
            problems.append(f"bpy.types.{cls} is not registered")
    for op in ("bind", "bake", "retarget", "clear"):
        try:
            getattr(bpy.ops.cloth_retarget, op).get_rna_type()
        except (KeyError, AttributeError) as error:
            problems.append(f"bpy.ops.cloth_retarget.{op} is not registered ({error})")
    if not hasattr(bpy.types.Scene, "cloth_retarget"):
        problems.append("bpy.types.Scene.cloth_retarget does not exist")
    else:
        group = bpy.types.Scene.bl_rna.properties["cloth_retarget"].fixed_type.identifier
        if group != "CLOTHRETARGET_PG_settings":
            problems.append(f"Scene.cloth_retarget points to a {group}")
        bpy.context.scene.cloth_retarget.frame_end  # readable on the current scene


check_registered(problems)
if "--in-prefs" in args and module not in bpy.context.preferences.addons:
    enabled = sorted(bpy.context.preferences.addons.keys())
    problems.append(f"{module} is not enabled in the preferences: {enabled}")
try:
    import trimesh  # the bundled wheel, installed into the extensions' site-packages on enable

    trimesh_version = trimesh.__version__
    if trimesh_version != "5.2.4":
        problems.append(f"trimesh {trimesh_version} imported, not the bundled 5.2.4 ({trimesh.__file__})")
except ImportError as error:
    problems.append(f"the bundled trimesh wheel does not import: {error}")
    trimesh_version = None


def check_kernels(problems: list[str]) -> str:
    """numba from the bundled wheels: not imported by registering, then the kernels load and run."""
    if "numba" in sys.modules:
        problems.append("registering imported numba (it must wait for a run)")
        return ""
    compiled = importlib.import_module(f"{module}.cloth_retarget.core.compiled")
    in_blender = importlib.import_module(f"{module}.cloth_retarget.blender.kernels")
    started = time.perf_counter()
    kernels = in_blender.load()  # as a run loads them: numba's cache in the extension's user folder
    if kernels is None:
        problems.append(f"the compiled kernels do not load: {compiled.reason()}")
        return ""
    steps = list(compiled.compile_all())
    seconds = time.perf_counter() - started
    import numba

    cache = os.environ.get("NUMBA_CACHE_DIR", "")
    indexed = any(name.endswith(".nbi") for _, _, names in os.walk(cache) for name in names)
    if "extensions" not in cache or not indexed:
        problems.append(f"numba's cache is not in the extension's user folder: {cache!r}")
    points = numpy.array([[0.0, 0.0, 1.0]])
    mean = kernels.passes.neighbor_mean(points, numpy.array([0, 1], dtype=numpy.int64),
                                        numpy.zeros(1, dtype=numpy.int64), numpy.ones(1))
    if not numpy.array_equal(mean, points):
        problems.append(f"a compiled kernel gave {mean}")
    return (f", numba {numba.__version__} from {os.path.dirname(os.path.dirname(numba.__file__))}: "
            f"{len(steps)} kernels ready in {seconds:.1f} s (cache {cache})")


kernels_line = check_kernels(problems)
toggled = ""
if "--toggle" in args and not problems:
    addon_utils.disable(module, default_set=False)
    left = [name for name in ("CLOTHRETARGET_PT_main", "CLOTHRETARGET_PT_options")
            if hasattr(bpy.types, name)]
    if hasattr(bpy.types.Scene, "cloth_retarget"):
        left.append("Scene.cloth_retarget")
    if addon_utils.check(module)[1] or left:
        problems.append(f"disabling {module} left it loaded or registered: {left}")
    addon_utils.enable(module, default_set=False)
    check_registered(problems)
    toggled = ", disabled (all unregistered) and enabled again"
if problems:
    raise SystemExit("E2E-REGISTERED: FAIL: " + "; ".join(problems))
package = sys.modules[module]
print(f"E2E-REGISTERED: ok {module} loaded from {package.__file__}, operators + panels + "
      f"Scene.cloth_retarget registered, trimesh {trimesh_version}, numpy {numpy.__version__}, "
      f"Blender {bpy.app.version_string}, Python {sys.version.split()[0]}{toggled}{kernels_line}", flush=True)
