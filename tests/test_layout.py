"""The tree is layered: no import circle anywhere, crossmap never imports dam, io names nothing above it."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("crossmap", "dam")


def _modules() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


def import_graph() -> dict[str, set[str]]:
    """Module -> the project modules it imports, at module level or inside functions alike.

    ``from a.b import c`` is an edge to ``a.b.c`` when that is a module, else to ``a.b``;
    ``import a.b`` to ``a.b``. Parent packages a module's import initializes on the way are not
    edges: they are the same for every module below them."""
    modules = _modules()
    graph = {}
    for name, path in modules.items():
        edges = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in modules else node.module
                           for a in node.names]
            else:
                continue
            edges |= {t for t in targets if t in modules and t != name}
        graph[name] = edges
    return graph


def _cycle(graph) -> list[str] | None:
    state, stack = {}, []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for m in sorted(graph[n]):
            if state.get(m) == 1:
                return stack[stack.index(m):] + [m]
            if m not in state:
                found = visit(m)
                if found:
                    return found
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state:
            found = visit(n)
            if found:
                return found
    return None


def test_there_is_no_import_circle():
    cycle = _cycle(import_graph())
    assert cycle is None, " -> ".join(cycle)


def test_crossmap_never_imports_dam():
    graph = import_graph()
    assert not [(a, b) for a, edges in graph.items() if a.startswith("crossmap") for b in edges
                if b.startswith("dam")]


def test_io_names_no_module_above_it():
    """Formats know the records they read and write, not the stages that use them (upper layers
    register their file kinds themselves, crossmap.io.npz.KIND_MODULES)."""
    below = ("crossmap.io", "crossmap.core", "crossmap.errors", "crossmap.validation", "crossmap.progress")
    above = {m for m in _modules() if m != "crossmap" and not m.startswith(below)}
    graph = import_graph()
    for path in (ROOT / "crossmap" / "io").glob("*.py"):
        code = "\n".join(line for line in path.read_text(encoding="utf-8").splitlines()
                         if not line.lstrip().startswith("#"))
        tree = ast.parse(code)
        doc = {id(n.body[0].value) for n in ast.walk(tree) if isinstance(n, (ast.Module, ast.FunctionDef, ast.ClassDef))
               and n.body and isinstance(n.body[0], ast.Expr) and isinstance(n.body[0].value, ast.Constant)}
        strings = [n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)
                   and id(n) not in doc]
        name = ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        assert not graph[name] & above, (name, graph[name] & above)
        assert not [s for s in strings if any(re.search(rf"\b{re.escape(m)}\b", s) for m in above)], name


def test_modules_stay_small():
    """One concern per module: none past about 450 lines (the exceptions say why)."""
    reasons = {}
    long = {name: n for name, path in _modules().items()
            if (n := len(path.read_text(encoding="utf-8").splitlines())) > 450 and name not in reasons}
    assert not long, long


@pytest.fixture(scope="module")
def kind_files(tmp_path_factory):
    """One file of every NPZ kind, written by one interpreter (which then knows every kind)."""
    folder = tmp_path_factory.mktemp("kinds")
    paths = {kind: folder / f"{kind}.npz" for kind in _MAKE}
    code = "\n".join(_MAKE[kind].format(path=str(path)) for kind, path in paths.items())
    subprocess.run([sys.executable, "-c", code], check=True, cwd=folder)
    return paths


@pytest.mark.parametrize("kind", ["mapper", "dam", "cohen_massaro", "mmm", "phone_mean"])
@pytest.mark.parametrize("first", ["crossmap", "dam"])
def test_every_file_kind_loads_in_a_fresh_interpreter(kind_files, kind, first):
    """`import X; crossmap.load(path)` reads every NPZ kind, whichever package was imported first."""
    code = f"import {first}\nimport crossmap\nprint(type(crossmap.load({str(kind_files[kind])!r})).__name__)"
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    assert out.stdout.strip() == _TYPE[kind]


def test_every_lip_sync_model_loads_through_dam_load_model_in_a_fresh_interpreter(kind_files):
    """`import dam; dam.load_model(path)`, before any estimator module is imported, reads every model kind
    (one interpreter: the first load finds nothing registered, each later one its own kind)."""
    kinds = ["dam", "cohen_massaro", "mmm", "phone_mean"]
    code = "import dam\n" + "".join(f"print(type(dam.load_model({str(kind_files[k])!r})).__name__)\n" for k in kinds)
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    assert out.stdout.split() == [_TYPE[k] for k in kinds]


_TYPE = {"mapper": "CrossMapper", "dam": "DAM", "cohen_massaro": "CohenMassaro", "mmm": "MMM",
         "phone_mean": "PhoneMean"}
_TRAIN = """
import numpy as np, crossmap
from dam import {cls}
from dam.phones import Alignment
rng = np.random.default_rng(0)
phones = [(0.0, 0.3, "sil"), (0.3, 0.5, "M"), (0.5, 0.8, "AA"), (0.8, 1.0, "sil")]
al = Alignment(phones)
t = np.arange(61) / 60
curves = crossmap.Curves(np.column_stack([np.interp(t, [0, .4, .65, 1], [0, 0, .8, 0])]), ["jawOpen"], 60)
est = {cls}({params}).fit([al, al], [curves, curves])
crossmap.save(est, {path!r})
"""
_MAKE = {
    "mapper": """
import warnings, crossmap
from crossmap import examples
from crossmap.mapper import CrossMapper
warnings.simplefilter("ignore")
capture, truth = examples.example_takes(1, seconds=1.5)[0]
crossmap.save(CrossMapper(rig=crossmap.load_character("tilly")).fit(capture), {path!r})
""",
    "dam": _TRAIN.replace("{cls}", "DAM").replace("{params}", "max_modes=1, max_iter=3"),
    "cohen_massaro": _TRAIN.replace("{cls}", "CohenMassaro").replace("{params}", "max_nfev=3"),
    "mmm": _TRAIN.replace("{cls}", "MMM").replace("{params}", "refine=False"),
    "phone_mean": _TRAIN.replace("{cls}", "PhoneMean").replace("{params}", ""),
}
