"""The package's import graph (every import, at module level or inside a function): no
cycle, and no module imports one of a higher layer (data flows one way, DESIGN.md §3:
config -> state -> step stages -> simulator -> sweeps, tuning, reports)."""
from __future__ import annotations

import ast
import pathlib

import mjxswarm

ROOT = pathlib.Path(mjxswarm.__file__).parent

# Layers, lowest first: a module may import its own layer's or lower ones only. Modules
# not listed are applications (CLIs, tables, plots, reports): any layer below them.
LAYERS = [
    {"config", "execution", "state", "geometry", "bitmask", "_gl", "_progress",
     "compile_cache", "original", "tables"},
    # spec reads the [config] and [base] tables of sweep and tuning files (presets, Config)
    {"numerics", "prng", "presets", "budget", "spec", "files", "physics.kinematics"},
    {"camera", "ir", "camera_kernel", "comms", "policy", "events", "metrics", "physics", "neighbours",
     "physics.planar", "physics.mjx"},
    {"sensing", "controller"},
    {"sim"},
]


def _modules() -> dict[str, pathlib.Path]:
    out = {}
    for p in ROOT.rglob("*.py"):
        parts = p.relative_to(ROOT).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = p
    return out


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    graph = {}
    for name, path in mods.items():
        is_pkg = path.name == "__init__.py"
        edges = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level:
                pkg = name.split(".") if name else []
                pkg = pkg if is_pkg else pkg[:-1]
                pkg = pkg[:len(pkg) - node.level + 1] if node.level > 1 else pkg
                base = ".".join(pkg + ([node.module] if node.module else []))
            elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("mjxswarm"):
                base = node.module[len("mjxswarm."):] if node.module != "mjxswarm" else ""
            elif isinstance(node, ast.Import):
                for a in node.names:
                    if a.name.startswith("mjxswarm"):
                        edges.add(a.name[len("mjxswarm."):] if a.name != "mjxswarm" else "")
                continue
            else:
                continue
            for a in node.names:
                sub = f"{base}.{a.name}" if base else a.name
                edges.add(sub if sub in mods else base)
        edges.discard(name)
        graph[name] = {e for e in edges if e in mods}
    return graph


def _cycle(graph):
    state, stack = {}, []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for m in sorted(graph[n]):
            if state.get(m) == 1:
                return stack[stack.index(m):] + [m]
            if m not in state and (c := visit(m)):
                return c
        state[n] = 2
        stack.pop()
        return None

    for n in sorted(graph):
        if n not in state and (c := visit(n)):
            return c
    return None


def test_the_graph_is_read():
    g = _graph()
    assert {"sim", "sensing", "camera"} <= g["sim"] | {"sim"} | g["sensing"]
    assert "controller" in g["sim"] and "camera" in g["sensing"]


def test_no_import_cycle():
    cycle = _cycle(_graph())
    assert cycle is None, "import cycle: " + " -> ".join(c or "mjxswarm" for c in cycle)


def test_no_upward_import():
    layer = {m: i for i, ms in enumerate(LAYERS) for m in ms}
    g = _graph()
    assert set(layer) <= set(g), set(layer) - set(g)
    bad = [f"{a} (layer {layer[a]}) imports {b} (layer {layer.get(b, 'application')})"
           for a in layer for b in g[a]
           if b in g and layer.get(b, len(LAYERS)) > layer[a]]
    assert not bad, "\n".join(bad)
