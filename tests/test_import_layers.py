"""The package's imports go downwards only, and no module imports itself back (DESIGN.md:
"Layers import downwards only: runtime < envs, models, gaze < algos < tasks < cli").

A small AST check of every `import` and `from ... import` in gazebench/, function-level ones
included (a lazy import still ties the modules together), and of
`importlib.import_module("gazebench....")` with a literal name. Nothing is imported.
"""

from __future__ import annotations

import ast
from pathlib import Path

PKG_DIR = Path(__file__).resolve().parent.parent / "gazebench"

# The rank of each part of the package: a module may import its own part and parts of lower
# or equal rank. `envs` sits below `models` and `gaze`: the envs never import gaze (the gaze
# transform goes on the env above them, in gazebench.algos.ppo_env), while gaze's datasets do
# use the envs. `models` and `gaze` share a rank (the BC policy uses gaze nets, gaze nets use
# backbones); a cycle between their modules is still caught by test_no_import_cycles.
LAYERS = {
    "runtime": 0,
    "envs": 1,
    "models": 2,
    "gaze": 2,
    "algos": 3,
    "tasks": 4,
    "bench": 4,  # the bench command and its studies: they time what the tasks run
    "cli": 5,
}
ROOT_RANK = -1  # `gazebench` itself (sets MUJOCO_GL): every module may import it, it imports none


def modules(pkg_dir: Path) -> dict[str, Path]:
    """Dotted module name -> file, for every .py file of the package."""
    out = {}
    for f in sorted(pkg_dir.rglob("*.py")):
        parts = f.relative_to(pkg_dir.parent).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = f
    return out


def _imported_names(module: str, is_pkg: bool, tree: ast.AST):
    """(dotted name, line) of everything the module imports, relative imports resolved."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                base = node.module or ""
            else:
                here = module.split(".") if is_pkg else module.split(".")[:-1]
                here = here[: len(here) - (node.level - 1)]
                base = ".".join(here + ([node.module] if node.module else []))
            yield base, node.lineno
            for a in node.names:
                yield f"{base}.{a.name}", node.lineno
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute | ast.Name)
            and (node.func.attr if isinstance(node.func, ast.Attribute) else node.func.id)
            in ("import_module", "__import__")
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            yield node.args[0].value, node.lineno


def import_graph(pkg_dir: Path) -> dict[str, dict[str, int]]:
    """module -> {imported module of the package: first line}. Importing one's own parent
    package is left out (Python has it loaded already), as is `x.name` where name is not a
    module (it counts as importing x)."""
    mods = modules(pkg_dir)
    pkg = pkg_dir.name

    def owner(name: str) -> str | None:
        while name:
            if name in mods:
                return name
            name = name.rpartition(".")[0]
        return None

    graph: dict[str, dict[str, int]] = {m: {} for m in mods}
    for m, f in mods.items():
        tree = ast.parse(f.read_text(), filename=str(f))
        for name, line in _imported_names(m, f.name == "__init__.py", tree):
            if name.split(".")[0] != pkg:
                continue
            t = owner(name)
            if t is None or t == m or m.startswith(t + "."):
                continue
            graph[m].setdefault(t, line)
    return graph


def cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    for start in graph:
        if start in index:
            continue
        work = [(start, iter(graph[start]))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            v, children = work[-1]
            w = next(children, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(graph[w])))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    found.append(sorted(comp))
    return found


def part(module: str) -> str | None:
    """The layer part of a module (`gazebench.gaze.data.observer` -> `gaze`); None for the root."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def rank(module: str) -> int:
    p = part(module)
    return ROOT_RANK if p is None else LAYERS[p]


def layer_violations(graph: dict[str, dict[str, int]], pkg_dir: Path) -> list[str]:
    out = []
    for m, targets in graph.items():
        for t, line in targets.items():
            if part(m) != part(t) and rank(t) > rank(m):
                where = modules(pkg_dir)[m].relative_to(pkg_dir.parent)
                out.append(
                    f"{where}:{line}: {m} ({part(m) or 'root'}) imports {t} ({part(t) or 'root'})"
                )
    return sorted(out)


def unlayered(pkg_dir: Path) -> list[str]:
    return sorted({p for m in modules(pkg_dir) if (p := part(m)) is not None and p not in LAYERS})


# -- the package --------------------------------------------------------------------------------
def test_every_part_of_the_package_has_a_layer():
    assert unlayered(PKG_DIR) == [], "add the new part to LAYERS in this test (and DESIGN.md)"


def test_no_import_cycles():
    graph = import_graph(PKG_DIR)
    # a guard against a check gone blind: these edges are real
    assert "gazebench.tasks.registry" in graph["gazebench.cli"]
    assert "gazebench.envs.factory" in graph["gazebench.algos.ppo_env"]
    found = cycles(graph)
    assert found == [], "import cycles (modules importing each other):\n" + "\n".join(
        " ".join(c) for c in found
    )


def test_layers_import_downwards_only():
    graph = import_graph(PKG_DIR)
    found = layer_violations(graph, PKG_DIR)
    assert found == [], (
        "imports against the layers runtime < envs < models, gaze < algos < tasks < cli:\n"
        + "\n".join(found)
    )


# -- the check itself -----------------------------------------------------------------------------
def _write(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        f = root / "gazebench" / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(text)
    return root / "gazebench"


def test_the_check_finds_a_cycle_through_a_function_level_import(tmp_path):
    pkg = _write(
        tmp_path,
        {
            "__init__.py": "",
            "cli.py": "from gazebench.tasks.run import go\n",
            "tasks/__init__.py": "",
            "tasks/run.py": "from ..gaze import provider\n\ndef go():\n    pass\n",
            "gaze/__init__.py": "",
            "gaze/provider.py": "def f():\n    from gazebench.cli import CONF_DIR\n",
            "gaze/other.py": "from . import provider\n",
        },
    )
    graph = import_graph(pkg)
    assert graph["gazebench.gaze.other"] == {"gazebench.gaze.provider": 1}
    assert cycles(graph) == [["gazebench.cli", "gazebench.gaze.provider", "gazebench.tasks.run"]]
    assert layer_violations(graph, pkg) == [
        "gazebench/gaze/provider.py:2: gazebench.gaze.provider (gaze) imports gazebench.cli (cli)"
    ]


def test_the_check_finds_envs_importing_gaze_and_unknown_parts(tmp_path):
    pkg = _write(
        tmp_path,
        {
            "__init__.py": "",
            "envs/__init__.py": "",
            "envs/vector.py": "import importlib\nimportlib.import_module('gazebench.gaze.obs')\n",
            "gaze/__init__.py": "",
            "gaze/obs.py": "from gazebench.envs import vector\n",
            "extras/x.py": "",
        },
    )
    graph = import_graph(pkg)
    assert cycles(graph) == [["gazebench.envs.vector", "gazebench.gaze.obs"]]
    assert layer_violations(graph, pkg) == [
        "gazebench/envs/vector.py:2: gazebench.envs.vector (envs) imports gazebench.gaze.obs (gaze)"
    ]
    assert unlayered(pkg) == ["extras"]
