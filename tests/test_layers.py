"""The package's imports run one way: no circle, and no module imports one of a higher layer.

Every import counts, at the top of a module or inside a function. The layers, lowest first:

1. base: ``guards`` (argument and pose checks, pickling, warnings), ``intersect`` (the ray-geom
   numerics), ``launch`` (precisions, recorded and sliced launches, the thread pool): they import
   nothing of raysensor;
2. kernels: ``assets`` (mesh and height-field tables), ``effects`` (the effects' configs and
   kernel), ``cast`` (the cast kernel factory, which compiles the effects in);
3. scene: ``scene`` (geom tables, poses, casting), ``inside`` (which geoms contain a point, casting
   with exclusions), ``mount`` (a sensor's frame and what it skips);
4. sensors: ``cloud``, ``patterns``, ``camera``, ``lidar``, ``rangefinder``, ``io``;
5. model files and checks: ``mjcf`` (sensors declared in the model), ``check`` (against mj_ray);
6. the public names: ``raysensor/__init__.py`` (``from . import Lidar`` imports it);
7. tools: ``models`` (built-in scenes), ``hard_cases``, ``bench``, ``overlay``, ``cli``.

A module may import modules of its own layer or of lower ones; so the core (layers 1-6) never
imports a tool, and the tools reach it only through the CLI or their own imports.
"""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "raysensor"
LAYERS = (
    ("base", {"guards", "intersect", "launch"}),
    ("kernels", {"assets", "effects", "cast"}),
    ("scene", {"scene", "inside", "mount"}),
    ("sensors", {"cloud", "patterns", "camera", "lidar", "rangefinder", "io"}),
    ("model files and checks", {"mjcf", "check"}),
    ("public names", {"__init__"}),
    ("tools", {"models", "hard_cases", "bench", "overlay", "cli"}),
)
LAYER = {module: k for k, (_, modules) in enumerate(LAYERS) for module in modules}


def imports(source: str, name: str) -> dict[str, int]:
    """The package's modules that module ``name`` of ``source`` imports (anywhere in it), each with the
    line of its first import; a name of the package itself (``from . import Lidar``) is ``__init__``."""
    modules = {p.stem for p in PACKAGE.glob("*.py")}
    found: dict[str, int] = {}
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and (node.level == 1 or (node.module or "").startswith("raysensor")):
            module = (node.module or "").removeprefix("raysensor").lstrip(".")
            if module:
                names = [module.split(".")[0]]
            else:
                names = [a.name if a.name in modules else "__init__" for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name.split(".")[1] if "." in a.name else "__init__"
                     for a in node.names if a.name.split(".")[0] == "raysensor"]
        else:
            continue
        for dep in names:
            found.setdefault(dep, node.lineno)
    found.pop(name, None)
    return found


GRAPH = {p.stem: imports(p.read_text(), p.stem) for p in sorted(PACKAGE.glob("*.py"))}


def test_every_module_has_a_layer():
    assert set(GRAPH) == set(LAYER), "place a new module in LAYERS (and in the docstring)"


def test_no_module_imports_a_higher_layer():
    upward = [f"{module}.py:{line} imports {dep} ({LAYERS[LAYER[dep]][0]}) from layer {LAYERS[LAYER[module]][0]}"
              for module, deps in GRAPH.items() for dep, line in deps.items() if LAYER[dep] > LAYER[module]]
    assert not upward, "\n".join(upward)


def test_no_import_circle():
    done: set[str] = set()

    def visit(module: str, path: list[str]) -> None:
        if module in path:
            raise AssertionError("import circle: " + " -> ".join(path[path.index(module):] + [module]))
        if module not in done:
            for dep in GRAPH[module]:
                visit(dep, path + [module])
            done.add(module)

    for module in GRAPH:
        visit(module, [])


def test_the_check_sees_every_form_of_import():
    source = "import raysensor\nimport raysensor.scene\ndef f():\n    from .cast import TILE\n    from . import Lidar, io\n"
    assert imports(source, "x") == {"__init__": 1, "scene": 2, "cast": 4, "io": 5}
