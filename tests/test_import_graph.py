"""The layers of the package, as its imports show them: ``core`` (numpy arrays in and out) never
imports Blender's modules nor any layer above it, ``blender`` never imports the user interface
or the command line, neither of those imports the registration, and no module's imports go
round in a circle. Read from the sources (every import, also inside functions), not from what a
run happens to import."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "cloth_retarget"
#: Each layer and the layers of the package it may import (its own included).
MAY_IMPORT = {
    "core": {"core"},
    "blender": {"core", "blender"},
    "cli": {"core", "blender", "cli"},
    "ui": {"core", "blender", "cli", "ui"},  # Retarget in Background runs the command: its name
    "top": {"core", "blender", "cli", "ui", "top"},
}
BLENDER_MODULES = {"bpy", "bmesh", "mathutils", "bpy_extras", "gpu", "blf", "idprop"}


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in MAY_IMPORT else "top"


def imports(path: Path) -> list[tuple[str, bool]]:
    """(module imported, at the module's top level) for every import in ``path``, relative ones
    resolved against the package."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    tree = ast.parse(path.read_text())
    top_level = {id(node) for node in tree.body}
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(alias.name, id(node) in top_level) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            names = [f"{base}.{alias.name}" for alias in node.names]
            # "from . import x" imports the module x; "from .a import f" imports a
            found += [(item if _is_module(item) else base, id(node) in top_level) for item in names]
    return found


def _is_module(name: str) -> bool:
    relative = Path(*name.split("."))
    return (PACKAGE.parent / relative).with_suffix(".py").exists() or (
        PACKAGE.parent / relative / "__init__.py"
    ).exists()


def sources() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def test_each_layer_imports_only_the_layers_beneath_it():
    wrong = []
    for path in sources():
        module = module_name(path)
        for imported, _ in imports(path):
            # the package itself (its __init__: the version, no bpy) is anyone's to read
            if (
                imported.split(".")[0] == "cloth_retarget"
                and imported != "cloth_retarget"
                and layer(imported) not in MAY_IMPORT[layer(module)]
            ):
                wrong.append(f"{module} imports {imported}")
    assert not wrong, wrong


def test_the_core_never_imports_blender():
    wrong = [
        f"{module_name(path)} imports {imported}"
        for path in sources()
        if layer(module_name(path)) == "core"
        for imported, _ in imports(path)
        if imported.split(".")[0] in BLENDER_MODULES
    ]
    assert not wrong, wrong


def test_no_module_imports_go_round_in_a_circle():
    graph = {
        module_name(path): {
            imported
            for imported, top in imports(path)
            if top and imported.startswith("cloth_retarget") and imported != module_name(path)
        }
        for path in sources()
    }
    # a package's __init__ importing its own modules is how Python packages work, not a cycle
    graph = {
        module: {other for other in targets if not module.startswith(other + ".")}
        for module, targets in graph.items()
    }
    cycles, done, path = [], set(), []

    def visit(module: str) -> None:
        if module in path:
            cycles.append(" -> ".join(path[path.index(module) :] + [module]))
            return
        if module in done or module not in graph:
            return
        path.append(module)
        for other in sorted(graph[module]):
            visit(other)
        path.pop()
        done.add(module)

    for module in sorted(graph):
        visit(module)
    assert not cycles, cycles


def test_the_scene_settings_are_read_in_one_module_of_the_blender_layer_and_the_ui():
    """``scene.cloth_retarget`` (the PropertyGroup) is read by blender/settings.py, which makes
    the frozen options and the job of it, and by the user interface; nowhere else."""
    readers = sorted(module_name(path) for path in sources()
                     if any(isinstance(node, ast.Attribute) and node.attr == "cloth_retarget"
                            for node in ast.walk(ast.parse(path.read_text()))))
    allowed = {"cloth_retarget.blender.settings", "cloth_retarget.addon"}  # addon: registers it on the scene
    assert [module for module in readers if module not in allowed and layer(module) != "ui"] == []
