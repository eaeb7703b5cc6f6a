#!/usr/bin/env python3
"""Fail on an import cycle among the Rust core's modules.

Reads every module file the crate root (`src/lib.rs`) declares, with its comments, strings and
`#[cfg(test)]` items left out (a unit test may use whatever it tests with; a doc link is no
import), and takes as one module's dependency on another each path it names into the crate:
the paths of its `use` declarations (re-exports included), and the paths written inline that
start with `crate::`, `super::`, `self::` or the name of one of its own child modules. A path
belongs to the module of its longest prefix that is a module, and so to that module's file
(an inline `mod name { ... }` is part of its file; a `mod name;` declaration alone is no
dependency). Two graphs are checked: one node per file, and one per top-level module (each
folder of `src/` taken whole, each file at the top, and the crate root). A cycle in either is
reported with the lines that close it, and the exit status is 1.

    python3 .ci/module_cycles.py            # the check
    python3 .ci/module_cycles.py --graph    # and every dependency, file by file
"""

from __future__ import annotations

import argparse
import re
import sys
from collections import defaultdict
from pathlib import Path

IDENT = r"[A-Za-z_][A-Za-z0-9_]*"
CFG_TEST = re.compile(r"#\s*\[\s*cfg\s*\(\s*test\s*\)\s*\]")
MOD_DECL = re.compile(
    rf"(?<![\w:])(?:pub(?:\s*\([^)]*\))?\s+)?mod\s+({IDENT})\s*([;{{])"
)
USE = re.compile(r"(?<![\w:])use\s+")
INLINE = re.compile(rf"(?<![\w:])(crate|super|self)((?:\s*::\s*{IDENT})+)")


def strip(text: str) -> str:
    """`text` with comments, string and character literals blanked (newlines kept)."""
    out = list(text)
    i, n = 0, len(text)

    def blank(start: int, end: int) -> None:
        for k in range(start, min(end, n)):
            if out[k] != "\n":
                out[k] = " "

    while i < n:
        c = text[i]
        if text.startswith("//", i):
            end = text.find("\n", i)
            end = n if end < 0 else end
            blank(i, end)
            i = end
        elif text.startswith("/*", i):
            depth, j = 1, i + 2
            while j < n and depth:
                if text.startswith("/*", j):
                    depth, j = depth + 1, j + 2
                elif text.startswith("*/", j):
                    depth, j = depth - 1, j + 2
                else:
                    j += 1
            blank(i, j)
            i = j
        elif (raw := re.match(r'b?r(#*)"', text[i:])) and not re.match(r"\w", text[i - 1 : i]):
            close = '"' + raw.group(1)
            end = text.find(close, i + raw.end())
            end = n if end < 0 else end + len(close)
            blank(i, end)
            i = end
        elif c == '"':
            j = i + 1
            while j < n and text[j] != '"':
                j += 2 if text[j] == "\\" else 1
            blank(i, j + 1)
            i = j + 1
        elif c == "'":
            char = re.match(r"'(\\[^']*|[^\\'])'", text[i:])
            if char:
                blank(i, i + char.end())
                i += char.end()
            else:  # a lifetime
                i += 1
        else:
            i += 1
    return "".join(out)


def matching(code: str, start: int) -> int:
    """The index just past the bracket that closes the one at `start`."""
    pairs = {"{": "}", "(": ")", "[": "]"}
    stack = []
    for k in range(start, len(code)):
        if code[k] in pairs:
            stack.append(pairs[code[k]])
        elif stack and code[k] == stack[-1]:
            stack.pop()
            if not stack:
                return k + 1
    return len(code)


def item_end(code: str, start: int) -> int:
    """The end of the item that starts at `start`: its `;`, or its block's closing brace."""
    k = start
    while k < len(code):
        if code[k] in "([":
            k = matching(code, k)
        elif code[k] == ";":
            return k + 1
        elif code[k] == "{":
            return matching(code, k)
        else:
            k += 1
    return len(code)


