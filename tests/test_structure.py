"""Structure of the package: the data flow has no loops, and only scenes and engine adapters know scene kinds."""
import ast
import re
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "wrapper"


def _modules():
    mods = {}
    for p in PKG.rglob("*.py"):
        parts = ["granseg", *p.relative_to(PKG).with_suffix("").parts]
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods[".".join(parts)] = p
    return mods


def _imports(mods):
    """module -> granseg modules it imports, at module level or inside functions (lazy imports count: they hold
    a cycle together just as well). `from . import x` of a submodule x is an import of x, not of the package."""
    graph = {m: set() for m in mods}
    for m, p in mods.items():
        pkg = m if p.name == "__init__.py" else m.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.ImportFrom):
                target = node.module or ""
                if node.level:
                    base = pkg.split(".")[:len(pkg.split(".")) - (node.level - 1)]
                    target = ".".join(base + ([node.module] if node.module else []))
                subs = [f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in mods]
                cands = subs + ([target] if len(subs) < len(node.names) else [])
            elif isinstance(node, ast.Import):
                cands = [a.name for a in node.names]
            else:
                continue
            graph[m].update(c for c in cands if c in mods and c != m)
    return graph


def _cycles(graph):
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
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
    return out


def test_no_import_cycle():
    graph = _imports(_modules())
    assert len(graph) > 50
    assert _cycles(graph) == []


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_scene_kinds_are_known_only_to_scenes_and_engine_adapters():
    """No `kind == "track"` style switch (or isinstance test on a scene class) outside wrapper/geometry and the
    engine adapters' own scene support."""
    pat = re.compile(r"""(kind|scene|scene_kind)\s*(==|!=|in)\s*\(?["'](window|track|box)["']"""
                     r"""|["'](window|track|box)["']\s*(==|!=)\s*\w*kind"""
                     r"""|isinstance\([^)]*(WindowScene|TrackScene|BoxScene)""")
    for line in ('if scene.kind == "window":', 'engine = "liggghts" if args.scene == "track" else "x"',
                 "isinstance(run.scene, TrackScene)", 'kind in ("window", "box")'):
        assert pat.search(line), line
    allowed = {PKG / "geometry", PKG / "engines"}
    found = [f"{p.relative_to(PKG)}:{i}: {line.strip()}"
             for p in PKG.rglob("*.py") if not any(a in p.parents for a in allowed)
             for i, line in enumerate(p.read_text().splitlines(), 1) if pat.search(line)]
    assert found == []
