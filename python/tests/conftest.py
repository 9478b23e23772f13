"""Fixtures: the `limber` binary (LIMBER_BIN, set by tests/python.rs) and a small trained model."""

import json
import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
#: A few seconds of training (the Rust tests' config): enough for adaptation, not for returns.
SMALL = ROOT / "adapt" / "tests" / "small.toml"


def limber(*args):
    """Runs the command line; returns its stdout (a failure shows its stderr)."""
    binary = os.environ.get("LIMBER_BIN", str(ROOT / "target" / "release" / "limber"))
    p = subprocess.run([binary, *map(str, args)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    return p.stdout


@pytest.fixture(scope="session")
def checkpoint(tmp_path_factory):
    out = tmp_path_factory.mktemp("train")
    json.loads(limber("train", "--config", SMALL, "--out", out, "--json").splitlines()[-1])
    return out / "checkpoint.safetensors"


def read_mcap(path):
    """The JSON channels of a rollout's MCAP log: {topic: [message, …]} in log order."""
    from mcap.reader import make_reader

    out = {}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            if channel.message_encoding == "json":
                out.setdefault(channel.topic, []).append(json.loads(message.data))
    return out
