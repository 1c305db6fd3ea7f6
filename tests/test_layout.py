"""The package's layout holds: roles as folders, imports running one way with no circle, and a public face
that imports in a fresh process."""

import ast
import json
import subprocess
import sys
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "sts_jax"

RANK = {
    "_exports": 0,
    "conventions": 0,
    "paper": 0,
    "fileio": 0,
    "compile_cache": 0,
    "environment": 0,
    "config": 1,
    "plant": 2,
    "reference": 3,
    "controllers": 3,
    "loop": 4,
    "scenario": 5,
    "tuning": 6,
    "report": 6,
    "export": 6,
    "studies": 7,
    "job": 8,
    "bench": 8,
    "tune": 9,
    "view": 9,
    "__main__": 10,
}
"""The floors of the package, bottom up: a room imports only rooms on its own floor or below."""


def _module_name(path: Path) -> str:
    parts = path.relative_to(PKG.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """Every sts_jax module ``path`` imports at run time (function bodies included, TYPE_CHECKING not)."""
    tree = ast.parse(path.read_text())
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip.update(id(n) for n in ast.walk(node))
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.startswith("sts_jax"):
                for alias in node.names:
                    full = f"{mod}.{alias.name}"
                    out.add(
                        full
                        if (PKG.parent / full.replace(".", "/")).with_suffix(".py").exists()
                        or (PKG.parent / full.replace(".", "/")).is_dir()
                        else mod
                    )
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("sts_jax"))
    return out


def _room(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


GRAPH = {_module_name(p): _imports(p) for p in PKG.rglob("*.py")}


def test_every_room_has_a_floor():
    rooms = {_room(m) for m in GRAPH} - {"__init__"}
    assert rooms <= set(RANK), sorted(rooms - set(RANK))


def test_no_import_runs_back_up():
    up = [
        (m, d)
        for m, deps in GRAPH.items()
        for d in deps
        if _room(m) != "__init__" and _room(d) != "__init__" and RANK[_room(d)] > RANK[_room(m)]
    ]
    assert not up, up


def test_no_import_circle_between_rooms_or_modules():
    def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
        found, state = [], {}

        def visit(n: str, stack: list[str]) -> None:
            state[n] = 1
            for d in graph.get(n, ()):
                if d == n:
                    continue
                if state.get(d) == 1:
                    found.append(stack[stack.index(d) :] + [d] if d in stack else [n, d])
                elif d not in state:
                    visit(d, stack + [d])
            state[n] = 2

        for n in graph:
            if n not in state:
                visit(n, [n])
        return found

    modules = {m: {d for d in deps if d in GRAPH} for m, deps in GRAPH.items()}
    assert not cycles(modules), cycles(modules)
    rooms: dict[str, set[str]] = {}
    for m, deps in GRAPH.items():
        rooms.setdefault(_room(m), set()).update(_room(d) for d in deps if _room(d) != _room(m))
    rooms.pop("__init__", None)
    for deps in rooms.values():
        deps.discard("__init__")
    assert not cycles(rooms), cycles(rooms)


def test_no_two_modules_of_one_name_in_one_role():
    """Same-named modules live only in different roles (a law and the study of it), never side by side."""
    seen: dict[tuple[str, str], Path] = {}
    for p in PKG.rglob("*.py"):
        key = (p.parent.name, p.stem)
        assert key not in seen
        seen[key] = p


PACKAGES = [
    "sts_jax",
    "sts_jax.plant",
    "sts_jax.controllers",
    "sts_jax.loop",
    "sts_jax.tuning",
    "sts_jax.report",
    "sts_jax.config",
    "sts_jax.bench",
    "sts_jax.studies",
    "sts_jax.reference",
    "sts_jax.export",
]


def test_every_public_name_imports_in_a_fresh_process():
    """One fresh interpreter imports every name each package lists in ``__all__`` (lazy exports resolve)."""
    code = (
        "import importlib, json; out = {}\n"
        f"for package in {PACKAGES!r}:\n"
        "    m = importlib.import_module(package)\n"
        "    out[package] = [n for n in m.__all__ if getattr(m, n, None) is None] or len(m.__all__)\n"
        "print(json.dumps(out))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    counts = json.loads(out.stdout.strip().splitlines()[-1])
    for package in PACKAGES:
        assert isinstance(counts[package], int) and counts[package] > 0, (package, counts[package])


def test_dir_lists_the_lazy_public_names():
    import sts_jax

    assert set(sts_jax.__all__) <= set(dir(sts_jax)) and "Evaluator" in dir(sts_jax)
