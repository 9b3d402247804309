"""The package's import graph (every ``import`` anywhere in a module, also inside functions and ``TYPE_CHECKING``).

Built with ``ast`` over the sources of ``fin_env``, ``agents`` and ``baselines``; nothing is imported. It must have
no cycle, and its arrows must run one way (house style): ``agents → envs → sensing, dynamics``; ``dynamics`` imports
nothing of ours but ``config`` (and the compile switch ``fin_env._compile``); ``baselines`` imports ``fin_env`` only;
``fin_env`` below the CLI imports neither ``agents`` nor ``baselines``; nothing outside ``fin_env.cli`` imports it.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("fin_env", "agents", "baselines")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def _resolve(name: str, modules: dict[str, Path]) -> str | None:
    """The module of ours that ``name`` (a module or a name inside one) refers to, if any."""
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def import_graph() -> dict[str, set[str]]:
    """module → the modules of ours it imports (self-edges dropped)."""
    modules = _modules()
    graph: dict[str, set[str]] = {}
    for module, path in modules.items():
        package = module if path.name == "__init__.py" else module.rpartition(".")[0]
        targets: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*anchor, base] if base else anchor)
                names = [f"{base}.{alias.name}" for alias in node.names] or [base]
            else:
                continue
            targets |= {t for t in (_resolve(n, modules) for n in names) if t is not None}
        graph[module] = targets - {module}
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every strongly connected component with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def _in(module: str, room: str) -> bool:
    return module == room or module.startswith(room + ".")


def _upward(source: str, target: str) -> str | None:
    """Why the arrow ``source → target`` breaks the house's one-way rule, or None if it is allowed."""
    if _in(target, "fin_env.cli") and not _in(source, "fin_env.cli"):
        return "nothing imports the CLI"
    if _in(source, "fin_env.cli") or _in(source, "fin_env.__main__"):
        return None  # the CLI calls everything
    if _in(source, "fin_env.dynamics") and not any(
        _in(target, ok) for ok in ("fin_env.dynamics", "fin_env.config", "fin_env._compile")
    ):
        return "dynamics imports only config (and fin_env._compile)"
    if _in(source, "fin_env.config") and not _in(target, "fin_env.config"):
        return "config imports nothing else of ours"
    if _in(source, "baselines") and not (_in(target, "fin_env") or _in(target, "baselines")):
        return "baselines import fin_env only"
    if _in(source, "fin_env") and (_in(target, "agents") or _in(target, "baselines")):
        return "fin_env (below the CLI) imports neither agents nor baselines"
    if _in(source, "fin_env.sensing") and _in(target, "fin_env.envs"):
        return "envs → sensing, not back"
    return None


def test_the_import_graph_has_no_cycle() -> None:
    cycles = _cycles(import_graph())
    assert not cycles, f"import cycles (move the shared thing to the room both may import): {cycles}"


def test_every_arrow_points_down() -> None:
    graph = import_graph()
    broken = sorted(
        f"{source} → {target}: {why}"
        for source, targets in graph.items()
        for target in targets
        if (why := _upward(source, target)) is not None
    )
    assert not broken, "upward imports:\n" + "\n".join(broken)


def test_the_graph_sees_function_level_and_type_checking_imports() -> None:
    """The checker is not blind: known arrows made inside functions and under TYPE_CHECKING are in the graph."""
    graph = import_graph()
    assert "agents.ray_backend" in graph["agents.robustness"]  # imported inside _cell_mapper
    assert "fin_env.sensing.ins_run" in graph["fin_env.sensing.figures"]  # under TYPE_CHECKING
    assert "fin_env.config" in graph["fin_env.dynamics.plant"]
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _upward("fin_env.dynamics.lanes", "fin_env.sensing.suite") is not None
    assert _upward("baselines.mpc", "agents.paper") is not None
    assert _upward("agents.paper", "fin_env.cli") is not None
    assert _upward("agents.paper", "fin_env.cli.commands") is not None
    assert _upward("fin_env.cli", "fin_env.cli.parser") is None  # the CLI package's own modules
