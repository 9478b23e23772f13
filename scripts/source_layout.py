#!/usr/bin/env python3
"""The source layout's two bars (docs/design.md): no Rust source file outside tests over 600
lines, and no import circle between source files except the ones allowed below. Prints each
violation and exits 1 if there is any; `cargo test` runs it (tests/repository.rs).

An import is a `crate::…` or `super::…` path (grouped `{a, b}` imports expanded) or a path into a
child module the file declares, followed through `pub use` re-exports to the file that defines
the item (a re-export is an alias, not an import); comments and `#[cfg(test)] mod tests { … }` are
left out.
"""

import os
import re
import sys

CRATES = ["names", "stats", "dynamics", "envs", "mpc", "adapt", "imitate", "rl", "memory", "fewshot", "runlib", "python", "."]
MAX_LINES = 600
# The autodiff tape's values and operations are one concept split in two files; imitate's eval
# runs the trained policy while training evaluates on the way.
ALLOWED = {("dynamics", ("ops", "var")), ("imitate", ("eval", "train"))}


def module_path(src, path):
    parts = os.path.relpath(path, src)[:-3].split(os.sep)
    return tuple(parts[:-1] if parts[-1] in ("mod", "lib", "main") else parts)


def source_files(src):
    for folder, _, names in os.walk(src):
        for name in names:
            if name.endswith(".rs") and name != "tests.rs":
                yield os.path.join(folder, name)


def code(path):
    text = "\n".join(l for l in open(path, encoding="utf-8").read().split("\n") if not l.strip().startswith("//"))
    text = re.split(r"#\[cfg\(test\)\]\s*mod tests\s*\{", text)[0]
    # `use super::{a, b::c}`: each item a path of its own.
    return re.sub(
        r"\b(crate|super)((?:::[a-z_][a-z0-9_]*)*)::\{([^}]*)\}",
        lambda g: " ".join(f"{g[1]}{g[2]}::{i.strip()}" for i in g[3].split(",") if i.strip()),
        text,
    )


def reexports(module, text):
    """What `pub use` makes `module` a name for: item → the path it stands for (an alias is not
    an import of the file that declares it)."""
    names = {}
    for target in re.findall(r"^\s*pub(?:\([a-z]+\))? use ([^;]+);", text, flags=re.M):
        for path in re.findall(r"[A-Za-z_][A-Za-z0-9_:]*", target):
            parts = path.split("::")
            if parts[0] in ("crate", "super", "self"):
                base = {"crate": [], "super": list(module[:-1]), "self": list(module)}[parts[0]]
                parts = base + parts[1:]
            elif parts[0] in ("std", "core", "alloc") or not parts[0].islower():
                continue
            else:
                parts = list(module) + parts
            names[parts[-1]] = parts
    return names


def resolve(files, aliases, path):
    """The file `path` (a module path and maybe an item) is in, following re-exports."""
    for _ in range(8):
        target = next(tuple(path[:k]) for k in range(len(path), -1, -1) if tuple(path[:k]) in files or k == 0)
        rest = path[len(target):]
        alias = aliases.get(target, {}).get(rest[0]) if rest else None
        if alias is None or alias == path:
            return target
        path = alias + rest[1:]
    return target


def imports(files, aliases, module, text):
    text = re.sub(r"^\s*pub(?:\([a-z]+\))? use [^;]+;", "", text, flags=re.M)
    deps = set()
    for root, rest in re.findall(r"\b(crate|super)((?:::[A-Za-z_][A-Za-z0-9_]*)+)", text):
        path = (list(module[:-1]) if root == "super" else []) + rest.strip(":").split("::")
        target = resolve(files, aliases, path)
        if target != module and target in files:
            deps.add(target)
    for child in re.findall(r"^\s*(?:pub(?:\([a-z]+\))? )?mod ([a-z_0-9]+);", text, flags=re.M):
        for rest in re.findall(r"(?<![A-Za-z_:])" + child + r"((?:::[A-Za-z_][A-Za-z0-9_]*)+)", text):
            target = resolve(files, aliases, list(module) + [child] + rest.strip(":").split("::"))
            if target != module and target in files:
                deps.add(target)
    return deps


def circles(edges):
    """Strongly connected components of more than one file (Tarjan)."""
    index, low, stack, on, found, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append("::".join(w) or "lib")
                if w == v:
                    break
            if len(component) > 1:
                found.append(tuple(sorted(component)))

    for v in list(edges):
        if v not in index:
            visit(v)
    return found


def main(root):
    problems = []
    for crate in CRATES:
        src = os.path.join(root, crate, "src")
        files = {module_path(src, p): p for p in source_files(src)}
        texts = {module: code(path) for module, path in files.items()}
        aliases = {module: reexports(module, text) for module, text in texts.items()}
        edges = {}
        for module, path in files.items():
            lines = open(path, encoding="utf-8").read().count("\n")
            if lines > MAX_LINES:
                problems.append(f"{os.path.relpath(path, root)}: {lines} lines (at most {MAX_LINES})")
            edges[module] = imports(files, aliases, module, texts[module])
        for component in circles(edges):
            if (crate, component) not in ALLOWED:
                problems.append(f"{crate}: an import circle between {', '.join(component)}")
    for p in problems:
        print(p)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "..")))
