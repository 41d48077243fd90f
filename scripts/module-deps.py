#!/usr/bin/env python3
"""Module dependency check for the workspace: no import cycles, no oversized source files.

Why a script and not `cargo modules dependencies --acyclic`: cargo-modules builds rust-analyzer
(several minutes of compilation on 2 cores) and is not on the machine; this reads the sources as
text in well under a second, with no dependencies beyond Python 3.

What counts as a dependency of module M on module T: any path in M's non-test code that names an
item of T, as `crate::t::…`, `super::…`, `self::…` or through a child module's name (`index::X`
in the module that declares `mod index;`), inside `use` trees or anywhere in the code. Test code
(`#[cfg(test)]` items, and files declared only under `#[cfg(test)]`) is left out.

The rule checked, at every level of the module tree: among the children of a module P, and P's
own body (the items written in P's file), the graph "uses" has no cycle. So a child may use its
parent's items only if the parent does not use that child, and siblings may not use each other
both ways (directly or round a longer loop).

Also checked: no non-test source file over MAX_LINES lines (test files, `tests.rs` files declared
under `#[cfg(test)]` and `#[cfg(test)] mod tests { … }` blocks excluded).

Usage: scripts/module-deps.py [--graph] [CRATE_DIR ...]   (default: every workspace crate)
Exit 1 on a cycle or an oversized file, naming them.
"""

import re
import sys
from pathlib import Path

MAX_LINES = 600
# The workspace: the current folder when it holds a Cargo.toml, else the one above this script.
ROOT = Path.cwd() if (Path.cwd() / "Cargo.toml").exists() else Path(__file__).resolve().parent.parent
CRATES = ["planner", "inference", "models", "agent"]
BODY = "(body)"


def strip_comments_and_strings(src: str) -> str:
    """Blank out comments, string and char literals, keeping line structure."""
    out = []
    i, n = 0, len(src)
    while i < n:
        c = src[i]
        if src.startswith("//", i):
            j = src.find("\n", i)
            j = n if j < 0 else j
            i = j
        elif src.startswith("/*", i):
            depth, j = 1, i + 2
            while j < n and depth:
                if src.startswith("/*", j):
                    depth, j = depth + 1, j + 2
                elif src.startswith("*/", j):
                    depth, j = depth - 1, j + 2
                else:
                    j += 1
            out.append("\n" * src.count("\n", i, j))
            i = j
        elif c == "r" and re.match(r'r#*"', src[i:i + 10]) and (i == 0 or not (src[i - 1].isalnum() or src[i - 1] == "_")):
            m = re.match(r'r(#*)"', src[i:])
            end = '"' + m.group(1)
            j = src.find(end, i + len(m.group(0)))
            j = n if j < 0 else j + len(end)
            out.append('""' + "\n" * src.count("\n", i, j))
            i = j
        elif c == '"':
            j = i + 1
            while j < n and src[j] != '"':
                j += 2 if src[j] == "\\" else 1
            out.append('""' + "\n" * src.count("\n", i, j))
            i = j + 1
        elif c == "'" and re.match(r"'(\\.[^']*|[^\\'])'", src[i:i + 12]):
            m = re.match(r"'(\\.[^']*|[^\\'])'", src[i:])
            out.append("' '")
            i += len(m.group(0))
        else:
            out.append(c)
            i += 1
    return "".join(out)


def block_end(src: str, open_brace: int) -> int:
    depth = 0
    for j in range(open_brace, len(src)):
        if src[j] == "{":
            depth += 1
        elif src[j] == "}":
            depth -= 1
            if depth == 0:
                return j + 1
    return len(src)


CFG_TEST = re.compile(r"#\[cfg\(test\)\]\s*(pub(\([^)]*\))?\s+)?mod\s+(\w+)\s*([;{])")


def remove_test_code(src: str):
    """Return (code without `#[cfg(test)] mod x {…}` blocks, names of `#[cfg(test)] mod x;` files)."""
    test_files, removed_lines = [], 0
    while True:
        m = CFG_TEST.search(src)
        if not m:
            return src, test_files, removed_lines
        end = m.end() if m.group(4) == ";" else block_end(src, m.end() - 1)
        if m.group(4) == ";":
            test_files.append(m.group(3))
        removed_lines += src.count("\n", m.start(), end)
        src = src[:m.start()] + "\n" * src.count("\n", m.start(), end) + src[end:]


class Module:
    def __init__(self, path, file, code, children, test_lines):
        self.path = path  # tuple of names, () for the crate root
        self.file = file
        self.code = code
        self.children = children
        self.code_lines = test_lines


def load_crate(root_file: Path):
    """All modules reachable from a crate root, keyed by path tuple."""
    modules = {}

    def load(path, file: Path, is_dir_owner: bool):
        raw = file.read_text()
        code, test_children, test_lines = remove_test_code(strip_comments_and_strings(raw))
        children = []
        for m in re.finditer(r"^\s*(pub(\([^)]*\))?\s+)?mod\s+(\w+)\s*;", code, re.M):
            children.append(m.group(3))
        nontest_lines = len(raw.splitlines()) - test_lines
        modules[path] = Module(path, file, code, children, nontest_lines)
        base = file.parent if is_dir_owner else file.parent / file.stem
        for name in children:
            for cand, owner in ((base / f"{name}.rs", False), (base / name / "mod.rs", True)):
                if cand.exists():
                    load(path + (name,), cand, owner)
                    break
        for name in test_children:
            # test-only files: counted as test code, not checked
            pass

    load((), root_file, True)
    return modules


