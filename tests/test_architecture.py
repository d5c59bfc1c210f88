"""The shape of ``train/`` and ``baselines/``: the module graph of ``train/`` (imports inside functions
counted) has no cycle and its subpackages import only downwards; imports inside functions are only
of optional heavy dependencies, each with its reason; in every package of the project (the
environment, the baselines, training, the docs' scripts and the tests) no file over 500 lines and no
signature over 12 parameters."""

from __future__ import annotations

import ast
import io
import tokenize
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TRAIN = ROOT / "train"
#: the layers of train/, bottom up: a subpackage may import those of a lower rank only
RANKS = {"config": 0, "runs": 1, "evaluation": 1, "learners": 2, "reports": 3, "experiments": 4,
         "bench": 4, "commands": 5, "cli": 6}
#: inside learners/: what both learners share, the two learners (side by side), the table of both
LEARNER_RANKS = {"process": 0, "sb3": 1, "rllib": 1, "benchmarl": 1, "frameworks": 2}
#: what a function may import (the first import of a function says why in a comment): optional or
#: heavy dependencies used by a few code paths only
OPTIONAL = {"ray", "grpc", "torchrl", "benchmarl", "matplotlib", "vmas", "mpe2", "imageio_ffmpeg"}
#: (file, module) imported inside a function for a reason of its own
EXCEPTIONS = {("train/bench/peers.py", "torch"),  # VMAS' threads, only when the peers are measured
              ("train/commands/bench.py", "train.bench.training"),  # torch only for bench --train
              ("train/learners/rllib/algorithm.py", "coop_env.rllib_env"),  # imports ray, when RLlib runs
              ("train/learners/benchmarl/loading.py", "coop_env.benchmarl_task")}  # imports benchmarl
MAX_LINES, MAX_PARAMS = 500, 12


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in sorted(TRAIN.rglob("*.py"))}


def _imports(path: Path) -> list[tuple[str, ast.AST | None, ast.stmt]]:
    """``(module, enclosing function or None, node)`` of every import of ``path`` (relative ones
    resolved; a name imported from a package that is a submodule counts as that submodule)."""
    tree = ast.parse(path.read_text(), str(path))
    package = _module_name(path) if path.name == "__init__.py" else _module_name(path).rpartition(".")[0]
    out: list[tuple[str, ast.AST | None, ast.stmt]] = []

    def visit(node: ast.AST, function: ast.AST | None) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.Import):
                out.extend((a.name, function, child) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    up = package.split(".")[: len(package.split(".")) - child.level + 1]
                    base = ".".join([*up, base] if base else up)
                for a in child.names:
                    sub = f"{base}.{a.name}"
                    out.append((sub if sub in MODULES else base, function, child))
            inner = child if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)) else function
            visit(child, inner)

    visit(tree, None)
    return out


def _graph() -> dict[str, set[str]]:
    """train module -> the train modules it imports, with the packages each import runs."""
    graph: dict[str, set[str]] = {m: set() for m in MODULES}
    for name, path in MODULES.items():
        for mod, _, _ in _imports(path):
            parts = mod.split(".")
            for k in range(1, len(parts) + 1):  # importing a.b.c runs a and a.b first
                target = ".".join(parts[:k])
                if target in MODULES and target != name and not name.startswith(target + "."):
                    graph[name].add(target)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                strong(w)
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
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            strong(v)
    return out


def _layer(module: str) -> tuple[str, str | None]:
    """``(subpackage of train, part inside learners)``."""
    parts = module.split(".")
    return (parts[1] if len(parts) > 1 else ""), (parts[2] if len(parts) > 2 and parts[1] == "learners" else None)


def test_module_graph_of_train_has_no_cycle():
    graph = _graph()
    assert sum(map(len, graph.values())) > 100  # the imports are read
    assert _cycles(graph) == []


def test_subpackages_import_only_downwards():
    bad = []
    for a, targets in _graph().items():
        (pa, la) = _layer(a)
        for b in targets:
            (pb, lb) = _layer(b)
            if not pa or not pb:  # train/__init__.py
                continue
            if pa != pb and not RANKS[pb] < RANKS[pa]:
                bad.append(f"{a} -> {b}")
            if pa == pb == "learners" and la != lb and la and lb and not LEARNER_RANKS[lb] < LEARNER_RANKS[la]:
                bad.append(f"{a} -> {b}")
    assert bad == []
    assert set(RANKS) == {_layer(m)[0] for m in MODULES if _layer(m)[0]}  # every subpackage has a layer


def _comment_lines(path: Path) -> set[int]:
    return {t.start[0] for t in tokenize.generate_tokens(io.StringIO(path.read_text()).readline)
            if t.type == tokenize.COMMENT}


def test_imports_inside_functions_are_optional_heavy_dependencies_with_a_reason():
    bad = []
    for path in MODULES.values():
        rel = str(path.relative_to(ROOT))
        comments = _comment_lines(path)
        first: dict[int, ast.stmt] = {}  # the first import of each function
        for mod, function, node in _imports(path):
            if function is None:
                continue
            if mod.split(".")[0] not in OPTIONAL and (rel, mod) not in EXCEPTIONS:
                bad.append(f"{rel}:{node.lineno} imports {mod} inside a function")
            first.setdefault(id(function), node)
        for node in first.values():  # says why, on its line or the line before
            if not {node.lineno, node.lineno - 1} & comments:
                bad.append(f"{rel}:{node.lineno}: an import inside a function without its reason")
    assert bad == []


@pytest.mark.parametrize("package", ["coop_env", "baselines", "train", "hydra_plugins", "docs", "tests"])
def test_no_file_over_500_lines_and_no_signature_over_12_parameters(package):
    long_files, wide = [], []
    for path in sorted((ROOT / package).rglob("*.py")):
        text = path.read_text()
        if text.count("\n") > MAX_LINES:
            long_files.append(f"{path.relative_to(ROOT)}: {text.count(chr(10))} lines")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                a = node.args
                n = (len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs) + (a.vararg is not None)
                     + (a.kwarg is not None) - (1 if a.args and a.args[0].arg in ("self", "cls") else 0))
                if n > MAX_PARAMS:
                    wide.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name}: {n} parameters")
    assert long_files == [] and wide == []
