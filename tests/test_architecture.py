"""The package's layers: every import points down (or within its own layer), and there is no import cycle.

The layers, lowest first, are listed in ``LAYERS``; ``docs/architecture.md`` draws them. Imports inside
function bodies count too: a dependency hidden in a function is still a dependency.
"""

import ast
from pathlib import Path

import pytest

from ctubes._compat import OLD_PATHS

SRC = Path(__file__).resolve().parents[1] / "src" / "ctubes"

# Lowest first. A module may import from its own layer and from any layer below it.
LAYERS = [
    ("base", ["ctubes.errors", "ctubes.tolerances", "ctubes._jax", "ctubes._validate", "ctubes._threads",
              "ctubes._compat", "ctubes._lazy", "ctubes._display"]),
    ("core", ["ctubes.core"]),
    ("io", ["ctubes.io"]),
    ("viz", ["ctubes.viz"]),
    ("variants", ["ctubes.variants"]),
    ("optimize", ["ctubes.optimize"]),
    ("network", ["ctubes.network"]),
    ("fabrication", ["ctubes.fabrication"]),
    ("design", ["ctubes.design"]),
    ("runs", ["ctubes.runs"]),
    ("explorer", ["ctubes.explorer"]),
    ("app", ["ctubes.cli", "ctubes.__main__", "ctubes"]),
]

# Old import paths kept for one release (ctubes._compat maps them onto the new modules).
COMPAT = set(OLD_PATHS)


def module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def layer_of(module: str) -> int:
    best, rank = -1, None
    for i, (_, prefixes) in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best:
                best, rank = len(prefix), i
    assert rank is not None, f"{module} is in no layer: add it to LAYERS"
    return rank


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in SRC.rglob("*.py")}


def imports_of(path: Path, known: set[str]) -> set[str]:
    """The package modules that ``path`` imports, anywhere in the file."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{path}: relative import (use absolute ctubes.* imports)"
            base = node.module or ""
            names = [base] + [f"{base}.{a.name}" for a in node.names]
        else:
            continue
        for name in names:
            if name.startswith("ctubes"):
                while name not in known and "." in name:
                    name = name.rsplit(".", 1)[0]
                if name in known:
                    out.add(name)
    return out


def graph() -> dict[str, set[str]]:
    mods = modules()
    known = set(mods)
    return {m: imports_of(p, known) - {m} for m, p in mods.items() if m not in COMPAT}


def test_every_module_has_a_layer():
    for m in modules():
        layer_of(m)


def test_no_upward_import():
    bad = []
    for m, deps in graph().items():
        if m == "ctubes":
            continue  # the package root re-exports the public API from every layer
        for d in deps:
            if d == "ctubes":
                continue
            if layer_of(d) > layer_of(m):
                bad.append(f"{m} ({LAYERS[layer_of(m)][0]}) -> {d} ({LAYERS[layer_of(d)][0]})")
    assert not bad, "upward imports:\n" + "\n".join(sorted(bad))


def test_nothing_imports_the_old_paths():
    bad = [f"{m} -> {d}" for m, deps in graph().items() for d in deps if d in COMPAT]
    assert not bad, "imports of compatibility re-exports:\n" + "\n".join(sorted(bad))


def test_no_import_cycle():
    g = {m: {d for d in deps if d != "ctubes"} for m, deps in graph().items() if m != "ctubes"}
    # A package's __init__ importing its own submodules is not a cycle of dependencies.
    for m in g:
        g[m] = {d for d in g[m] if not d.startswith(m + ".")}
    state, stack, cycles = {}, [], []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for d in sorted(g.get(m, ())):
            if state.get(d) == 1:
                cycles.append(stack[stack.index(d):] + [d])
            elif d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(g):
        if m not in state:
            visit(m)
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


# Being split; remove an entry when its file is under the limit.
LONG_FILES_PENDING: set[str] = set()


@pytest.mark.parametrize("limit", [600])
def test_no_file_too_long(limit):
    long = {m: n for m, p in modules().items()
            if (n := len(p.read_text().splitlines())) > limit and m not in LONG_FILES_PENDING}
    assert not long, f"files over {limit} lines: {long}"


def test_old_import_paths_still_work():
    import importlib
    import warnings

    for old, new in OLD_PATHS.items():
        with warnings.catch_warnings(record=True):
            warnings.simplefilter("always")
            assert importlib.import_module(old) is importlib.import_module(new)
    from ctubes.run import run_design  # noqa: F401  (the README's module names of the last release)

    from ctubes.runs.pipeline import run_design as new

    assert run_design is new


def _bound_at_top(tree: ast.Module) -> set[str]:
    """Names a module binds at its top level (definitions, assignments, imports), in if/try/with blocks too."""
    names: set[str] = set()

    def visit(body):
        for node in body:
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                names.add(node.name)
            elif isinstance(node, ast.Assign | ast.AnnAssign | ast.AugAssign):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                names.update(n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name))
            elif isinstance(node, ast.Import | ast.ImportFrom):
                names.update((a.asname or a.name).split(".")[0] for a in node.names)
            elif isinstance(node, ast.If | ast.Try | ast.With):
                for block in (node.body, getattr(node, "orelse", []), getattr(node, "finalbody", []),
                              *[h.body for h in getattr(node, "handlers", [])]):
                    visit(block)

    visit(tree.body)
    return names


def _declared_all(tree: ast.Module):
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets):
            return ast.literal_eval(node.value)
    return None


def test_every_public_module_declares_all_and_defines_what_it_lists():
    """A public module (no part of its name starts with ``_``) says what it exports, and exports only real names."""
    missing, bad = [], []
    for m, p in sorted(modules().items()):
        if any(part.startswith("_") for part in m.split(".")):
            continue
        tree = ast.parse(p.read_text())
        declared = _declared_all(tree)
        if declared is None:
            missing.append(m)
            continue
        defined = _bound_at_top(tree)
        lazy = "__getattr__" in defined  # a module that resolves some names on first access
        undefined = [n for n in declared if n not in defined and not lazy]
        if undefined or len(set(declared)) != len(declared):
            bad.append(f"{m}: {undefined or 'duplicates'}")
    assert not missing, "public modules without __all__:\n" + "\n".join(missing)
    assert not bad, "__all__ lists names the module does not define:\n" + "\n".join(bad)


# Functions still over the limit, to be shrunk; remove an entry when its function is under it. The explorer's
# GUI layout builders may stay long (they are one widget after another).
LONG_FUNCTIONS_ALLOWED: set[str] = set()


def _functions(tree: ast.Module, module: str):
    def visit(node, prefix):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                name = f"{prefix}.{child.name}"
                if not isinstance(child, ast.ClassDef):
                    yield name, child.end_lineno - child.lineno + 1
                yield from visit(child, name)

    yield from visit(tree, module)


@pytest.mark.parametrize("limit", [80])
def test_no_function_too_long(limit):
    long = {name: n for m, p in modules().items() for name, n in _functions(ast.parse(p.read_text()), m)
            if n > limit and name not in LONG_FUNCTIONS_ALLOWED}
    assert not long, f"functions over {limit} lines (split them, or allow a GUI layout builder): {long}"


def test_the_architecture_picture_is_current():
    """docs/images/architecture.svg lists today's modules: `python docs/architecture_diagram.py` redraws it."""
    import runpy

    diagram = runpy.run_path(str(SRC.parents[1] / "docs" / "architecture_diagram.py"))
    assert diagram["OUT"].read_text() == diagram["render"](), "run python docs/architecture_diagram.py"
