"""The layers of docs/architecture.md ("Which layer may import which") against every module's imports, read with
ast (module level, inside functions and type-only ones), so that the page cannot silently become untrue."""

import ast
import re
import sys
from pathlib import Path

import pytest

import autorl_nav

PACKAGE = Path(autorl_nav.__file__).parent
DOC = PACKAGE.parent / "docs" / "architecture.md"
SECTION = "## Which layer may import which"

EVERYTHING = "everything"
# layer -> the other layers it may import (each may import its own modules and the package root, __init__, which
# Python imports first anyway); the same table as docs/architecture.md
ALLOWED = {
    "__init__": set(),
    "sim": set(),
    "env": {"sim"},
    "policies": {"env", "sim", "files"},
    "train": {"policies", "env", "sim", "eval", "files", "plots"},
    "eval": {"policies", "env", "sim", "files", "plots"},
    "search": {"train", "eval", "policies", "env", "files", "plots"},
    "deploy": {"policies", "sim", "files"},
    "plots": set(),
    "files": set(),
    "maps": set(),
    "demo": {"eval", "policies", "env", "sim", "plots"},
    "cli": EVERYTHING,
    "__main__": {"cli"},
}
# (layer, imported layer) -> the only modules of the imported layer it may use
ONLY = {
    ("train", "eval"): {"autorl_nav.eval.episodes", "autorl_nav.eval.rollout"},  # the episode path, not the report
    ("deploy", "policies"): {"autorl_nav.policies.saved", "autorl_nav.policies.saved_checks"},
    ("deploy", "sim"): {"autorl_nav.sim.beams"},
}
# layer -> the only third-party packages it may import (besides the standard library)
THIRD_PARTY = {"plots": {"numpy", "matplotlib"}, "files": {"numpy"}}
NO_JAX = ("jax", "jaxlib", "optax", "flax", "torch", "optuna")  # for deploy/ and the modules it imports


def _modules() -> dict[str, Path]:
    """Every module of the package: dotted name -> file."""
    mods = {}
    for f in sorted(PACKAGE.rglob("*.py")):
        parts = f.relative_to(PACKAGE.parent).with_suffix("").parts
        mods[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = f
    return mods


MODULES = _modules()


def _layer(module: str) -> str:
    """autorl_nav.<layer>[.more] -> layer (a top-level module is its own layer); the package root -> '__init__'."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _node_imports(node: ast.AST) -> list[tuple[int, str, list[str]]]:
    """The imports of one ast node: (line, imported module, names taken from it)."""
    if isinstance(node, ast.Import):
        return [(node.lineno, a.name, []) for a in node.names]
    if isinstance(node, ast.ImportFrom):
        assert node.level == 0, f"line {node.lineno}: a relative import (the package uses absolute ones)"
        return [(node.lineno, node.module, [a.name for a in node.names])]
    return []


def _imports(path: Path) -> list[tuple[int, str, list[str]]]:
    """Every import of a file, at any depth (inside functions and under TYPE_CHECKING too)."""
    return [i for node in ast.walk(ast.parse(path.read_text(), str(path))) for i in _node_imports(node)]


def _in_package(imports: list[tuple[int, str, list[str]]]) -> list[tuple[int, str]]:
    """The package's modules among imports: (line, module); `from pkg import submodule` names the submodule."""
    out = []
    for line, module, names in imports:
        if module.split(".")[0] == "autorl_nav":
            subs = [f"{module}.{n}" for n in names if f"{module}.{n}" in MODULES]
            out += [(line, m) for m in subs or [module]]
    return out


def _where(path: Path) -> str:
    """A file's path relative to the repository (as it is, outside it)."""
    return str(path.relative_to(PACKAGE.parent)) if path.is_relative_to(PACKAGE.parent) else str(path)


def _rule_breaks(module: str, path: Path) -> list[str]:
    """The imports of one module that its layer's row does not allow."""
    layer, allowed = _layer(module), ALLOWED.get(_layer(module))
    rel = _where(path)
    if allowed is None:
        return [f"{rel}: layer {layer!r} has no row in the table (add it to docs/architecture.md and ALLOWED)"]
    breaks = []
    for line, target in _in_package(_imports(path)):
        other = _layer(target)
        if other in ("__init__", layer) or allowed == EVERYTHING:
            continue
        if other not in allowed:
            breaks.append(f"{rel}:{line} imports {target}: {layer} may not import {other}")
        elif (only := ONLY.get((layer, other))) and target not in only:
            breaks.append(f"{rel}:{line} imports {target}: {layer} may use only {sorted(only)} of {other}")
    return breaks


def test_every_module_imports_only_the_layers_its_row_allows():
    breaks = [b for m, p in MODULES.items() for b in _rule_breaks(m, p)]
    assert not breaks, "\n".join(breaks)


def test_a_forbidden_or_unlisted_import_is_named_with_its_line(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("import numpy\n\n\ndef f():\n    from autorl_nav.train.loop import train\n"
                   "    from autorl_nav.eval import results\n")
    assert _rule_breaks("autorl_nav.eval.bad", bad) == [
        f"{bad}:5 imports autorl_nav.train.loop: eval may not import train"]
    assert _rule_breaks("autorl_nav.train.bad", bad) == [
        f"{bad}:6 imports autorl_nav.eval.results: train may use only "
        "['autorl_nav.eval.episodes', 'autorl_nav.eval.rollout'] of eval"]
    assert "no row" in _rule_breaks("autorl_nav.newlayer.bad", bad)[0]


def _defined(path: Path) -> set[str]:
    """The names a module binds at its top level (definitions, assignments, imports), under if/try too."""
    names, todo = set(), list(ast.parse(path.read_text()).body)
    while todo:
        node = todo.pop()
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign, ast.AugAssign, ast.For)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names |= {n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name)}
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names |= {(a.asname or a.name).split(".")[0] for a in node.names}
        elif isinstance(node, (ast.If, ast.Try, ast.With)):
            todo += [n for n in ast.iter_child_nodes(node) if isinstance(n, ast.stmt)]
            todo += [n for h in getattr(node, "handlers", []) for n in h.body]
    return names


