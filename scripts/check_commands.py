#!/usr/bin/env python3
"""Every `limber …` command in the repository's Markdown (in ```sh blocks) still parses with the
current command line: each is handed to `limber check-args`, which parses it as the command line
would and runs nothing. Prints each that does not as `FILE:LINE: COMMAND: clap's message` and
exits 1 if there is any; `cargo test` runs it (tests/repository.rs).

Usage: check_commands.py LIMBER_BINARY [ROOT]
"""

import os
import re
import shlex
import subprocess
import sys

sys.path.insert(0, os.path.dirname(__file__))
from check_links import markdown_files  # noqa: E402


def commands(path):
    """(line number, argument list) of every `limber …` line in the file's sh blocks."""
    out, block, joined, start = [], False, "", 0
    for number, line in enumerate(open(path, encoding="utf-8"), 1):
        if line.startswith("```"):
            block = line.strip() == "```sh"
            continue
        if not block:
            continue
        text = line.rstrip("\n")
        if not joined:
            start = number
        if text.endswith("\\"):
            joined += text[:-1] + " "
            continue
        text, joined = joined + text, ""
        text = re.split(r"\s#\s|\s+#$|^#", text)[0]
        for part in re.split(r"&&|;|\|", text):
            words = shlex.split(part.split(">")[0], posix=True) if part.strip() else []
            while words and re.match(r"^[A-Z_]+=", words[0]):
                words.pop(0)
            if words[:1] == ["limber"]:
                out.append((start, words[1:]))
    return out


def main(binary, root):
    problems = []
    for rel in markdown_files(root):
        for number, args in commands(os.path.join(root, rel)):
            run = subprocess.run([binary, "check-args", "--", *args], capture_output=True, text=True)
            if run.returncode != 0:
                message = run.stderr.strip().splitlines()[0] if run.stderr.strip() else "failed"
                problems.append(f"{rel}:{number}: limber {' '.join(args)}: {message}")
    print("\n".join(problems))
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2] if len(sys.argv) > 2 else os.path.join(os.path.dirname(__file__), "..")))