def without_tests(code: str) -> tuple[str, set[str]]:
    """`code` with its `#[cfg(test)]` items blanked, and the test-only module files it
    declares (`#[cfg(test)] mod name;`)."""
    out = list(code)
    test_modules = set()
    for found in reversed(list(CFG_TEST.finditer(code))):
        start = found.start()
        k = found.end()
        # Further attributes on the same item.
        while True:
            rest = re.match(r"\s*#\s*\[", code[k:])
            if not rest:
                break
            k = matching(code, k + rest.end() - 1)
        end = item_end(code, k)
        declared = re.match(rf"\s*(?:pub(?:\s*\([^)]*\))?\s+)?mod\s+({IDENT})\s*;", code[k:end])
        if declared:
            test_modules.add(declared.group(1))
        for j in range(start, end):
            if out[j] != "\n":
                out[j] = " "
    return "".join(out), test_modules


def use_paths(tree: str) -> list[list[str]]:
    """The paths of one use tree (`a::{b, c::{self, d}}` -> a::b, a::c, a::c::d)."""
    tokens = re.findall(rf"{IDENT}|::|[{{}},*]", tree)
    position = 0

    def parse(prefix: list[str]) -> list[list[str]]:
        nonlocal position
        paths, path = [], list(prefix)
        while position < len(tokens):
            token = tokens[position]
            position += 1
            if token == "{":
                paths += parse(path)
                path = None
            elif token == "}":
                break
            elif token == ",":
                if path is not None and path != prefix:
                    paths.append(path)
                path = list(prefix)
            elif token == "::":
                continue
            elif token == "*":
                paths.append(path)
                path = None
            elif token == "as":
                position += 1  # the alias
            elif token == "self" and path == prefix and prefix:
                paths.append(list(prefix))
                path = None
            elif path is not None:
                path.append(token)
        if path is not None and path != prefix:
            paths.append(path)
        return paths

    return parse([])


