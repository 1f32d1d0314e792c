#!/usr/bin/env python3
"""Import circles between modules (run by .ci/run; by hand: `python3 .ci/module_cycles.py`).

Crates: gonio-core (core/src), the gonio library (src/), its binary (src/main.rs, src/cli.rs),
gonio-sim (sim/src). In each, every module's code is read without its `#[cfg(test)]` items,
comments and string literals, and every path that names a module of the same crate is a
dependency: `crate::a::b…`, `super::…`, `self::…`, and a child module's name followed by `::`
(`use paper::paper`, `hemisphere::complete_subset(…)`). A path goes to the deepest module it
names, then is folded to the level compared: the top-level modules (`complete`, `config`…),
and every module under complete/ (`complete` for complete/mod.rs itself, `complete::grid`,
`complete::hemisphere`, `complete::hemisphere::slices`…). A group of more than one module
that all reach each other at a level is a circle, printed with one `file:line` per edge.
`--all` also compares every module with every other at full depth (a child that uses its
parent's items is then a circle too). Exit status 1 if a circle is found.
"""
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BIN = {"main.rs", "cli.rs"}  # the gonio binary's own crate, beside the library in src/
CRATES = {  # name: (source root, which files of it)
    "gonio-core": (ROOT / "core/src", lambda f: True),
    "gonio": (ROOT / "src", lambda f: f.name not in BIN or f.parent != ROOT / "src"),
    "gonio (bin)": (ROOT / "src", lambda f: f.name in BIN and f.parent == ROOT / "src"),
    "gonio-sim": (ROOT / "sim/src", lambda f: f.name != "main.rs"),
}
# Levels compared: (name, fold) where fold maps a module path (tuple) to its node, or None.
LEVELS = [
    ("top-level modules", lambda m: m[:1] or None),
    ("modules under complete/", lambda m: m if m[:1] == ("complete",) else None),
]


def module_of(root, f):
    parts = list(f.relative_to(root).with_suffix("").parts)
    if parts[-1] in ("mod", "lib", "main"):
        parts.pop()
    return tuple(parts)


def blank(text):
    """Comments and string/char literals replaced by spaces (newlines kept), in one pass."""
    out, i, n = [], 0, len(text)
    keep = lambda a, b: out.append(re.sub(r"[^\n]", " ", text[a:b]))
    word = lambda k: k >= 0 and (text[k].isalnum() or text[k] == "_")
    while i < n:
        c, two = text[i], text[i : i + 2]
        if two == "//":
            j = text.find("\n", i)
            j = n if j == -1 else j
        elif two == "/*":
            depth, j = 0, i
            while j < n:
                if text.startswith("/*", j):
                    depth, j = depth + 1, j + 2
                elif text.startswith("*/", j):
                    depth, j = depth - 1, j + 2
                    if depth == 0:
                        break
                else:
                    j += 1
        elif m := re.match(r'b?r(#*)"', text[i:]) if c in "br" and not word(i - 1) else None:
            j = text.find('"' + m.group(1), i + m.end())
            j = n if j == -1 else j + 1 + len(m.group(1))
        elif c == '"':
            j = i + 1
            while j < n and text[j] != '"':
                j += 2 if text[j] == "\\" else 1
            j += 1
        elif m := re.match(r"'(?:\\.[^']*|[^'\\])'", text[i:]) if c == "'" else None:
            j = i + m.end()  # a char literal; a lifetime has no closing quote
        else:
            out.append(c)
            i += 1
            continue
        keep(i, j)
        i = j
    return "".join(out)


def strip(text):
    """Code without comments, string/char literals and `#[cfg(test)]` items."""
    text = blank(text)
    out, i = [], 0
    for m in re.finditer(r"#\[cfg\(test\)\]", text):
        if m.start() < i:
            continue
        out.append(text[i : m.start()])
        j = text.find("{", m.end())
        semi = text.find(";", m.end())
        if semi != -1 and (j == -1 or semi < j):  # `#[cfg(test)] mod x;` or a `use`
            i = semi + 1
            continue
        depth = 0
        for k in range(j, len(text)):
            depth += {"{": 1, "}": -1}.get(text[k], 0)
            if depth == 0:
                break
        out.append("\n" * text.count("\n", m.start(), k + 1))  # keep line numbers
        i = k + 1
    return "".join(out) + text[i:]


