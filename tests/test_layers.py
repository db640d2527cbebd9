"""The import-direction contract of STYLE.md: layers import downward only."""

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "imitate"
# module -> the imitate modules it may import
ALLOWED = {
    "algorithms": set(),
    "tasks": {"algorithms"},
    "config": set(),
    "runs": {"config", "tasks"},
    "envs": {"tasks"},
    "fast_step": set(),
    "nets": {"config"},
    "rollout": {"envs", "fast_step", "nets", "tasks"},
    "envpool_sampler": {"nets", "rollout", "tasks"},
    "samplers": {"config", "envpool_sampler", "rollout", "tasks"},
    "costs": {"rollout", "nets", "config", "tasks"},
    "trpo_math": {"config"},
    "trpo": {"rollout", "nets", "config", "trpo_math"},
    "bc": {"nets"},
    "display": set(),
    "lineage": {"runs"},
    "harness": {
        "config",
        "display",
        "lineage",
        "nets",
        "rollout",
        "runs",
        "samplers",
        "tasks",
        "trpo",
    },  # fmt: skip
    "expert": {"config", "costs", "harness", "nets", "samplers", "runs", "tasks", "trpo"},
    "demos": {"harness", "rollout", "runs", "samplers", "tasks"},
    "imitation": {
        "algorithms",
        "bc",
        "config",
        "demos",
        "harness",
        "nets",
        "rollout",
        "runs",
        "samplers",
        "tasks",
        "trpo",
    },  # fmt: skip
    "minari_io": {"demos", "envs", "harness", "rollout", "runs", "samplers", "tasks"},
    "jobs": {"algorithms", "config", "runs", "tasks", "imitation"},
    "timings": set(),
    "jobstate": {"algorithms", "jobs", "runs", "tasks", "timings"},
    "executors": {"expert", "harness", "imitation", "jobs", "jobstate", "runs", "tasks"},
    "records": {"runs"},
    "sweep": {"demos", "executors", "jobs", "jobstate", "records", "runs", "tasks"},
    "study": set(),
    "curves": set(),
    "aggregate": set(),
    "paper": {"tasks"},
    "tables": {"algorithms", "paper", "runs", "tasks"},
    "bands": {"algorithms", "tables"},
    "accounting": {"algorithms", "lineage", "runs", "tasks"},
    "diagnose": {
        "algorithms",
        "bands",
        "bc",
        "config",
        "demos",
        "imitation",
        "lineage",
        "paper",
        "runs",
        "samplers",
        "tables",
        "tasks",
    },  # fmt: skip
    "figures": {"algorithms", "curves", "paper", "tasks"},
    "report": {
        "accounting",
        "aggregate",
        "bands",
        "curves",
        "figures",
        "paper",
        "runs",
        "study",
        "tables",
        "tasks",
    },
}
HEAVY = {"torch", "gymnasium", "mujoco"}


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
    return names


def test_imports_point_downward():
    for mod, allowed in ALLOWED.items():
        path = PKG / f"{mod}.py"
        if not path.exists():
            continue
        used = {n.split(".")[1] for n in _imports(path) if n.startswith("imitate.")}
        assert used <= allowed, f"{mod} imports {used - allowed}"


def test_nothing_imports_cli_and_registry_is_light():
    for path in PKG.glob("*.py"):
        assert "imitate.cli" not in _imports(path) or path.name == "__main__.py"
    for light in (
        "algorithms",
        "tasks",
        "config",
        "runs",
        "study",
        "curves",
        "aggregate",
        "bands",
        "report",
    ):
        assert not {n.split(".")[0] for n in _imports(PKG / f"{light}.py")} & HEAVY


def test_readme_architecture_names_every_module():
    readme = (PKG.parent / "README.md").read_text()
    section = readme.split("## Architecture", 1)[1].split("\n## ", 1)[0]
    for path in PKG.glob("*.py"):
        if path.stem != "__init__":
            assert f"`{path.stem}`" in section, f"README's architecture lacks {path.stem}"


def test_every_module_has_a_row_in_the_layer_table():
    top = {"__init__", "__main__", "cli", "cli_common", "cli_runs"}  # the interface: anything
    missing = {p.stem for p in PKG.glob("*.py")} - set(ALLOWED) - top
    assert not missing, f"modules without a layer: {missing}"
    assert all((PKG / f"{m}.py").exists() for m in ALLOWED), "the table names a missing module"


def test_no_module_over_350_lines():
    long = {p.name: n for p in PKG.glob("*.py") if (n := len(p.read_text().splitlines())) > 350}
    assert not long, f"modules over 350 lines (STYLE.md's budget): {long}"
