"""The import-direction contract of STYLE.md: one subpackage per layer, imports downward only."""

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "imitate"
# The layers, bottom first: a module may import its own folder and the folders before it.
LAYERS = ("registry", "store", "sim", "learn", "stages", "sweep", "report", "cli")
TOP = {"__init__", "__main__", "_moved"}  # the package's own files, outside every layer
HEAVY = {"torch", "gymnasium", "mujoco"}
# Modules that must import none of HEAVY at all (the report runs without torch installed).
LIGHT = ("registry", "store", "report/writer", "report/tables", "report/figures",
         "report/curves", "report/aggregate", "report/study", "report/bands")  # fmt: skip


def _imports(path: Path, top_level_only: bool = False) -> set[str]:
    names = set()
    tree = ast.parse(path.read_text())
    for node in tree.body if top_level_only else ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
    return names


def _modules() -> list[Path]:
    return sorted(p for p in PKG.rglob("*.py") if "__pycache__" not in p.parts)


def _layer(path: Path) -> str | None:
    rel = path.relative_to(PKG)
    return rel.parts[0] if len(rel.parts) > 1 else None


def test_every_module_sits_in_a_layer_folder():
    loose = {p.stem for p in _modules() if _layer(p) is None} - TOP
    assert not loose, f"modules outside the layer folders: {loose}"
    folders = {p.name for p in PKG.iterdir() if p.is_dir() and p.name != "__pycache__"}
    assert folders == set(LAYERS), f"folders {folders ^ set(LAYERS)} are not in LAYERS"
    for layer in LAYERS:
        doc = ast.get_docstring(ast.parse((PKG / layer / "__init__.py").read_text()))
        assert doc and "import" in doc.lower(), f"{layer}/__init__.py must say what it may import"


def test_imports_point_downward():
    for path in _modules():
        layer = _layer(path)
        if layer is None:
            continue
        allowed = set(LAYERS[: LAYERS.index(layer) + 1])
        used = {n.split(".")[1] for n in _imports(path) if n.startswith("imitate.")}
        assert used <= allowed, f"{path.relative_to(PKG)} imports up: {used - allowed}"


def test_nothing_imports_cli_and_light_modules_stay_light():
    for path in _modules():
        if _layer(path) != "cli" and path.name != "__main__.py":
            assert not any(n.startswith("imitate.cli") for n in _imports(path)), path
    for light in LIGHT:
        one = PKG / f"{light}.py"
        paths = [one] if one.exists() else (PKG / light).glob("*.py")
        for path in paths:
            heavy = {n.split(".")[0] for n in _imports(path, top_level_only=True)} & HEAVY
            assert not heavy, f"{path.relative_to(PKG)} imports {heavy} at module level"


def test_package_root_stays_cheap():
    assert _imports(PKG / "__init__.py") <= {"os", "imitate"}
    assert not {n.split(".")[0] for n in _imports(PKG / "_moved.py")} & (HEAVY | {"numpy"})


def test_development_page_names_every_module():
    page = (PKG.parent / "docs" / "development.md").read_text()
    section = page.split("## Architecture", 1)[1].split("\n## ", 1)[0]
    for layer in LAYERS:
        assert f"`{layer}/`" in section, f"docs/development.md's architecture lacks {layer}/"
    for path in _modules():
        if path.stem not in TOP:
            assert f"`{path.stem}`" in section, f"the architecture lacks {path.relative_to(PKG)}"


def test_tests_mirror_the_layout():
    tests = PKG.parent / "tests"
    for folder in (p for p in tests.iterdir() if p.is_dir() and p.name not in ("data",)):
        if folder.name == "__pycache__":
            continue
        assert folder.name in LAYERS, f"tests/{folder.name} is not a layer"
        for test in folder.glob("test_*.py"):
            module = test.stem.removeprefix("test_")
            assert (PKG / folder.name / f"{module}.py").exists(), f"{test} tests no module"


def test_no_module_over_350_lines():
    sizes = {str(p.relative_to(PKG)): len(p.read_text().splitlines()) for p in _modules()}
    long = {name: n for name, n in sizes.items() if n > 350}
    assert not long, f"modules over 350 lines (STYLE.md's budget): {long}"


def test_the_flat_layouts_paths_still_import_the_same_modules():
    import importlib

    from imitate import _moved

    for old, new in _moved.MOVED.items():
        assert importlib.import_module(f"imitate.{old}") is importlib.import_module(
            f"imitate.{new}"
        ), old
    from imitate.trpo import CostLearner as Old  # a plug-in of the flat layout

    from imitate.learn.trpo import CostLearner

    assert Old is CostLearner
    assert importlib.import_module("imitate.learn.nets").__spec__.name == "imitate.learn.nets"
