"""The layer rule, by an AST scan of every import (lazy ones inside functions included).

planner/ is layered: model -> io -> rules -> routing -> robot -> requests -> faces (plot, batch,
cli). A module may import its own layer and the layers before it, never one after it. graphs/
never imports planner/. Pinocchio is imported in exactly one module; python-fcl and OMPL only
under planner/robot/.
"""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ORDER = ["model", "io", "rules", "routing", "robot", "requests", "faces"]
FACES = {"plot", "batch", "cli"}


def _layer(module: str) -> str | None:
    """'planner.rules.checker' -> 'rules'; the faces share one rank; planner/__init__ is the API."""
    parts = module.split(".")
    if parts[0] != "planner" or len(parts) == 1:
        return None
    return "faces" if parts[1] in FACES else parts[1]


def _imports(path: Path) -> list[tuple[int, str]]:
    pkg = ".".join(path.relative_to(ROOT).with_suffix("").parts)
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against the importing module's package
                base = pkg.split(".")[: -node.level]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.append((node.lineno, mod))
            out += [(node.lineno, f"{mod}.{a.name}") for a in node.names]
    return out


def _modules(top: str):
    return sorted((ROOT / top).rglob("*.py"))


def test_every_module_belongs_to_a_layer():
    for path in _modules("planner"):
        rel = path.relative_to(ROOT / "planner").parts
        if rel == ("__init__.py",):
            continue
        layer = "faces" if rel[0] in FACES else rel[0].removesuffix(".py")
        assert layer in ORDER, f"{path}: not in a layer ({ORDER})"


def test_no_module_imports_a_later_layer():
    bad = []
    for path in _modules("planner"):
        rel = path.relative_to(ROOT / "planner").parts
        if rel == ("__init__.py",):
            continue
        own = ORDER.index("faces" if rel[0] in FACES else rel[0].removesuffix(".py"))
        for line, mod in _imports(path):
            layer = _layer(mod)
            if layer is not None and layer in ORDER and ORDER.index(layer) > own:
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {mod}")
    assert not bad, "\n".join(bad)


def test_batch_never_imports_the_cli():
    bad = [f"{p}:{line} {mod}" for p in _modules("planner/batch") for line, mod in _imports(p)
           if mod.startswith("planner.cli")]
    assert not bad, bad


def test_graphs_never_imports_planner():
    bad = [f"{p}:{line} {mod}" for p in _modules("graphs") for line, mod in _imports(p)
           if mod.split(".")[0] == "planner"]
    assert not bad, bad


def test_heavy_libraries_live_in_the_robot_layer():
    where = {"pinocchio": set(), "fcl": set(), "ompl": set()}
    for path in _modules("planner") + _modules("graphs"):
        for _, mod in _imports(path):
            top = mod.split(".")[0]
            if top in where:
                where[top].add(path.relative_to(ROOT).as_posix())
    assert where["pinocchio"] == {"planner/robot/kinematics.py"}, where["pinocchio"]
    for lib in ("fcl", "ompl"):
        assert where[lib] and all(p.startswith("planner/robot/") for p in where[lib]), where[lib]


def test_the_scan_sees_lazy_and_relative_imports(tmp_path):
    """The scanner itself: an import inside a function and a relative import are both found."""
    pkg = ROOT / "planner" / "model" / "_layer_probe.py"
    try:
        pkg.write_text("def f():\n    from ..robot import kinematics\n    import planner.cli\n")
        mods = {m for _, m in _imports(pkg)}
        assert "planner.robot.kinematics" in mods and "planner.cli" in mods
    finally:
        pkg.unlink()