def paths(code):
    """(line, [segments]) of every `a::b::c` path, `use` groups expanded."""

    def expand(prefix, body):
        depth, start, items = 0, 0, []
        for k, c in enumerate(body + ","):
            if c == "{":
                depth += 1
            elif c == "}":
                depth -= 1
            elif c == "," and depth == 0:
                items.append(body[start:k].strip())
                start = k + 1
        for it in filter(None, items):
            m = re.match(r"^([\w:]*?)(?:::)?\{(.*)\}$", it, re.S)
            if m:
                yield from expand(prefix + [s for s in m.group(1).split("::") if s], m.group(2))
            else:
                yield prefix + [s for s in it.split(" as ")[0].strip().split("::") if s]

    for m in re.finditer(r"\buse\s+([^;]+);", code):
        line = code.count("\n", 0, m.start()) + 1
        for p in expand([], m.group(1)):
            yield line, p
    code = re.sub(r"\buse\s+[^;]+;", lambda m: "\n" * m.group(0).count("\n"), code)
    for m in re.finditer(r"\b(?:\w+::)+\w+", code):
        yield code.count("\n", 0, m.start()) + 1, m.group(0).split("::")


def edges(root, which):
    files = sorted(f for f in root.rglob("*.rs") if which(f))
    modules = {module_of(root, f) for f in files}
    out = []  # (from module, to module, file, line)
    for f in files:
        here = module_of(root, f)
        code = strip(f.read_text())
        children = set(re.findall(r"^\s*(?:pub(?:\([\w:\s]+\))?\s+)?mod\s+(\w+)\s*;", code, re.M))
        for line, p in paths(code):
            if p[0] == "crate":
                base, rest = (), p[1:]
            elif p[0] in ("super", "self"):
                base, rest = here, p
                while rest and rest[0] in ("super", "self"):
                    base = base[:-1] if rest[0] == "super" else base
                    rest = rest[1:]
            elif p[0] in children:
                base, rest = here, p
            else:
                continue
            target = base
            for s in rest:
                if target + (s,) in modules:
                    target += (s,)
                else:
                    break
            if target != here:
                out.append((here, target, f.relative_to(ROOT), line))
    return out


def cycles(graph):
    """Groups of more than one module that all reach each other (Warshall's closure)."""
    nodes = set(graph) | {w for ws in graph.values() for w in ws}
    reach = {v: set(graph.get(v, ())) for v in nodes}
    for k in nodes:
        for v in nodes:
            if k in reach[v]:
                reach[v] |= reach[k]
    return {frozenset({v} | {w for w in reach[v] if v in reach[w]}) for v in nodes if v in reach[v]}


def main():
    levels = LEVELS + ([("every module", lambda m: m)] if "--all" in sys.argv else [])
    found = False
    for crate, (root, which) in CRATES.items():
        es = edges(root, which)
        for name, fold in levels:
            graph, where = {}, {}
            for a, b, f, line in es:
                fa, fb = fold(a), fold(b)
                if fa is None or fb is None or fa == fb:
                    continue
                graph.setdefault(fa, set()).add(fb)
                where.setdefault((fa, fb), f"{f}:{line}")
            if not graph and name != levels[0][0]:
                continue
            groups = cycles(graph)
            n_edges = sum(len(v) for v in graph.values())
            print(f"{crate}, {name}: {len(graph)} modules with imports, {n_edges} edges, "
                  f"{len(groups)} circle(s)")
            for g in groups:
                found = True
                show = lambda m: "::".join(m) or "crate"
                print("  circle:", ", ".join(sorted(show(m) for m in g)))
                for (a, b), at in sorted(where.items()):
                    if a in g and b in g:
                        print(f"    {show(a)} -> {show(b)}  ({at})")
    sys.exit(1 if found else 0)


if __name__ == "__main__":
    main()
