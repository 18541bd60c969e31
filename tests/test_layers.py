"""The package's imports run one way: no circle, and no module imports one of a higher layer.

Every import counts, at the top of a module or inside a function. Modules are named by their path in
the package (``mjcf.callback``; a package's ``__init__.py`` by the package's name, the top one as
``__init__``), and a layer lists modules or whole subpackages. The layers, lowest first:

1. base: ``checks`` (argument checks), ``guards`` (pickling, the model a data belongs to,
   warnings): they import nothing of raysensor;
2. kernels: the ``kernels`` subpackage, everything that runs in Warp (``kernels.types``, geom ids,
   precisions and tile sizes; ``kernels.primitives``, the shared math; ``kernels.geoms``, one
   ``ray_<type>`` / ``normal_<type>`` pair per geom type; ``kernels.assets`` and ``kernels.bvh``, the
   acceleration structures; ``kernels.effects``, the effects' Warp code; ``kernels.cast``, the cast
   kernel factory; ``kernels.launch``, launching and the thread pool), and ``effects`` (the effects'
   configs and runtime);
3. scene: the ``scene`` subpackage (``scene.tables``, the model side; ``scene.poses``, the data
   side; ``scene.casting``, one cast; ``scene.scene``, the Scene facade), ``inside`` (which geoms
   contain a point), ``mount`` (a sensor's frame and what it skips);
4. sensors: the ``sensors`` subpackage (``sensors.pipeline``, the one path of a sensor's frame;
   ``sensors.rays``, ray generation; ``sensors.camera``, ``sensors.lidar``, ``sensors.rangefinder``,
   ``sensors.patterns``, ``sensors.cloud``), and ``io`` (saving files);
5. model files and checks: ``mjcf`` (sensors declared in the model: ``mjcf.keys``, ``mjcf.declare``,
   ``mjcf.spec``, ``mjcf.callback``, ``mjcf.attached``), ``check`` (against mj_ray);
6. the public names: ``raysensor/__init__.py`` (``from . import Lidar`` imports it);
7. tools: ``bench`` (the benchmarks, with the built-in scenes ``bench.models`` and the hard-case
   families ``bench.hard_cases``), ``overlay``, ``cli``.

A module may import modules of its own layer or of lower ones; so the core (layers 1-6) never
imports a tool, and the tools reach it only through the CLI or their own imports.
"""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "raysensor"
LAYERS = (
    ("base", {"checks", "guards"}),
    ("kernels", {"kernels", "effects"}),
    ("scene", {"scene", "inside", "mount"}),
    ("sensors", {"sensors", "io"}),
    ("model files and checks", {"mjcf", "check"}),
    ("public names", {"__init__"}),
    ("tools", {"bench", "overlay", "cli"}),
)


def module_name(path: Path) -> str:
    """``mjcf/callback.py`` -> ``mjcf.callback``; ``mjcf/__init__.py`` -> ``mjcf``; the top ``__init__``."""
    parts = path.relative_to(PACKAGE).with_suffix("").parts
    if parts[-1] == "__init__" and len(parts) > 1:
        parts = parts[:-1]
    return ".".join(parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def layer(module: str) -> int:
    """The layer of a module: its own entry, else its nearest package's."""
    parts = module.split(".")
    for k in range(len(parts), 0, -1):
        for n, (_, names) in enumerate(LAYERS):
            if ".".join(parts[:k]) in names:
                return n
    raise KeyError(module)


def resolve(name: str) -> str:
    """The module of the package that a dotted name ``a.b.c`` (module or name in one) belongs to."""
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        if ".".join(parts[:k]) in MODULES:
            return ".".join(parts[:k])
    return "__init__"


def imports(source: str, name: str, is_package: bool = False) -> dict[str, int]:
    """The package's modules that module ``name`` (a package's ``__init__`` if ``is_package``) of
    ``source`` imports anywhere in it, each with the line of its first import; a name of the package
    itself (``from . import Lidar``) counts as its ``__init__``."""
    here = [] if name == "__init__" else name.split(".")
    if not is_package:
        here = here[:-1]  # a module's relative imports start at its package
    found: dict[str, int] = {}
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").split(".")[0] == "raysensor"):
            if node.level:
                base = here[:len(here) - (node.level - 1)] if node.level > 1 else here
                prefix = ".".join([*base, *(node.module.split(".") if node.module else [])])
            else:
                prefix = node.module.removeprefix("raysensor").lstrip(".")
            names = [resolve(f"{prefix}.{a.name}" if prefix else a.name) for a in node.names]
            if prefix:
                names = [n if n.startswith(prefix) else resolve(prefix) for n in names]
        elif isinstance(node, ast.Import):
            names = [resolve(a.name.removeprefix("raysensor").lstrip(".")) for a in node.names
                     if a.name.split(".")[0] == "raysensor"]
        else:
            continue
        for dep in names:
            found.setdefault(dep or "__init__", node.lineno)
    found.pop(name, None)
    return found


GRAPH = {m: imports(p.read_text(), m, p.name == "__init__.py") for m, p in MODULES.items()}


def test_every_module_has_a_layer():
    missing = []
    for module in GRAPH:
        try:
            layer(module)
        except KeyError:
            missing.append(module)
    assert not missing, f"place {missing} in LAYERS (and in the docstring)"


def test_no_module_imports_a_higher_layer():
    upward = [f"{module}:{line} imports {dep} ({LAYERS[layer(dep)][0]}) from layer {LAYERS[layer(module)][0]}"
              for module, deps in GRAPH.items() for dep, line in deps.items() if layer(dep) > layer(module)]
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
    source = "import raysensor\nimport raysensor.scene\ndef f():\n    from .kernels.cast import TILE\n    from . import Lidar, io\n"
    assert imports(source, "x") == {"__init__": 1, "scene": 2, "kernels.cast": 4, "io": 5}


def test_the_kernels_import_nothing_outside_their_package():
    outside = [f"{module}:{line} imports {dep}" for module, deps in GRAPH.items() if module.split(".")[0] == "kernels"
               for dep, line in deps.items() if dep.split(".")[0] != "kernels"]
    assert not outside, "\n".join(outside)


def test_the_check_resolves_a_subpackage(monkeypatch):
    fake = {name: None for name in ("__init__", "scene", "pkg", "pkg.a", "pkg.b")}
    monkeypatch.setitem(globals(), "MODULES", fake)
    source = "from .a import f\nfrom . import b\nfrom ..scene import Scene\nfrom .. import Lidar\nimport raysensor.pkg.a\n"
    assert imports(source, "pkg.c") == {"pkg.a": 1, "pkg.b": 2, "scene": 3, "__init__": 4}
    assert imports("from .a import f\nfrom . import b\n", "pkg", is_package=True) == {"pkg.a": 1, "pkg.b": 2}
