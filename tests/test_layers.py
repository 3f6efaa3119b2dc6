"""The rooms of docs/interfaces.md: each imports only from the rooms before it, and no modules import each
other in a circle (a type-only import, under TYPE_CHECKING, may point back within a room)."""

from __future__ import annotations

import ast

from tests.support import REPO

PACKAGES = ("marv_autopilot", "mavlink", "canbridge", "sitl")
EDGES = ("mavlink", "canbridge", "sitl")
# the order of the rooms: a module may import from its own room and from lower ones
RANK = {"wire": 0, "core": 1, "files": 2, "edge": 3, "app": 4, "tools": 5, "commands": 6, "cli": 6}


def room(module: str) -> str:
    head, _, rest = module.partition(".")
    if head in EDGES:
        return head
    return rest.split(".")[0] if rest else "wire"   # the package's own __init__ holds only its version


def rank(module: str) -> int:
    r = room(module)
    return RANK["edge"] if r in EDGES else RANK[r]


def module_name(path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(runtime_only: bool) -> dict[str, set[str]]:
    """module -> the project's modules it imports (with TYPE_CHECKING blocks, unless ``runtime_only``)."""
    paths = [p for pkg in PACKAGES for p in (REPO / pkg).rglob("*.py")]
    known = {module_name(p) for p in paths}
    graph: dict[str, set[str]] = {}
    for path in paths:
        name = module_name(path)
        tree = ast.parse(path.read_text())
        if runtime_only:
            for node in ast.walk(tree):
                if isinstance(node, ast.If) and getattr(node.test, "id", getattr(node.test, "attr", "")) == "TYPE_CHECKING":
                    node.body = []
        found: set[str] = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                found.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                found.add(node.module)
                found.update(f"{node.module}.{a.name}" for a in node.names)
        graph[name] = {m for m in found if m in known and m != name}
    return graph


def test_no_room_imports_from_a_higher_one_and_no_edge_from_another_edge():
    wrong = [f"{a} -> {b}" for a, targets in imports(runtime_only=False).items() for b in sorted(targets)
             if rank(b) > rank(a) or (room(a) in EDGES and room(b) in EDGES and room(a) != room(b))]
    assert wrong == []


def test_no_modules_import_each_other_in_a_circle():
    graph = imports(runtime_only=True)
    state: dict[str, int] = {}
    circles: list[list[str]] = []

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                circles.append(path[path.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt, path + [nxt])
        state[node] = 2

    for start in sorted(graph):
        if start not in state:
            visit(start, [start])
    assert circles == []