USE_STMT = re.compile(r"\buse\s+([^;]+);")


def expand_use_tree(tree: str):
    """`a::{b, c::{d, e}}` -> ['a::b', 'a::c::d', 'a::c::e']."""
    tree = re.sub(r"\s+", "", tree)
    tree = re.sub(r"\bas\w+", "", tree.replace("as", " as ")) if " as " in tree else tree

    def expand(t):
        if "{" not in t:
            return [t]
        i = t.index("{")
        prefix = t[:i]
        inner = t[i + 1:block_end(t, i) - 1]
        rest = t[block_end(t, i):]
        parts, depth, cur = [], 0, ""
        for ch in inner:
            if ch == "," and depth == 0:
                parts.append(cur)
                cur = ""
                continue
            depth += ch == "{"
            depth -= ch == "}"
            cur += ch
        parts.append(cur)
        out = []
        for p in parts:
            if p:
                out += [prefix + e for e in expand(p + rest)]
        return out

    return expand(tree)


def references(mod: Module, modules):
    """Module paths that `mod`'s code names."""
    refs = set()
    code = mod.code
    paths = []
    for m in USE_STMT.finditer(code):
        paths += expand_use_tree(m.group(1))
    body = USE_STMT.sub("", code)
    paths += re.findall(r"(?<![\w:])((?:crate|super|self|\w+)(?:::\w+)+)", body)
    for p in paths:
        p = p.split(" as ")[0]
        segs = [s for s in p.split("::") if s]
        if not segs:
            continue
        if segs[0] == "crate":
            base, segs = (), segs[1:]
        elif segs[0] in ("super", "self"):
            base = mod.path
            while segs and segs[0] in ("super", "self"):
                if segs[0] == "super":
                    base = base[:-1]
                segs = segs[1:]
        elif segs[0] in mod.children:
            base = mod.path
        else:
            continue  # an external crate, a std path or a local enum/assoc path
        target = base
        for s in segs:
            if target + (s,) in modules:
                target = target + (s,)
            else:
                break
        if target != mod.path:
            refs.add(target)
    return refs


def level_edges(modules):
    """{parent: {(a, b)}}: at parent's level, a uses b (a, b child names or BODY)."""
    levels = {}
    for mod in modules.values():
        for t in references(mod, modules):
            k = 0
            while k < len(mod.path) and k < len(t) and mod.path[k] == t[k]:
                k += 1
            parent = mod.path[:k]
            a = mod.path[k] if k < len(mod.path) else BODY
            b = t[k] if k < len(t) else BODY
            if a != b:
                levels.setdefault(parent, set()).add((a, b))
    return levels


def cycles(edges):
    """The strongly connected components with more than one node (Tarjan), sorted."""
    graph = {}
    for a, b in edges:
        graph.setdefault(a, set()).add(b)
        graph.setdefault(b, set())
    index, low, on, stack, out = {}, {}, set(), [], []

    def visit(v):
        index[v] = low[v] = len(index)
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
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(out)


def find_cycle(edges):
    graph = {}
    for a, b in edges:
        graph.setdefault(a, []).append(b)
    state, stack = {}, []

    def dfs(v):
        state[v] = 1
        stack.append(v)
        for w in sorted(graph.get(v, [])):
            if state.get(w) == 1:
                return stack[stack.index(w):] + [w]
            if not state.get(w):
                c = dfs(w)
                if c:
                    return c
        state[v] = 2
        stack.pop()
        return None

    for v in sorted(graph):
        if not state.get(v):
            c = dfs(v)
            if c:
                return c
    return None


def crate_roots(crate: Path):
    src = crate / "src"
    roots = []
    if (src / "lib.rs").exists():
        roots.append(("lib", src / "lib.rs"))
    if (src / "main.rs").exists():
        roots.append(("bin", src / "main.rs"))
    for b in sorted((src / "bin").glob("*")) if (src / "bin").exists() else []:
        main = b / "main.rs" if b.is_dir() else b
        if main.exists():
            roots.append((f"bin {b.stem}", main))
    return roots


def name(path):
    return "crate" + "".join("::" + p for p in path)


def main(argv):
    show_graph = "--graph" in argv
    crates = [a for a in argv if not a.startswith("--")] or CRATES
    problems = 0
    for c in crates:
        for kind, root in crate_roots(ROOT / c):
            modules = load_crate(root)
            for mod in sorted(modules.values(), key=lambda m: m.path):
                if mod.code_lines > MAX_LINES:
                    problems += 1
                    print(f"{mod.file.relative_to(ROOT)}: {mod.code_lines} non-test lines (over {MAX_LINES})")
            for parent, edges in sorted(level_edges(modules).items()):
                if show_graph:
                    for a, b in sorted(edges):
                        print(f"{c} {kind}: {name(parent)}: {a} -> {b}")
                for comp in cycles(edges):
                    problems += 1
                    inner = sorted(f"{a} -> {b}" for a, b in edges if a in comp and b in comp)
                    print(f"{c} ({kind}): cycle among the modules of {name(parent)}: {', '.join(inner)}")
            print(f"{c} ({kind}): {len(modules)} modules read")
    if problems:
        print(f"module-deps: {problems} problem(s)")
        return 1
    print("module-deps: no import cycles, no non-test source file over", MAX_LINES, "lines")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