def _missing(path: Path) -> list[str]:
    """The imports of the package in a file whose module, or a name taken from it, does not exist."""
    missing = []
    for line, target, names in _imports(path):
        if target.split(".")[0] != "autorl_nav":
            continue
        if target not in MODULES:
            missing.append(f"{_where(path)}:{line}: no module {target}")
            continue
        defined = _defined(MODULES[target])
        missing += [f"{_where(path)}:{line}: {target} has no {n}" for n in names
                    if n not in defined and f"{target}.{n}" not in MODULES]
    return missing


def test_every_import_of_the_package_names_a_module_and_names_that_exist(tmp_path):
    """Imports inside functions too, which fail only when the function runs (a moved module, a renamed helper)."""
    missing = [m for path in MODULES.values() for m in _missing(path)]
    assert not missing, "\n".join(missing)
    stale = tmp_path / "stale.py"
    stale.write_text("def f():\n    from autorl_nav.eval.plots import plot_search\n"
                     "    from autorl_nav.plots import _save, save_figure\n")
    assert _missing(stale) == [f"{stale}:2: no module autorl_nav.eval.plots",
                               f"{stale}:3: autorl_nav.plots has no _save"]


def _third_party(path: Path) -> set[str]:
    """The top-level packages outside the standard library and autorl_nav that a file imports."""
    tops = {module.split(".")[0] for _, module, _ in _imports(path)}
    return {t for t in tops if t not in sys.stdlib_module_names and t not in ("autorl_nav", "__future__")}


@pytest.mark.parametrize("layer", sorted(THIRD_PARTY))
def test_plots_and_files_import_only_numpy_and_matplotlib(layer):
    got = _third_party(MODULES[f"autorl_nav.{layer}"])
    assert got <= THIRD_PARTY[layer], f"autorl_nav/{layer}.py imports {sorted(got - THIRD_PARTY[layer])}"


def test_deploy_and_all_it_imports_import_no_jax():
    graph, todo, seen = _runtime_graph(), [m for m in MODULES if _layer(m) == "deploy"], set()
    while todo:
        if (m := todo.pop()) not in seen:
            seen.add(m)
            todo += [*graph[m], *(".".join(m.split(".")[:i]) for i in range(1, m.count(".") + 1))]  # and its packages
    heavy = {m: sorted(_third_party(MODULES[m]) & set(NO_JAX)) for m in sorted(seen)}
    assert {"autorl_nav.policies.saved", "autorl_nav.files"} <= seen
    assert not {m: h for m, h in heavy.items() if h}


def _runtime_graph() -> dict[str, set[str]]:
    """module -> the package modules it imports when it is imported (module level, not under TYPE_CHECKING)."""
    graph = {}
    for module, path in MODULES.items():
        deps, todo = set(), list(ast.parse(path.read_text()).body)
        while todo:
            node = todo.pop()
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
                todo += node.orelse
            elif isinstance(node, (ast.If, ast.Try)):
                todo += [n for n in ast.iter_child_nodes(node) if isinstance(n, ast.stmt)]
                todo += [n for h in getattr(node, "handlers", []) for n in h.body]
            elif isinstance(node, (ast.Import, ast.ImportFrom)):
                deps |= {m for _, m in _in_package(_node_imports(node)) if m in MODULES and m != module}
        graph[module] = deps
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[str]:
    """The import cycles a depth-first walk of graph meets, each as 'a -> b -> a'."""
    state, cycles = {}, []

    def visit(m: str, stack: list[str]) -> None:
        state[m] = "open"
        for d in sorted(graph[m]):
            if state.get(d) == "open":
                cycles.append(" -> ".join(stack[stack.index(d):] + [d]))
            elif d not in state:
                visit(d, stack + [d])
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    return cycles


def test_no_module_level_import_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a -> b -> c -> a"]
    graph = _runtime_graph()
    assert graph["autorl_nav.__main__"] == {"autorl_nav.cli"}
    assert not (cycles := _cycles(graph)), "\n".join(cycles)


def _doc_table() -> dict[str, tuple[set[str] | str, str]]:
    """The section's table: layer -> (the layers its 'may import' cell names, or 'everything'; the cell's text)."""
    text = DOC.read_text()
    assert SECTION in text, f"{DOC} has no section {SECTION!r}"
    lines = [line for line in text.split(SECTION, 1)[1].split("\n## ", 1)[0].splitlines() if line.startswith("|")]
    header, rows = [c.strip() for c in lines[0].strip("|").split("|")], {}
    for line in lines[2:]:
        cells = dict(zip(header, (c.strip() for c in line.strip("|").split("|"))))
        cell = cells["may import"]
        tokens = [t for t in re.findall(r"`([^`]+)`", cell) if "/" not in t]  # eval/episodes.py: a module, no layer
        rows[re.sub(r"`|/|\.py", "", cells["layer"])] = (EVERYTHING if cell == EVERYTHING else set(tokens), cell)
    return rows


def test_the_table_in_docs_architecture_is_the_one_checked():
    rows = _doc_table()
    assert {name: allowed for name, (allowed, _) in rows.items()} == ALLOWED
    for (layer, other), only in ONLY.items():
        cell = rows[layer][1]
        for module in only:
            assert f"`{module.replace('autorl_nav.', '').replace('.', '/')}.py`" in cell, (layer, module)
