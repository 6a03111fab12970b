"""The package's layers import downward only, and no module reads another's private names.

Checked on the source text (``ast``), so the test sees every import and
attribute access, including those inside functions:

* the module import graph of ``fewbeam`` has no cycle;
* a module imports only modules of its own layer or of the layers below
  (:data:`LAYERS`, lowest first);
* no module imports another module's ``_private`` name, and no attribute
  ``x._private`` is read on anything but ``self``, ``cls`` or the module's
  own names (a dunder such as ``__dict__`` is not private).  Third-party
  packages are not fewbeam's layers: ``fewbeam.jit`` registers its cache
  locator in numba's list of locators, which numba keeps private.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "fewbeam"

LAYERS = (
    ("__init__", "units", "_validate", "_config", "jit"),
    ("acoustics",),
    ("world",),
    ("sonar",),
    ("mapping",),
    ("avoidance", "vehicle"),
    ("scenario",),
    ("onboard",),
    ("episode",),
    ("plots",),
    ("campaign",),
    ("design",),
    ("cli", "__main__"),
)
"""fewbeam's layers, lowest first: acoustics ← sonar ← mapping ← avoidance ← onboard /
episode ← campaign ← design ← cli.  A module is named by its first component below ``fewbeam``
(``mapping.motion`` is in ``mapping``)."""


def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE).with_suffix("").parts
        if parts[-1] == "__init__" and len(parts) > 1:
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _layer(module: str) -> int:
    top = module.split(".")[0]
    for index, names in enumerate(LAYERS):
        if top in names:
            return index
    raise AssertionError(f"module fewbeam.{module} is in no layer of LAYERS")


def _resolve(module: str, node: ast.ImportFrom) -> str:
    """The absolute name (below fewbeam) that a ``from … import`` names."""
    if node.level == 0:
        name = node.module or ""
        return name.removeprefix("fewbeam.").removeprefix("fewbeam") if name.startswith(
            "fewbeam") else ""
    package = module.split(".")
    is_package = MODULES[module].name == "__init__.py"
    base = package if is_package else package[:-1]
    base = base[:len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(module: str) -> list[tuple[str, list[str], int]]:
    """(imported fewbeam module, names imported from it, line) for every import."""
    tree = ast.parse(MODULES[module].read_text())
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            target = _resolve(module, node)
            if node.level == 0 and not (node.module or "").startswith("fewbeam"):
                continue
            names = [a.name for a in node.names]
            for name in names:                  # "from . import sonar" imports a module
                sub = f"{target}.{name}" if target else name
                if sub in MODULES:
                    out.append((sub, [], node.lineno))
            if target in MODULES or target == "":
                out.append((target or "__init__", [n for n in names
                                                   if f"{target}.{n}".strip(".") not in MODULES],
                            node.lineno))
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("fewbeam."):
                    out.append((alias.name.removeprefix("fewbeam."), [], node.lineno))
    return out


def _graph() -> dict[str, set[str]]:
    return {m: {t for t, _, _ in _imports(m) if t != m and t in MODULES} for m in MODULES}


def test_every_module_has_a_layer():
    for module in MODULES:
        _layer(module)


def test_no_import_cycle():
    graph = _graph()
    state: dict[str, int] = {}

    def visit(node, stack):
        state[node] = 1
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycle = stack[stack.index(nxt):] + [nxt] if nxt in stack else [node, nxt]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if nxt not in state:
                visit(nxt, stack + [nxt])
        state[node] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_go_downward(module):
    here = _layer(module)
    upward = [(target, line) for target, _, line in _imports(module)
              if target in MODULES and _layer(target) > here]
    assert not upward, f"fewbeam.{module} imports upward: {upward}"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_private_names_of_other_modules(module):
    tree = ast.parse(MODULES[module].read_text())
    third_party = {(a.asname or a.name).split(".")[0] for n in ast.walk(tree)
                   if isinstance(n, ast.Import) for a in n.names
                   if not a.name.startswith("fewbeam")}
    own = {n.name for n in ast.walk(tree)
           if isinstance(n, (ast.FunctionDef, ast.ClassDef, ast.AsyncFunctionDef))}
    own |= {t.id for n in ast.walk(tree) if isinstance(n, ast.Assign)
            for t in n.targets if isinstance(t, ast.Name)}
    found = []
    for target, names, line in _imports(module):
        found += [f"line {line}: from {target} import {n}" for n in names
                  if n.startswith("_") and not n.startswith("__")]
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and node.attr.startswith("_")
                and not node.attr.startswith("__")):
            base = node.value
            root = base
            while isinstance(root, ast.Attribute):
                root = root.value
            if isinstance(root, ast.Name) and root.id in third_party:
                continue
            if isinstance(base, ast.Name) and base.id in ("self", "cls"):
                continue
            if isinstance(base, ast.Name) and base.id in own and node.attr in own:
                continue
            found.append(f"line {node.lineno}: {ast.unparse(node)}")
    assert not found, f"fewbeam.{module} reads private names: {found}"


def test_every_module_with_compiled_functions_stamps_the_cache():
    """A module that compiles with ``fewbeam.jit`` must be in ``COMPILED_SOURCES``, or an edit
    to it would leave the cached functions that call it stale."""
    from fewbeam.jit import COMPILED_SOURCES

    compiling = set()
    for path in MODULES.values():
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
                for deco in node.decorator_list:
                    target = deco.func if isinstance(deco, ast.Call) else deco
                    if isinstance(target, ast.Name) and target.id in ("jit", "inline", "helper"):
                        compiling.add(path.relative_to(PACKAGE).as_posix())
    assert compiling == set(COMPILED_SOURCES)