class Crate:
    def __init__(self, src: Path):
        self.src = src
        self.modules: dict[tuple[str, ...], Path] = {}  # module path -> its file
        self.code: dict[Path, str] = {}
        self.children: dict[tuple[str, ...], set[str]] = defaultdict(set)
        self.spans: dict[Path, list[tuple[int, int, tuple[str, ...]]]] = {}
        self.load(src / "lib.rs", ())

    def load(self, file: Path, module: tuple[str, ...]) -> None:
        code, test_modules = without_tests(strip(file.read_text()))
        self.code[file] = code
        self.modules[module] = file
        spans = [(0, len(code), module)]
        # Inline modules first, so that each declaration knows the module it is in.
        for found in MOD_DECL.finditer(code):
            if found.group(2) == "{":
                start = found.end() - 1
                spans.append((start, matching(code, start), ()))
        spans = self.nest(spans, code, module)
        self.spans[file] = spans
        directory = file.parent if file.name in ("lib.rs", "mod.rs") else file.with_suffix("")
        for found in MOD_DECL.finditer(code):
            name = found.group(1)
            parent = self.module_at(file, found.start())
            self.children[parent].add(name)
            if found.group(2) == "{":
                self.modules[parent + (name,)] = file
                continue
            if name in test_modules or parent != module:
                continue
            for candidate in (directory / f"{name}.rs", directory / name / "mod.rs"):
                if candidate.exists():
                    self.load(candidate, module + (name,))
                    break
            else:
                sys.exit(f"{file}: module {name} declared, but no file for it")

    def nest(self, spans, code, module):
        """Each inline module's span with its full module path."""
        named = [spans[0]]
        for start, end, _ in sorted(spans[1:]):
            name = re.search(rf"mod\s+({IDENT})\s*$", code[:start]).group(1)
            parent = module
            for outer_start, outer_end, outer in named:
                if outer_start < start < outer_end:
                    parent = outer if len(outer) >= len(parent) else parent
            named.append((start, end, parent + (name,)))
        return named

    def module_at(self, file: Path, offset: int) -> tuple[str, ...]:
        inside = [m for start, end, m in self.spans[file] if start <= offset < end]
        return max(inside, key=len)

    def resolve(self, module: tuple[str, ...], path: list[str]) -> Path | None:
        """The file of the module a path from `module` lands in, or None outside the crate."""
        head, rest = path[0], path[1:]
        if head == "crate":
            base = ()
        elif head == "self":
            base = module
        elif head == "super":
            base = module[:-1]
            while rest and rest[0] == "super":
                base, rest = base[:-1], rest[1:]
        elif head in self.children[module]:
            base, rest = module, path
        else:
            return None  # another crate, or a name in scope
        full = base + tuple(rest)
        for length in range(len(full), -1, -1):
            if full[:length] in self.modules:
                return self.modules[full[:length]]
        return None

    def dependencies(self):
        """(file, line, path text, file depended on) for every reference between files."""
        for file, code in self.code.items():
            line_of = lambda offset: code.count("\n", 0, offset) + 1  # noqa: E731
            uses = []
            for found in USE.finditer(code):
                end = item_end(code, found.end())
                uses.append((found.start(), end))
                module = self.module_at(file, found.start())
                for path in use_paths(code[found.end() : end]):
                    target = path and self.resolve(module, path)
                    if target and target != file:
                        yield file, line_of(found.start()), "::".join(path), target
            inline = [INLINE]
            module_names = {name for names in self.children.values() for name in names}
            if module_names:
                names = "|".join(sorted(module_names))
                inline.append(re.compile(rf"(?<![\w:])({names})((?:\s*::\s*{IDENT})+)"))
            for pattern in inline:
                for found in pattern.finditer(code):
                    if any(start <= found.start() < end for start, end in uses):
                        continue
                    path = [found.group(1)] + re.findall(IDENT, found.group(2))
                    target = self.resolve(self.module_at(file, found.start()), path)
                    if target and target != file:
                        yield file, line_of(found.start()), "::".join(path), target

    def top(self, file: Path) -> str:
        """The top-level module a file belongs to (`crate` for the root)."""
        module = next(m for m, f in self.modules.items() if f == file)
        return module[0] if module else "crate"


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node (Tarjan)."""
    index, low, on_stack, stack, found = {}, {}, set(), [], []
    counter = [0]

    def visit(node: str) -> None:
        index[node] = low[node] = counter[0]
        counter[0] += 1
        stack.append(node)
        on_stack.add(node)
        for target in sorted(edges.get(node, ())):
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(edges):
        if node not in index:
            visit(node)
    return found


def layers(edges: dict[str, set[str]], nodes: set[str]) -> list[list[str]]:
    """The nodes by floor: each above everything it depends on (an acyclic graph)."""
    floor: dict[str, int] = {}

    def height(node: str) -> int:
        if node not in floor:
            floor[node] = 0
            floor[node] = 1 + max((height(t) for t in edges.get(node, ())), default=-1)
        return floor[node]

    by_floor: dict[int, list[str]] = defaultdict(list)
    for node in nodes:
        by_floor[height(node)].append(node)
    return [sorted(by_floor[f]) for f in sorted(by_floor)]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--src", default=Path(__file__).resolve().parent.parent / "src", type=Path)
    parser.add_argument("--graph", action="store_true", help="print every dependency")
    arguments = parser.parse_args()
    crate = Crate(arguments.src)
    root = arguments.src.parent

    def name(file: Path) -> str:
        return str(file.relative_to(root))

    files: dict[str, set[str]] = defaultdict(set)
    folders: dict[str, set[str]] = defaultdict(set)
    evidence: dict[tuple[str, str], list[str]] = defaultdict(list)
    for file, line, path, target in crate.dependencies():
        a, b = name(file), name(target)
        files[a].add(b)
        evidence[(a, b)].append(f"{a}:{line}: {path}")
        top_a, top_b = crate.top(file), crate.top(target)
        if top_a != top_b:
            folders[top_a].add(top_b)
            evidence[(top_a, top_b)].append(f"{a}:{line}: {path}")
    nodes = {name(f) for f in crate.code}
    tops = {crate.top(f) for f in crate.code}
    if arguments.graph:
        for a in sorted(files):
            print(f"{a} -> {', '.join(sorted(files[a]))}")
    failed = False
    for level, graph, count in (("file", files, len(nodes)), ("top-level module", folders, len(tops))):
        found = cycles(graph)
        edges = sum(len(targets) for targets in graph.values())
        if not found:
            print(f"{count} {level}s, {edges} dependencies between them: no cycle")
            continue
        failed = True
        print(f"{count} {level}s, {edges} dependencies: {len(found)} cycle(s)")
        for component in found:
            print(f"  cycle: {', '.join(component)}")
            for a in component:
                for b in sorted(graph.get(a, ())):
                    if b in component:
                        for where in evidence[(a, b)]:
                            print(f"    {where}  ({a} -> {b})")
    if not failed:
        print("top-level modules, bottom first (each uses only those on lower floors):")
        for floor in layers(folders, tops):
            print(f"  {', '.join(floor)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
