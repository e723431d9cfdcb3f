"""The package import graph of ``manetd/`` is a DAG that follows the layers the
README's "Layout" section lists: a package imports only from layers below its own,
``manetd/testing/`` may import anything, and nothing else imports it.

The graph has one node per package (``control``, ``mission``, ..., ``daemon``,
``testing``), one for the top-level modules (``top``) and one for the command table
``manetd/cli.py`` (``cli``). Its edges are every ``import`` in ``manetd/`` (also inside
functions and ``TYPE_CHECKING`` blocks: a type is a dependency too) and every
string that names a ``manetd`` module (``"manetd.daemon.run_cli"``,
``"manetd.daemon.wiring:khepera_wheels"``: the command and backend tables import
them by name), but for logger names and programs run as another process
(``python -m manetd.cli``: the testbed starts the daemon so).

And the sizes: no module of ``manetd/`` over :data:`MAX_MODULE_LINES` lines, no
function over :data:`MAX_FUNCTION_LINES` lines but those :data:`LONG_FUNCTIONS` lists,
each with why (an entry that is no longer long, or no longer there, fails too).
"""

from __future__ import annotations

import ast
import itertools
import re
from collections.abc import Iterator, Mapping
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "manetd"
README = ROOT / "README.md"
FREE = "testing"
"""The one package outside the layers: it may import anything, nothing imports it."""

Edges = dict[tuple[str, str], list[str]]
"""(from node, to node) -> examples 'importing module -> imported module'."""

_NAMED_MODULE = re.compile(r"manetd(\.\w+)+(:\w+)?")

MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 60
"""From ``def`` to the function's last line, its docstring included."""
LONG_FUNCTIONS = {
    "control/nsb.py:nsb": "the NSB hot path: the tick's priority stack in closed forms over "
                          "plain floats, one frame (tick bench: tick / reference)",
    "control/avoidance.py:_avoid": "the NSB hot path: the avoidance tasks of the stack with their "
                                   "Jacobians, inline (tick bench)",
}
"""``path:qualified name`` -> why it may be longer than :data:`MAX_FUNCTION_LINES`: the
NSB hot path, where a call costs what the tick bench shows. (The compiled kernels
are split into compiled steps like the numpy code they mirror: see
:mod:`manetd.sim.jit`.)"""


def modules(package: Path) -> dict[str, Path]:
    """Dotted name -> file of every module under ``package`` (a package is its
    ``__init__.py``)."""
    out = {}
    for path in sorted(package.rglob("*.py")):
        parts = list(path.relative_to(package.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def node(module: str, packages: set[str]) -> str:
    """The graph node a module belongs to."""
    parts = module.split(".")
    if len(parts) > 1 and parts[1] in packages:
        return parts[1]
    return "cli" if parts[1:] == ["cli"] else "top"


def _not_an_import(parents: Mapping[ast.AST, ast.AST], const: ast.Constant) -> bool:
    """A logger's name (``getLogger("manetd.view")``), or a program another process
    runs (``[python, "-m", "manetd.cli", ...]``)."""
    up = parents.get(const)
    if isinstance(up, ast.Call):
        f = up.func
        name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
        return name == "getLogger" and bool(up.args) and up.args[0] is const
    if isinstance(up, ast.List | ast.Tuple):
        i = next(k for k, e in enumerate(up.elts) if e is const)
        before = up.elts[i - 1] if i else None
        return isinstance(before, ast.Constant) and before.value == "-m"
    return False


def imported(module: str, path: Path, known: Mapping[str, Path]) -> Iterator[str]:
    """The ``manetd`` modules ``module`` (in file ``path``) depends on."""
    tree = ast.parse(path.read_text(), str(path))
    is_package = path.name == "__init__.py"
    parents = {child: parent for parent in ast.walk(tree) for child in ast.iter_child_nodes(parent)}
    for n in ast.walk(tree):
        names: list[str] = []
        if isinstance(n, ast.Import):
            names = [a.name for a in n.names]
        elif isinstance(n, ast.ImportFrom):
            base = n.module or ""
            if n.level:
                here = module.split(".") if is_package else module.split(".")[:-1]
                here = here[:len(here) - (n.level - 1)]
                base = ".".join([*here, *([n.module] if n.module else [])])
            # 'from manetd.daemon import config_cli' imports the module config_cli
            names = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in n.names]
        elif (isinstance(n, ast.Constant) and isinstance(n.value, str)
              and _NAMED_MODULE.fullmatch(n.value) and not _not_an_import(parents, n)):
            names = [n.value.partition(":")[0]]
        for name in names:
            if name == "manetd" or name.startswith("manetd."):
                while name not in known and "." in name:  # manetd.x.Name -> manetd.x
                    name = name.rpartition(".")[0]
                yield name


def import_edges(package: Path) -> Edges:
    """The edges between different nodes of ``package``'s graph."""
    known = modules(package)
    packages = {p.name for p in package.iterdir() if (p / "__init__.py").is_file()}
    edges: Edges = {}
    for module, path in known.items():
        for target in imported(module, path, known):
            a, b = node(module, packages), node(target, packages)
            if a != b:
                edges.setdefault((a, b), []).append(f"{module} -> {target}")
    return edges


def readme_layers(text: str) -> dict[str, int]:
    """Node -> layer number from the README's numbered list of layers (in "Layout")."""
    section = text.split("\n## Layout\n", 1)[1].split("\n## ", 1)[0]
    layers: dict[str, int] = {}
    for number, names in re.findall(r"^(\d+)\. ([^:\n]+):", section, re.MULTILINE):
        for name in re.findall(r"`([^`]+)`", names):
            layers[{"manetd/*.py": "top", "manetd/cli.py": "cli"}.get(name, name)] = int(number)
    return layers


def cycles(edges: Edges) -> list[list[str]]:
    """One cycle (as a closed path of nodes) through each strongly connected group."""
    graph: dict[str, set[str]] = {}
    for a, b in edges:
        graph.setdefault(a, set()).add(b)
        graph.setdefault(b, set())
    found: list[list[str]] = []
    state: dict[str, int] = {}  # 1: on the path, 2: done
    path: list[str] = []

    def visit(n: str) -> None:
        state[n] = 1
        path.append(n)
        for m in sorted(graph[n]):
            if state.get(m) == 1:
                found.append([*path[path.index(m):], m])
            elif m not in state:
                visit(m)
        path.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)
    return found


