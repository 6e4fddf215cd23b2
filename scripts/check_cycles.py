#!/usr/bin/env python3
"""Import cycles between the files of src/, and back-edges from the live loop to offline tools.

Builds the file-level graph from `use crate::...`, `super::...` and inline `crate::x::y` paths
(re-exports through a `mod.rs` are followed to the file that defines the item; `#[cfg(test)]`
modules are left out), prints a cycle for every strongly connected component of files and of
top-level modules, and every import from a live-loop module into `eval`, `sim` or `demo`. Exit status 1 if it found either.

Usage: python3 scripts/check_cycles.py [SRC_DIR]
"""

import re
import sys
from pathlib import Path

LIVE = ("pipeline", "capture", "link", "infer", "vision", "geometry")
OFFLINE = ("eval", "sim", "demo")

USE_RE = re.compile(r"\b(pub(?:\([^)]*\))?\s+)?use\s+([^;]+);")
PATH_RE = re.compile(r"\b(crate|super)((?:::\s*\w+)+)")
CHILD_MOD_RE = re.compile(r"^\s*(?:pub(?:\([^)]*\))?\s+)?mod\s+(\w+)\s*;", re.M)


def strip(text):
    """Source without comments, string literals and `#[cfg(test)]` modules."""
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    text = re.sub(r"//[^\n]*", "", text)
    text = re.sub(r'"(?:\\.|[^"\\])*"', '""', text)
    out, i = [], 0
    for m in re.finditer(r"#\[cfg\(test\)\]\s*mod\s+\w+\s*\{", text):
        if m.start() < i:
            continue
        out.append(text[i : m.start()])
        depth, j = 1, m.end()
        while j < len(text) and depth:
            depth += {"{": 1, "}": -1}.get(text[j], 0)
            j += 1
        i = j
    out.append(text[i:])
    return "".join(out)


def expand(tree):
    """`a::{b, c::{d, e}}` -> [[a, b], [a, c, d], [a, c, e]] (aliases and globs dropped)."""
    tree = re.sub(r"\s+", "", re.sub(r"\s+as\s+\w+", "", tree))
    results = []

    def walk(prefix, s):
        depth, start, parts = 0, 0, []
        for k, ch in enumerate(s):
            if ch == "{":
                depth += 1
            elif ch == "}":
                depth -= 1
            elif ch == "," and depth == 0:
                parts.append(s[start:k])
                start = k + 1
        parts.append(s[start:])
        for part in filter(None, parts):
            brace = part.find("{")
            if brace >= 0:
                head = [x for x in part[:brace].split("::") if x]
                walk(prefix + head, part[brace + 1 : part.rfind("}")])
            else:
                segs = [x for x in part.split("::") if x and x not in ("*", "self")]
                results.append(prefix + segs)

    walk([], tree)
    return results


class Crate:
    def __init__(self, src):
        self.src = src
        self.files = {}  # module path tuple -> Path
        for f in sorted(src.rglob("*.rs")):
            rel = f.relative_to(src).with_suffix("")
            parts = tuple(rel.parts)
            if parts[-1] == "mod":
                parts = parts[:-1]
            if parts in (("lib",), ("main",)):
                parts = ()
                if f.name == "main.rs":
                    continue
            self.files[parts] = f
        self.text = {m: strip(f.read_text()) for m, f in self.files.items()}
        self.reexports = {m: self._reexports(m) for m in self.files}

    def _reexports(self, module):
        """name -> absolute path of what `pub use` in this module points at."""
        names = {}
        for m in USE_RE.finditer(self.text[module]):
            if not m.group(1):
                continue
            for segs in expand(m.group(2)):
                full = self.absolute(module, segs)
                if full:
                    names[segs[-1]] = full
        return names

    def absolute(self, module, segs):
        if not segs:
            return None
        if segs[0] == "crate":
            return list(segs[1:])
        if segs[0] == "super":
            base = list(module)
            while segs and segs[0] == "super":
                base, segs = base[:-1], segs[1:]
            return base + list(segs)
        if segs[0] == "self":
            return list(module) + list(segs[1:])
        if tuple(module) + (segs[0],) in self.files:
            return list(module) + list(segs)
        return None

    def resolve(self, path, seen=0):
        """The file module that defines the item an absolute path names."""
        k = len(path)
        while k > 0 and tuple(path[:k]) not in self.files:
            k -= 1
        module = tuple(path[:k])
        if k < len(path) and seen < 8:
            target = self.reexports.get(module, {}).get(path[k])
            if target and target != path[: k + 1]:
                return self.resolve(target + path[k + 1 :], seen + 1)
        return module

    def edges(self, module):
        text = self.text[module]
        paths = []
        for m in USE_RE.finditer(text):
            if m.group(1):
                continue  # a re-export passes through; the user's edge goes to the definer
            paths += [self.absolute(module, s) for s in expand(m.group(2))]
        body = USE_RE.sub("", text)
        for m in PATH_RE.finditer(body):
            segs = [m.group(1)] + [s.strip() for s in m.group(2).split("::") if s.strip()]
            paths.append(self.absolute(module, segs))
        out = set()
        for p in filter(None, paths):
            target = self.resolve(p)
            if target != module and target in self.files and target != ():
                out.add(target)
        return out


def cycles(graph):
    """Strongly connected components with more than one node (Tarjan), each as one cycle."""
    index, low, stack, on, comps, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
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

    sys.setrecursionlimit(10000)
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return [shortest_cycle(graph, set(c)) for c in comps]


def shortest_cycle(graph, comp):
    """One shortest cycle through the first file of a component (breadth-first)."""
    start = min(comp)
    prev, frontier = {start: None}, [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(graph[v] & comp):
                if w == start:
                    path = [v]
                    while prev[path[-1]] is not None:
                        path.append(prev[path[-1]])
                    return list(reversed(path)) + [start]
                if w not in prev:
                    prev[w] = v
                    nxt.append(w)
        frontier = nxt
    return sorted(comp)


def main():
    src = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent.parent / "src"
    crate = Crate(src)
    graph = {m: crate.edges(m) for m in crate.files if m != ()}
    name = lambda m: str(crate.files[m].relative_to(src))

    found = cycles(graph)
    for cycle in found:
        print("cycle: " + " -> ".join(name(m) for m in cycle))
    top = {}
    for m, targets in graph.items():
        top.setdefault(m[0], set()).update(t[0] for t in targets if t[0] != m[0])
    for t in {t for ts in top.values() for t in ts}:
        top.setdefault(t, set())
    module_cycles = cycles(top)
    for cycle in module_cycles:
        print("module cycle: " + " -> ".join(cycle))
    back = sorted(
        (name(m), name(t))
        for m, targets in graph.items()
        if m[0] in LIVE
        for t in targets
        if t[0] in OFFLINE
    )
    for user, target in back:
        print(f"back-edge: {user} -> {target}")
    print(f"{len(graph)} files, {sum(map(len, graph.values()))} imports, "
          f"{len(found)} file cycles, {len(module_cycles)} module cycles, {len(back)} back-edges")
    return 1 if found or module_cycles or back else 0


if __name__ == "__main__":
    sys.exit(main())
