"""Imports run one way (issue 10): host -> hwsim -> microcode, and inside host/ by the declared layers.

Every module's imports are read with `ast`, function-local ones included, so a cycle cannot hide
behind a lazy import.  Inside host/ a module may import its own layer and the layers below it; the
module graph of host/ must have no cycle; hwsim never imports host; microcode imports neither.
"""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# Lowest first.  A layer is a tuple of module prefixes; a prefix covers its package's modules.
HOST_LAYERS = (
    ("host.errors", "host.threads", "host.budget", "host.compiling"),
    ("host.scene",),                    # scene records, parsing, every validator
    ("host.geometry",),                 # grids, readers, synthetic grids, fields, surface and primitive meshes
    ("host.faces",),                    # face tables, the id table, overset, seams, mesh checks, ray-face kernels
    ("host.reference",),                # the ray caster and the sorted reference
    ("host.render",),                   # camera, driver, compositors, stats records, outputs
    ("host.studies",),                  # sweep, report, ordering, stability, bench, uses report
    ("host.cli", "host.rtl_cmd", "host.api"),
)
# Packages that may not import the packages listed.
FORBIDDEN = {"hwsim": ("host",), "microcode": ("hwsim", "host")}


def module_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def collect(root: Path = ROOT, packages=("host", "hwsim", "microcode")) -> dict[str, list[tuple[int, str]]]:
    """{module: [(line, imported module), ...]} for every .py file of `packages` under `root`; an
    imported name that is a module of the tree counts as that module (`from host.render import output`)."""
    files = {module_name(p, root): p for pkg in packages for p in sorted((root / pkg).rglob("*.py"))}
    graph = {}
    for mod, path in files.items():
        is_pkg = path.name == "__init__.py"
        out = []
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            if isinstance(node, ast.Import):
                out += [(node.lineno, a.name) for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = mod.split(".") if is_pkg else mod.split(".")[:-1]
                    anchor = anchor[:len(anchor) - node.level + 1]
                    base = ".".join(anchor + ([base] if base else []))
                for a in node.names:
                    sub = f"{base}.{a.name}"
                    out.append((node.lineno, sub if sub in files else base))
        graph[mod] = out
    return graph


def _layer(mod: str, layers) -> int | None:
    for k, prefixes in enumerate(layers):
        if any(mod == p or mod.startswith(p + ".") for p in prefixes):
            return k
    return None


def _top(mod: str) -> str:
    return mod.split(".")[0]


def violations(graph: dict, layers=HOST_LAYERS, forbidden=FORBIDDEN) -> list[str]:
    """Every import against the order, and every cycle among host/ modules, one line each."""
    out = []
    for mod, imports in sorted(graph.items()):
        for line, target in imports:
            for banned in forbidden.get(_top(mod), ()):
                if _top(target) == banned:
                    out.append(f"{mod}:{line} imports {target}: {_top(mod)} never imports {banned}")
            if _top(mod) == "host" and _top(target) == "host" and mod != "host":
                a, b = _layer(mod, layers), _layer(target, layers)
                if a is None:
                    out.append(f"{mod}: not in any declared layer of host/")
                elif b is not None and b > a:
                    out.append(f"{mod}:{line} imports {target}, a higher layer ({layers[b][0]} above {layers[a][0]})")
    out += [f"import cycle among {', '.join(group)}" for group in _cycles(graph)]
    return sorted(set(out))


def _cycles(graph: dict) -> list[list[str]]:
    """The host/ modules that import each other in a cycle: each strongly connected group (Tarjan), sorted."""
    edges = {m: sorted({t for _, t in imps if t in graph and t != m and _top(t) == "host"})
             for m, imps in graph.items() if _top(m) == "host"}
    index, low, stack, on, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                found.append(sorted(group))
    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


def test_imports_follow_the_declared_layers():
    graph = collect()
    assert any(t == "hwsim.unit" for _, t in graph["host.render.driver"]), \
        "the collector should see the driver's imports"
    assert violations(graph) == []


def test_every_host_module_is_in_a_layer():
    graph = collect()
    missing = [m for m in graph if _top(m) == "host" and m != "host" and _layer(m, HOST_LAYERS) is None]
    assert missing == []


def test_the_checker_finds_upward_imports_function_local_ones_and_cycles(tmp_path):
    """A bad tree: a scene module importing the driver inside a function (and so a cycle), hwsim
    importing host, microcode importing hwsim."""
    files = {
        "host/__init__.py": "",
        "host/scene/__init__.py": "",
        "host/scene/scene.py": "def f():\n    from host.render import driver\n",
        "host/render/__init__.py": "",
        "host/render/driver.py": "from host.scene.scene import f\nfrom . import output\n",
        "host/render/output.py": "import numpy\n",
        "hwsim/__init__.py": "",
        "hwsim/unit.py": "import host.render.driver\n",
        "microcode/__init__.py": "",
        "microcode/a.py": "from hwsim import unit\n",
    }
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    graph = collect(tmp_path)
    assert (2, "host.render.output") in graph["host.render.driver"]      # a relative import, resolved
    found = violations(graph)
    assert "host.scene.scene:2 imports host.render.driver, a higher layer (host.render above host.scene)" in found
    assert "hwsim.unit:1 imports host.render.driver: hwsim never imports host" in found
    assert "microcode.a:1 imports hwsim.unit: microcode never imports hwsim" in found
    assert "import cycle among host.render.driver, host.scene.scene" in found
    clean = {m: [(n, t) for n, t in imps if m != "host.scene.scene"] for m, imps in graph.items()
             if _top(m) == "host"}
    assert violations(clean) == []