def layer_problems(edges: Edges, layers: Mapping[str, int]) -> list[str]:
    """Every edge the layers forbid, with an example import."""
    problems = []
    for (a, b), seen in sorted(edges.items()):
        if a == FREE:
            continue
        if b == FREE:
            problems.append(f"{a} imports {FREE} (test support): {seen[0]}")
        elif a not in layers or b not in layers:
            missing = a if a not in layers else b
            problems.append(f"{missing} is in no layer of README.md's Layout ({seen[0]})")
        elif layers[b] >= layers[a]:
            how = "its own layer" if layers[b] == layers[a] else "a higher layer"
            problems.append(f"{a} (layer {layers[a]}) imports {b} ({how}, {layers[b]}): {seen[0]}")
    return problems


def _function_lines(node: ast.AST, where: str, out: dict[str, int]) -> None:
    """Lines of every function under ``node`` into ``out`` (``where`` + qualified name)."""
    for child in ast.iter_child_nodes(node):
        if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            name = f"{where}{child.name}"
            if not isinstance(child, ast.ClassDef):
                out[name] = (child.end_lineno or child.lineno) - child.lineno + 1
            _function_lines(child, f"{name}.", out)


def sizes(package: Path) -> tuple[dict[str, int], dict[str, int]]:
    """Lines of every module (``path``) and of every function (``path:qualified name``,
    nested ones too) of ``package``."""
    mods: dict[str, int] = {}
    funcs: dict[str, int] = {}
    for path in sorted(package.rglob("*.py")):
        rel = path.relative_to(package).as_posix()
        text = path.read_text()
        mods[rel] = len(text.splitlines())
        _function_lines(ast.parse(text, str(path)), f"{rel}:", funcs)
    return mods, funcs


def size_problems(package: Path, long_ok: Mapping[str, str]) -> list[str]:
    """Every module and function too long, and every exemption no longer needed."""
    mods, funcs = sizes(package)
    out = [f"{m}: {n} lines (at most {MAX_MODULE_LINES})" for m, n in mods.items() if n > MAX_MODULE_LINES]
    out += [f"{f}: {n} lines (at most {MAX_FUNCTION_LINES})" for f, n in funcs.items()
            if n > MAX_FUNCTION_LINES and f not in long_ok]
    out += [f"{f}: listed as long, but {'has ' + str(funcs[f]) + ' lines' if f in funcs else 'is gone'}"
            for f in long_ok if funcs.get(f, 0) <= MAX_FUNCTION_LINES]
    return out


def _write(root: Path, files: Mapping[str, str]) -> Path:
    for rel, text in files.items():
        path = root / "manetd" / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root / "manetd"


# -- the repository ---------------------------------------------------------------


def test_readme_lists_every_package_in_a_layer() -> None:
    layers = readme_layers(README.read_text())
    packages = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file()}
    assert set(layers) == (packages - {FREE}) | {"top", "cli"}, layers
    assert layers["top"] == 1 and layers["cli"] == max(layers.values())


