"""The import graph of the project's packages, its cycles and its classes built across files.

Reads the source of ``uav_sar_sim``, ``agents``, ``sar_common`` and ``tools`` (nothing
is imported) and prints JSON:

- ``modules``: every module, by dotted name;
- ``subpackage_edges``: imports between subpackages (``uav_sar_sim.mavlink`` ->
  ``uav_sar_sim``), with how many module imports make each;
- ``cycles``: the strongly connected module groups (more than one module, or one
  importing itself), counting every import, those under ``if TYPE_CHECKING:`` too;
- ``agents_imports_uav_sar_sim``: the agent side must import nothing of the simulator;
- ``cross_file_bases``: per package, every class whose bases include a project class
  of another module, except Protocol, ABC, Exception, Enum and tuple-like bases (a
  class assembled from parts in other files, where composition was meant).

    python3 tools/import_graph.py [--root DIR] [--out FILE]
"""

from __future__ import annotations

import argparse
import ast
import json
import sys
from collections import defaultdict
from pathlib import Path

PACKAGES = ("uav_sar_sim", "agents", "sar_common", "tools")
EXEMPT_BASES = frozenset(
    {
        "Protocol",
        "ABC",
        "Exception",
        "BaseException",
        "Enum",
        "IntEnum",
        "Flag",
        "IntFlag",
        "StrEnum",
        "NamedTuple",
        "TypedDict",
    }
)
"""Bases a class may take from anywhere: interfaces, errors, enums, record types."""


def module_name(root: Path, path: Path) -> str:
    """The dotted module name of ``path`` (a package's ``__init__`` is the package)."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def find_modules(root: Path) -> dict[str, Path]:
    """Every module of the packages under ``root``, by dotted name."""
    out: dict[str, Path] = {}
    for package in PACKAGES:
        base = root / package
        if not base.is_dir():
            raise FileNotFoundError(f"no package {package}/ under {root}")
        for path in sorted(base.rglob("*.py")):
            out[module_name(root, path)] = path
    return out


def _is_package(name: str, modules: dict[str, Path]) -> bool:
    path = modules.get(name)
    return path is not None and path.name == "__init__.py"


def _resolve(name: str, level: int, here: str, modules: dict[str, Path]) -> str:
    """The absolute module a ``from ... import`` names, relative to module ``here``."""
    if level == 0:
        return name
    package = here if _is_package(here, modules) else here.rpartition(".")[0]
    for _ in range(level - 1):
        package = package.rpartition(".")[0]
    return f"{package}.{name}" if name else package


class ModuleInfo:
    """One module's imports (modules and the names bound from them) and classes."""

    def __init__(self, name: str, tree: ast.Module, modules: dict[str, Path]) -> None:
        self.name = name
        self.imports: set[str] = set()
        self.names: dict[str, tuple[str, str]] = {}
        """Local name -> (module, name in it) of every ``from m import n``."""
        self.classes: dict[str, list[ast.expr]] = {}
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    self._add(alias.name, modules)
            elif isinstance(node, ast.ImportFrom):
                source = _resolve(node.module or "", node.level, name, modules)
                for alias in node.names:
                    sub = f"{source}.{alias.name}"
                    if sub in modules:
                        self._add(sub, modules)
                    else:
                        self._add(source, modules)
                        self.names[alias.asname or alias.name] = (source, alias.name)
        for node in tree.body:
            if isinstance(node, ast.ClassDef):
                self.classes[node.name] = node.bases

    def _add(self, target: str, modules: dict[str, Path]) -> None:
        while target and target not in modules:
            target = target.rpartition(".")[0]
        if target and target != self.name:
            self.imports.add(target)


def subpackage(name: str, modules: dict[str, Path]) -> str:
    """The package a module belongs to (a package is its own)."""
    return name if _is_package(name, modules) else name.rpartition(".")[0] or name


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []
    counter = 0
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                group = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    group.append(member)
                    if member == node:
                        break
                if len(group) > 1:
                    out.append(sorted(group))
    return sorted(out)


def _base_name(expr: ast.expr) -> str | None:
    if isinstance(expr, ast.Name):
        return expr.id
    if isinstance(expr, ast.Attribute):
        return expr.attr
    if isinstance(expr, ast.Subscript):
        return _base_name(expr.value)
    return None


def cross_file_bases(infos: dict[str, ModuleInfo]) -> dict[str, list[dict[str, str]]]:
    """Per package, the classes with a project base class from another module."""

    def origin(module: str, name: str, seen: int = 0) -> tuple[str, str] | None:
        """Where the class ``name`` used in ``module`` is defined (None: not the project's)."""
        info = infos.get(module)
        if info is None or seen > 10:
            return None
        if name in info.classes:
            return module, name
        if name in info.names:
            source, real = info.names[name]
            return origin(source, real, seen + 1)
        return None

    def exempt(module: str, name: str, seen: int = 0) -> bool:
        """The class is (through its bases) a Protocol, ABC, Exception, Enum or record."""
        if seen > 10:
            return False
        for base in infos[module].classes[name]:
            bname = _base_name(base)
            if bname is None:
                continue
            if bname in EXEMPT_BASES or bname.endswith(("Error", "Exception", "Interrupt")):
                return True
            where = origin(module, bname)
            if where is not None and exempt(*where, seen + 1):
                return True
        return False

    out: dict[str, list[dict[str, str]]] = {p: [] for p in PACKAGES}
    for module, info in sorted(infos.items()):
        for cls, bases in info.classes.items():
            for base in bases:
                bname = _base_name(base)
                where = origin(module, bname) if bname else None
                if where is None or where[0] == module or exempt(*where):
                    continue
                out[module.partition(".")[0]].append(
                    {"class": f"{module}.{cls}", "base": f"{where[0]}.{where[1]}"}
                )
    return out


def analyse(root: Path) -> dict:
    """The report ``main`` prints, for the packages under ``root``."""
    modules = find_modules(root)
    infos = {
        name: ModuleInfo(name, ast.parse(path.read_text(), str(path)), modules)
        for name, path in modules.items()
    }
    graph = {name: set(info.imports) for name, info in infos.items()}
    edges: dict[tuple[str, str], int] = defaultdict(int)
    for name, targets in graph.items():
        src = subpackage(name, modules)
        for target in targets:
            dst = subpackage(target, modules)
            if dst != src:
                edges[(src, dst)] += 1
    found = cycles(graph)
    agents_sim = sorted(
        f"{name} -> {t}"
        for name, targets in graph.items()
        if name.split(".")[0] == "agents"
        for t in targets
        if t.split(".")[0] == "uav_sar_sim"
    )
    return {
        "modules": sorted(modules),
        "subpackage_edges": [
            {"from": a, "to": b, "imports": n} for (a, b), n in sorted(edges.items())
        ],
        "cycles": found,
        "cycles_by_package": {p: [c for c in found if c[0].split(".")[0] == p] for p in PACKAGES},
        "agents_imports_uav_sar_sim": bool(agents_sim),
        "agents_to_uav_sar_sim": agents_sim,
        "cross_file_bases": cross_file_bases(infos),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--root", type=Path, default=Path(__file__).resolve().parents[1], help="repository"
    )
    ap.add_argument("--out", type=Path, help="also write the JSON to this file")
    args = ap.parse_args(argv)
    try:
        report = analyse(args.root)
    except (FileNotFoundError, SyntaxError) as exc:
        ap.error(f"--root {args.root}: {exc}")
    text = json.dumps(report, indent=1)
    print(text)
    if args.out is not None:
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
