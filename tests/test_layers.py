"""The layered house (issue 11): every import in ``bayeslag/`` goes downward only.

Every import statement of every module is read with ``ast.walk`` — imports inside functions
count as much as those at the top of a file — and the package is checked for:

* modules that belong to no tier (a new module must be placed in ``TIERS``);
* import circles between modules (strongly connected components of the import graph);
* imports upward across the tiers;
* library modules importing ``bayeslag.cli`` (only the CLI itself may);
* matplotlib or arviz-plots imported outside ``bayeslag/report/``;
* a ``_private`` name imported from another module, or read as ``module._name`` from an
  imported bayeslag module.

Each test collects every violation and prints them all, so that a failure names each import
(file and line) that breaks the rule.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

from conftest import PACKAGE_DIR

# Tiers from the bottom up; a module may import only modules of its own tier or below (and
# never in a circle). Each entry is a module or package prefix under ``bayeslag``.
TIERS: tuple[tuple[str, ...], ...] = (
    ("_internal",),
    ("events",),
    ("cards",),
    ("physics",),
    ("priors", "sources"),
    ("likelihood", "simulate"),
    ("irf",),  # DL3 instrument response: exposure, energy dispersion, the IRF likelihood
    ("numpyro_models", "frequentist"),
    ("inference", "study", "validation", "building"),  # building: source cards from data
    ("evidence",),
    ("compare",),
    ("report",),
    ("workflows",),
    ("",),  # bayeslag/__init__.py, the public face (lazy entry points into the workflows)
    ("cli",),
)
PLOTTING = ("matplotlib", "arviz_plots")


@dataclass(frozen=True)
class Import:
    importer: str  # dotted module name
    target: str  # dotted module name of what is imported (a bayeslag module) or external name
    names: tuple[str, ...]
    line: int

    def where(self) -> str:
        return f"{self.importer.replace('.', '/')}.py:{self.line}"


def _module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE_DIR.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PACKAGE_DIR.rglob("*.py"))}


def _resolve(importer: str, is_package: bool, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    base = importer.split(".")
    if not is_package:
        base = base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join([*base, *([node.module] if node.module else [])])


def _imports() -> tuple[list[Import], list[tuple[str, int, str]]]:
    """All imports in the package, and ``module._name`` attribute reads on bayeslag modules."""
    modules = _modules()
    found: list[Import] = []
    private_attrs: list[tuple[str, int, str]] = []
    for name, path in modules.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        aliases: dict[str, str] = {}  # local name -> bayeslag module it is bound to
        is_package = path.name == "__init__.py"
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for a in node.names:
                    found.append(Import(name, a.name, (), node.lineno))
                    if a.name.startswith("bayeslag") and a.asname:
                        aliases[a.asname] = a.name
            elif isinstance(node, ast.ImportFrom):
                base = _resolve(name, is_package, node)
                names = tuple(a.name for a in node.names)
                if base.startswith("bayeslag"):
                    # `from bayeslag.x import y` where y is itself a module imports that module
                    plain = []
                    for a in node.names:
                        sub = f"{base}.{a.name}"
                        if sub in modules:
                            found.append(Import(name, sub, (), node.lineno))
                            aliases[a.asname or a.name] = sub
                        else:
                            plain.append(a.name)
                    if plain or not names:
                        found.append(Import(name, base, tuple(plain), node.lineno))
                else:
                    found.append(Import(name, base, names, node.lineno))
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id in aliases and node.attr.startswith("_")
                    and not node.attr.startswith("__")):
                private_attrs.append((f"{name.replace('.', '/')}.py:{node.lineno}",
                                      node.lineno, f"{aliases[node.value.id]}.{node.attr}"))
    return found, private_attrs


def _tier(module: str) -> int | None:
    rel = module.removeprefix("bayeslag").removeprefix(".")
    best: tuple[int, int] | None = None  # (prefix length, tier)
    for tier, prefixes in enumerate(TIERS):
        for prefix in prefixes:
            if prefix == "":
                if rel == "":
                    return tier
                continue
            if rel == prefix or rel.startswith(prefix + "."):
                if best is None or len(prefix) > best[0]:
                    best = (len(prefix), tier)
    return None if best is None else best[1]


def _internal_edges() -> list[Import]:
    modules = _modules()
    return [i for i in _imports()[0] if i.target in modules and i.target != i.importer]


def _report(problems: list[str], what: str) -> str:
    return f"{len(problems)} {what}:\n  " + "\n  ".join(problems)


def test_every_module_has_a_tier():
    missing = [m for m in _modules() if _tier(m) is None]
    assert not missing, _report(missing, "modules in no tier (add them to TIERS)")


def test_no_import_circle():
    graph: dict[str, set[str]] = defaultdict(set)
    for imp in _internal_edges():
        graph[imp.importer].add(imp.target)
    # Tarjan's strongly connected components
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    circles: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                circles.append(sorted(comp))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10_000))
    for v in list(_modules()):
        if v not in index:
            visit(v)
    assert not circles, _report([" <-> ".join(c) for c in circles], "import circles")


def test_imports_go_downward_only():
    upward = []
    for imp in _internal_edges():
        a, b = _tier(imp.importer), _tier(imp.target)
        if a is not None and b is not None and b > a:
            upward.append(f"{imp.where()}: {imp.importer} (tier {a}) imports {imp.target} "
                          f"(tier {b})")
    assert not upward, _report(upward, "upward imports")


def test_library_never_imports_the_cli():
    bad = [f"{i.where()}: imports {i.target}" for i in _internal_edges()
           if (i.target == "bayeslag.cli" or i.target.startswith("bayeslag.cli."))
           and not (i.importer == "bayeslag.cli" or i.importer.startswith("bayeslag.cli."))]
    assert not bad, _report(bad, "library imports of bayeslag.cli")


def test_plotting_only_in_report():
    bad = [f"{i.where()}: imports {i.target}" for i in _imports()[0]
           if i.target.split(".")[0] in PLOTTING
           and not i.importer.startswith("bayeslag.report")]
    assert not bad, _report(bad, "plotting imports outside bayeslag/report")


def test_no_private_name_crosses_a_module():
    imports, attrs = _imports()
    bad = [f"{i.where()}: from {i.target} import {n}" for i in imports
           if i.target.startswith("bayeslag") for n in i.names
           if n.startswith("_") and not n.startswith("__")]
    bad += [f"{where}: reads {what}" for where, _, what in attrs]
    assert not bad, _report(bad, "private names used across modules")


def test_physics_layer_pulls_in_no_numpyro_or_matplotlib():
    """Importing the physics layer (and everything below it) loads neither library."""
    code = ("import sys, bayeslag.physics, bayeslag.cards, bayeslag.events; "
            "bad = [m for m in ('numpyro', 'matplotlib', 'arviz_plots') if m in sys.modules]; "
            "print(','.join(bad))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True)
    assert res.stdout.strip() == ""
