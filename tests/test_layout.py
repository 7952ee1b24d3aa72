"""The package's layout: no import cycles (function-level imports included) and the library never imports the CLI."""

import ast
from pathlib import Path

import sb3_extract

PACKAGE = Path(sb3_extract.__file__).parent


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    """Every module of the package -> the package modules it imports anywhere in its source (lazy imports included)."""
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph = {}
    for name, path in modules.items():
        imported = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                imported.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                imported.add(node.module)
                imported.update(f"{node.module}.{alias.name}" for alias in node.names)
        graph[name] = {m for m in imported if m in modules and m != name}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle as a path ``[a, b, ..., a]``, or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for dep in sorted(graph[node]):
            if state.get(dep) == 1:
                return path[path.index(dep) :] + [dep]
            if dep not in state and (cycle := visit(dep)):
                return cycle
        path.pop()
        state[node] = 2
        return None

    for start in sorted(graph):
        if start not in state and (cycle := visit(start)):
            return cycle
    return None


def test_find_cycle_sees_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_no_import_cycles():
    cycle = find_cycle(import_graph())
    assert cycle is None, f"import cycle: {' -> '.join(cycle or [])}"


def test_library_never_imports_the_cli():
    graph = import_graph()
    cli = {m for m in graph if m == "sb3_extract.cli" or m.startswith("sb3_extract.commands")}
    offenders = {m: sorted(graph[m] & cli) for m in graph if m not in cli and graph[m] & cli}
    assert not offenders, f"modules below the CLI import it: {offenders}"


def test_the_three_pillars_are_at_the_top_and_envs_holds_worlds():
    graph = import_graph()
    for pillar in ("sb3_extract.library", "sb3_extract.skill_model", "sb3_extract.wrapper"):
        assert pillar in graph
    assert sb3_extract.SkillEnvWrapper.__module__ == "sb3_extract.wrapper"
    # the worlds do not depend on the skill machinery: an env runs without a library
    envs = [m for m in graph if m.startswith("sb3_extract.envs")]
    assert envs
    assert not any(graph[m] & {"sb3_extract.wrapper", "sb3_extract.library", "sb3_extract.algos"} for m in envs)


def test_the_offline_pipeline_imports_no_world_and_no_rl():
    graph = import_graph()
    above = ("sb3_extract.envs", "sb3_extract.wrapper", "sb3_extract.algos", "sb3_extract.demo", "sb3_extract.zoo")
    offline = [m for m in graph if m.startswith("sb3_extract.offline")]
    assert len(offline) > 5
    offenders = {m: sorted(d for d in graph[m] if d.startswith(above)) for m in offline}
    assert not any(offenders.values()), offenders
