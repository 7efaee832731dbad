"""The package's layering, read from its source (AST): imports only go one way.

- no import cycle among sea_opt modules (module-level imports; `if TYPE_CHECKING:` blocks are
  for type checkers only and do not run);
- no sea_opt import inside a library function (the `sea-opt` entry point, sea_opt.cli and
  sea_opt.commands, imports its command's modules on use so that `--help` starts fast);
- no module uses another module's `_private` names.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "sea_opt"
ENTRY_POINT = ("sea_opt.cli", "sea_opt.commands")


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in PACKAGE.rglob("*.py")}


def _is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def _resolve(current: str, node: ast.ImportFrom) -> str:
    """The absolute module an ImportFrom names (relative levels resolved)."""
    if node.level == 0:
        return node.module or ""
    base = current.split(".")
    if not _is_package(current):
        base = base[:-1]
    base = base[:len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _targets(current: str, node: ast.AST) -> list[str]:
    """sea_opt modules an import statement loads (a `from pkg import name` of a submodule
    names the submodule)."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names if a.name.split(".")[0] == "sea_opt"]
    if not isinstance(node, ast.ImportFrom):
        return []
    mod = _resolve(current, node)
    if mod.split(".")[0] != "sea_opt":
        return []
    out = []
    for a in node.names:
        sub = f"{mod}.{a.name}"
        out.append(sub if sub in MODULES else mod)
    return out


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or \
        (isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _module_level_imports(tree: ast.Module):
    """Import statements that run when the module is imported (not in functions or classes'
    methods, not under `if TYPE_CHECKING:`)."""
    stack = list(tree.body)
    while stack:
        node = stack.pop()
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        elif isinstance(node, ast.If) and not _is_type_checking(node):
            stack.extend(node.body + node.orelse)
        elif isinstance(node, ast.Try):
            stack.extend(node.body + node.orelse + node.finalbody
                         + [n for h in node.handlers for n in h.body])
        elif isinstance(node, ast.ClassDef):
            stack.extend(n for n in node.body if not isinstance(n, ast.FunctionDef))


TREES = {name: ast.parse(path.read_text(encoding="utf-8")) for name, path in MODULES.items()}


def _graph() -> dict[str, set[str]]:
    graph = {}
    for name, tree in TREES.items():
        deps = set()
        for node in _module_level_imports(tree):
            deps.update(t for t in _targets(name, node) if t in MODULES and t != name)
        graph[name] = deps
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle as a list of modules, or None (iterative depth-first search)."""
    state: dict[str, int] = {}
    for root in sorted(graph):
        if state.get(root):
            continue
        path, iters = [root], [iter(sorted(graph[root]))]
        state[root] = 1
        while iters:
            nxt = next(iters[-1], None)
            if nxt is None:
                state[path.pop()] = 2
                iters.pop()
            elif state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            elif not state.get(nxt):
                state[nxt] = 1
                path.append(nxt)
                iters.append(iter(sorted(graph[nxt])))
    return None


def test_the_checker_finds_a_cycle():
    # The checker itself, on a graph with a known cycle and on one without.
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None


def test_no_import_cycle_among_package_modules():
    # The package __init__ re-exports the public API from every layer; a submodule that
    # imports `sea_opt` itself would close a cycle through it, and is caught here too.
    cycle = _cycle(_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def _functions(tree: ast.Module):
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            yield node


def test_no_package_import_inside_a_library_function():
    found = []
    for name, tree in TREES.items():
        if name.startswith(ENTRY_POINT):
            continue
        for fn in _functions(tree):
            for node in ast.walk(fn):
                if _targets(name, node) if isinstance(node, ast.Import | ast.ImportFrom) \
                        else False:
                    found.append(f"{name}.{fn.name} (line {node.lineno})")
    assert not found, "sea_opt imports inside functions: " + ", ".join(sorted(set(found)))


def _imported_modules(name: str, tree: ast.Module) -> dict[str, str]:
    """Local names bound to sea_opt modules by the module's imports (alias -> module)."""
    out = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "sea_opt":
                    out[a.asname or a.name.split(".")[0]] = a.name
        elif isinstance(node, ast.ImportFrom):
            mod = _resolve(name, node)
            for a in node.names:
                if f"{mod}.{a.name}" in MODULES:
                    out[a.asname or a.name] = f"{mod}.{a.name}"
    return out


def test_no_cross_module_use_of_private_names():
    found = []
    for name, tree in TREES.items():
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and _resolve(name, node).startswith("sea_opt"):
                found += [f"{name}: from {_resolve(name, node)} import {a.name}"
                          for a in node.names
                          if a.name.startswith("_") and not a.name.startswith("__")
                          and f"{_resolve(name, node)}.{a.name}" not in MODULES]
        modules = _imported_modules(name, tree)
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id in modules and node.attr.startswith("_")
                    and not node.attr.startswith("__")):
                found.append(f"{name}: {node.value.id}.{node.attr} (line {node.lineno})")
    assert not found, "private names used across modules: " + ", ".join(found)


def _readme_layers() -> list[list[str]]:
    """The module lines of README's architecture block, top to bottom."""
    text = (PACKAGE.parent / "README.md").read_text(encoding="utf-8")
    block = text.split("## Architecture", 1)[1].split("```", 2)[1]
    layers = []
    for line in block.splitlines()[2:]:  # after 'sea_opt/' and __init__.py
        names = []
        for token in line.split():
            if not (token.endswith(".py") or token.endswith("/")):
                break
            names.append(token.removesuffix(".py").removesuffix("/"))
        if names and line.startswith("  ") and not line.startswith("   "):
            layers.append(names)
    return layers


def test_readme_architecture_is_the_import_order():
    # README: "a module imports only from the lines above it and from modules left of it
    # on its own line". Every package module is on a line, and no import goes up or right.
    where = {m: (i, j) for i, names in enumerate(_readme_layers()) for j, m in enumerate(names)}

    def top(module: str) -> str:
        return module.removeprefix("sea_opt.").split(".")[0]

    listed = {top(m) for m in MODULES if m != "sea_opt"}
    assert listed <= set(where), f"not in README's architecture: {sorted(listed - set(where))}"
    upward = sorted({(top(m), top(d)) for m, deps in _graph().items() if m != "sea_opt"
                     for d in deps if top(d) != top(m) and where[top(d)] >= where[top(m)]})
    assert not upward, f"imports against README's order: {upward}"
