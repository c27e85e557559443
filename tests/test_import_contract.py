"""The import contract of reisom_core, checked on the source (pure AST, nothing is imported):

- layers import only downwards (every import counts, also those inside functions); packages in one layer are
  independent of each other;
- no import cycle between modules through module-level imports;
- reisom_core never imports ROS (rclpy, launch, launch_ros).

The layer order, bottom first, is the one docs/architecture.md describes.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

CORE = Path(__file__).resolve().parents[1] / "reisom_core"

# Bottom first. A module or package of reisom_core may import from a lower layer only.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("errors",),
    ("types", "topics", "configio", "shared_data", "upstream", "determinism", "child_process"),
    ("geometry",),
    ("hand",),
    ("metrics",),
    ("io",),
    ("quality",),  # quality gates over a sequence and its result (optim's config holds their thresholds)
    ("perception", "optim"),
    ("live",),  # the live graph's hand stream and timeline (on top of perception's alignment and optim's frame)
    ("synth",),  # ground truth: synthetic worlds, and real recordings' (registered with perception's ICP)
    ("evaluation",),
    ("viz",),
    ("export",),
    ("batch",),  # many recordings -> one dataset (items, keys, report, merge through export)
    ("bench",),
)
FORBIDDEN_TOP_LEVEL = ("rclpy", "launch", "launch_ros")


@dataclass(frozen=True)
class Import:
    source: str  # importing module, dotted ("reisom_core.io.results")
    target: str  # imported module or name, dotted and absolute
    line: int
    module_level: bool


def module_name(root: Path, path: Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def imports_of(root: Path, path: Path) -> list[Import]:
    """Every import statement of one file, with relative imports made absolute."""
    mod = module_name(root, path)
    package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    top = {id(n) for n in tree.body}
    for n in tree.body:  # imports under a module-level if/try still run at import time
        if isinstance(n, (ast.If, ast.Try)):
            top.update(id(c) for c in ast.walk(n))
    out: list[Import] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [Import(mod, a.name, node.lineno, id(node) in top) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            # "from pkg import sub" imports the submodule pkg.sub when there is one
            for a in node.names:
                sub = f"{target}.{a.name}"
                is_sub = (root.parent / Path(*sub.split("."))).with_suffix(".py").exists() or \
                    (root.parent / Path(*sub.split(".")) / "__init__.py").exists()
                out.append(Import(mod, sub if is_sub else target, node.lineno, id(node) in top))
    return out


def all_imports(root: Path) -> list[Import]:
    return [i for p in sorted(root.rglob("*.py")) for i in imports_of(root, p)]


def layer_of(root: Path, dotted: str) -> tuple[str, int] | None:
    """(top-level part, layer index) of a reisom_core module name; None outside reisom_core or for the root."""
    parts = dotted.split(".")
    if parts[0] != root.name or len(parts) < 2:
        return None
    for k, layer in enumerate(LAYERS):
        if parts[1] in layer:
            return parts[1], k
    raise AssertionError(f"{dotted}: {parts[1]!r} is in no layer of the import contract; add it to LAYERS "
                         "(and to docs/architecture.md)")


def layer_violations(root: Path) -> list[str]:
    bad = []
    for imp in all_imports(root):
        src, dst = layer_of(root, imp.source), layer_of(root, imp.target)
        if src is None or dst is None or src[0] == dst[0]:
            continue
        if dst[1] > src[1]:
            bad.append(f"{imp.source}:{imp.line} imports {imp.target}: upward ({src[0]} is below {dst[0]})")
        elif dst[1] == src[1]:
            bad.append(f"{imp.source}:{imp.line} imports {imp.target}: {src[0]} and {dst[0]} are one layer and "
                       "independent")
    return bad


def module_cycles(root: Path) -> list[list[str]]:
    """Strongly connected components (size > 1 or a self loop) of the module-level import graph."""
    known = {module_name(root, p) for p in root.rglob("*.py")}
    graph: dict[str, set[str]] = {m: set() for m in known}
    for imp in all_imports(root):
        if not imp.module_level:
            continue
        target = imp.target
        while target and target not in known:  # a name inside a module: the module
            target = target.rpartition(".")[0]
        if target and target != imp.source:
            graph[imp.source].add(target)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    comps: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return comps


def forbidden_imports(root: Path) -> list[str]:
    return [f"{i.source}:{i.line} imports {i.target}" for i in all_imports(root)
            if i.target.split(".")[0] in FORBIDDEN_TOP_LEVEL]


def test_layers_import_only_downwards():
    bad = layer_violations(CORE)
    assert not bad, "layering broken (see LAYERS in this file and docs/architecture.md):\n" + "\n".join(bad)


def test_no_import_cycles_between_modules():
    cycles = module_cycles(CORE)
    assert not cycles, "module-level import cycles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


def test_core_never_imports_ros():
    bad = forbidden_imports(CORE)
    assert not bad, "reisom_core must run without ROS:\n" + "\n".join(bad)


@pytest.fixture
def bad_core(tmp_path: Path) -> Path:
    """A tiny package with one of each violation, to show the checks catch them."""
    root = tmp_path / "reisom_core"
    for pkg in ("geometry", "optim", "perception"):
        (root / pkg).mkdir(parents=True)
        (root / pkg / "__init__.py").write_text("")
    (root / "__init__.py").write_text("")
    (root / "errors.py").write_text("")
    (root / "geometry" / "a.py").write_text("def f():\n    from reisom_core.optim import b\n")  # upward
    (root / "optim" / "b.py").write_text("from . import c\nfrom reisom_core.perception import d\n")  # sibling
    (root / "optim" / "c.py").write_text("from .b import x\n")  # cycle b <-> c
    (root / "perception" / "d.py").write_text("import rclpy\nfrom ..errors import E\n")  # ROS; downward is fine
    return root


def test_the_checks_catch_each_violation(bad_core: Path):
    bad = layer_violations(bad_core)
    assert any("geometry.a:2 imports reisom_core.optim.b: upward" in b for b in bad)
    assert any("optim.b:2 imports reisom_core.perception.d" in b and "independent" in b for b in bad)
    assert not any("perception.d" in b.split(" imports ")[0] for b in bad)  # errors is below perception
    assert module_cycles(bad_core) == [["reisom_core.optim.b", "reisom_core.optim.c"]]
    assert forbidden_imports(bad_core) == ["reisom_core.perception.d:1 imports rclpy"]