def test_the_package_import_graph_is_a_dag() -> None:
    edges = import_edges(PACKAGE)
    assert ("daemon", "mission") in edges and ("sim", "mission") in edges  # the graph is read
    found = cycles(edges)
    assert not found, [" -> ".join(c) + ": " + "; ".join(edges[e][0] for e in itertools.pairwise(c))
                       for c in found]


def test_every_import_goes_down_the_readme_layers() -> None:
    problems = layer_problems(import_edges(PACKAGE), readme_layers(README.read_text()))
    assert not problems, "\n".join(problems)


def test_the_command_table_and_the_backend_table_are_edges() -> None:
    edges = import_edges(PACKAGE)
    assert "manetd.cli -> manetd.daemon.run_cli" in edges[("cli", "daemon")]
    assert "manetd.cli -> manetd.sim.cli" in edges[("cli", "sim")]


def test_no_module_or_function_is_too_long_but_the_listed_hot_paths() -> None:
    problems = size_problems(PACKAGE, LONG_FUNCTIONS)
    assert not problems, "\n".join(problems)


# -- the checker, on made-up packages ---------------------------------------------


def test_a_long_module_a_long_function_and_a_stale_exemption_are_named(tmp_path: Path) -> None:
    body = "".join(f"    x{i} = {i}\n" for i in range(60))
    method = "class C:\n    def long(self) -> None:\n" + body.replace("    ", "        ")
    package = _write(tmp_path, {"__init__.py": "", "low/__init__.py": "", "low/a.py": method,
                                "low/b.py": "X = 1\n" * 401,
                                "low/c.py": "def ok() -> None:\n" + body.split("\n", 1)[1]})
    assert size_problems(package, {"low/c.py:ok": "fast", "low/d.py:gone": "fast"}) == [
        "low/b.py: 401 lines (at most 400)",
        "low/a.py:C.long: 61 lines (at most 60)",
        "low/c.py:ok: listed as long, but has 60 lines",
        "low/d.py:gone: listed as long, but is gone",
    ]


LAYERS = {"top": 1, "low": 2, "high": 3, "cli": 4}


def test_a_cycle_is_found(tmp_path: Path) -> None:
    package = _write(tmp_path, {"__init__.py": "", "low/__init__.py": "", "high/__init__.py": "",
                                "low/a.py": "def f():\n    from manetd.high import b\n",
                                "high/b.py": "from manetd.low.a import f\n"})
    edges = import_edges(package)
    assert edges == {("low", "high"): ["manetd.low.a -> manetd.high.b"],
                     ("high", "low"): ["manetd.high.b -> manetd.low.a"]}
    assert cycles(edges) == [["high", "low", "high"]]
    assert layer_problems(edges, LAYERS) == [
        "low (layer 2) imports high (a higher layer, 3): manetd.low.a -> manetd.high.b"]


@pytest.mark.parametrize(("files", "problem"), [
    ({"low/a.py": "from manetd.high import b\n", "high/b.py": ""},
     "low (layer 2) imports high (a higher layer, 3): manetd.low.a -> manetd.high.b"),
    ({"low/a.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from ..high.b import X\n",
      "high/b.py": ""},
     "low (layer 2) imports high (a higher layer, 3): manetd.low.a -> manetd.high.b"),
    ({"top.py": "T = {'x': 'manetd.low.a:make'}\n", "low/a.py": ""},
     "top (layer 1) imports low (a higher layer, 2): manetd.top -> manetd.low.a"),
    ({"low/a.py": "", "side/__init__.py": "", "side/c.py": "import manetd.low.a\n"},
     "side is in no layer of README.md's Layout (manetd.side.c -> manetd.low.a)"),
    ({"high/b.py": "from manetd.testing.fake import F\n", "testing/__init__.py": "",
      "testing/fake.py": "from manetd.high.b import *\n"},
     "high imports testing (test support): manetd.high.b -> manetd.testing.fake"),
    ({"high/b.py": "import logging\nlog = logging.getLogger('manetd.cli')\n", "cli.py": ""}, None),
    ({"high/b.py": "ARGV = ['python', '-m', 'manetd.cli', 'run']\n", "cli.py": ""}, None),
])
def test_a_forbidden_edge_is_named(tmp_path: Path, files: dict[str, str], problem: str | None) -> None:
    package = _write(tmp_path, {"__init__.py": "", "low/__init__.py": "", "high/__init__.py": "", **files})
    problems = layer_problems(import_edges(package), LAYERS)
    assert problems == ([problem] if problem else [])


def test_layers_are_read_from_the_readme_list() -> None:
    text = ("# x\n\n## Layout\n\nA table.\n\n1. `manetd/*.py`: top\n2. `control`, `loc`: two\n"
            "3. `manetd/cli.py`: the table\n\n## Next\n\n4. `sim`: not this section\n")
    assert readme_layers(text) == {"top": 1, "control": 2, "loc": 2, "cli": 3}
