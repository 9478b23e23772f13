#!/usr/bin/env python3
"""Every relative link and image in the repository's Markdown resolves: the file (or folder)
exists, and an `#anchor` names a heading of the page it points to (GitHub's anchors). Prints each
broken link as `FILE:LINE: TARGET: why` and exits 1 if there is any; `cargo test` runs it
(tests/repository.rs). Links to the web are not fetched.
"""

import os
import re
import subprocess
import sys

LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


def markdown_files(root):
    try:
        out = subprocess.run(["git", "ls-files", "*.md"], cwd=root, capture_output=True, text=True, check=True)
        files = out.stdout.split()
    except (OSError, subprocess.CalledProcessError):
        files = [os.path.relpath(os.path.join(d, f), root) for d, _, fs in os.walk(root) for f in fs if f.endswith(".md")]
    return [f for f in files if os.path.exists(os.path.join(root, f)) and not f.startswith("target/")]


def anchors(path):
    """GitHub's anchor of every heading: lowercased, punctuation but `-` and `_` dropped, spaces
    as `-`, repeats numbered."""
    seen, out, fenced = {}, set(), False
    for line in open(path, encoding="utf-8"):
        if line.startswith("```"):
            fenced = not fenced
        m = None if fenced else re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
        if m:
            slug = re.sub(r"[^\w\- ]", "", m.group(1).strip().lower()).replace(" ", "-")
            n = seen.get(slug, 0)
            seen[slug] = n + 1
            out.add(slug if n == 0 else f"{slug}-{n}")
    return out


def broken(root):
    problems = []
    for rel in markdown_files(root):
        path = os.path.join(root, rel)
        fenced = False
        for number, line in enumerate(open(path, encoding="utf-8"), 1):
            if line.startswith("```"):
                fenced = not fenced
            if fenced:
                continue
            for target in LINK.findall(line):
                if re.match(r"^[a-z]+:", target):
                    continue
                file, _, anchor = target.partition("#")
                dest = os.path.normpath(os.path.join(os.path.dirname(path), file)) if file else path
                if not os.path.exists(dest):
                    problems.append(f"{rel}:{number}: {target}: no such file")
                elif anchor and dest.endswith(".md") and anchor not in anchors(dest):
                    problems.append(f"{rel}:{number}: {target}: no heading with that anchor")
    return problems


if __name__ == "__main__":
    root = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "..")
    problems = broken(root)
    print("\n".join(problems))
    sys.exit(1 if problems else 0)
