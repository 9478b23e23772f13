"""``limber eval`` on a Ray cluster: ``python -m limber.ray eval --tasks ak --methods mb,gbac --seeds 5``.

The eval is taken apart as the serial one is (``limber.Eval``): every model it still needs is one
Ray task (a training stays on one node), every rollout it still needs is one Ray task that gets its
model through Ray's object store, so workers need no shared file system. The driver keeps the run
folder: it writes each model (``OUT/models/NAME``) and each rollout (``OUT/rollouts/…``) as it
arrives, then the same ``eval.md``, ``eval.json`` and charts as ``limber eval`` from them. Hence
the table is exactly the serial one for the same seeds, a killed driver resumes where it stopped
(run it again), and a worker that dies is retried by Ray.
"""

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import ray

from ._limber import Eval

#: Ray's retries of a task whose worker died (a crash, a lost node).
RETRIES = 3


def _files(folder):
    """A model's run folder as {name: bytes} (without its lock and temporary files)."""
    return {
        f.name: f.read_bytes()
        for f in Path(folder).iterdir()
        if f.is_file() and not f.name.startswith(".") and not f.name.endswith(".tmp")
    }


def _write(folder, files):
    """Writes {name: bytes} into ``folder``, each file atomically."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        tmp = folder / f"{name}.tmp"
        tmp.write_bytes(data)
        os.replace(tmp, folder / name)


@ray.remote(num_cpus=1, max_retries=RETRIES)
def _train(args, name, files):
    """Trains model ``name`` (resuming from ``files``, what the driver has of it) on this node."""
    with tempfile.TemporaryDirectory(prefix="limber-model-") as d:
        folder = Path(d) / name
        _write(folder, files)
        Eval(**args).train(name, str(folder))
        return _files(folder)


@ray.remote(num_cpus=1, max_retries=RETRIES)
def _rollout(args, file, model):
    """Runs one rollout (``model``: the model's files, None for the true model); returns the
    text of its cache file and the node it ran on."""
    node = ray.get_runtime_context().get_node_id()
    if model is None:
        return Eval(**args).rollout(file, None), node
    with tempfile.TemporaryDirectory(prefix="limber-rollout-") as d:
        _write(d, model)
        return Eval(**args).rollout(file, d), node


def evaluate(out, *, address=None, progress=print, **eval_args):
    """Runs ``limber eval`` with ``eval_args`` (``preset``, ``config``, ``planner``, ``tasks``,
    ``task_files``, ``methods``, ``seeds``, ``train_seeds``, ``seed``: the command line's flags) on
    Ray and writes its run folder ``out``. Connects to ``address`` (``"auto"``,
    ``"ray://host:10001"``) or uses the Ray already initialized, or starts a local one. Returns
    eval.json (``{"cells", "aggregate"}``) and, per Ray node id, how many rollouts ran there (also
    in ``OUT/ray.json``)."""
    args = {"out": str(out), **{k: v for k, v in eval_args.items() if v is not None}}
    # Workers may start elsewhere: files by absolute path.
    if "config" in args:
        args["config"] = str(Path(args["config"]).resolve())
    if "task_files" in args:
        args["task_files"] = [str(Path(f).resolve()) for f in args["task_files"]]
    ev = Eval(**args)
    # The driver is the folder's one writer, as `limber eval` is while it runs.
    ev.lock()
    if not ray.is_initialized():
        # A local Ray without its dashboard starts in seconds; a cluster's address is used as is.
        ray.init(address=address, log_to_driver=False, include_dashboard=False if address is None else None)
    clock = time.time()
    models_dir = Path(out) / "models"
    # What the driver already has of each model is sent along: a finished one returns at once, a
    # killed one resumes.
    trained = {}
    for name in ev.models():
        have = _files(models_dir / name) if (models_dir / name).is_dir() else {}
        trained[name] = _train.remote(args, name, have)
    # Every result is written as soon as it arrives, so a killed driver loses nothing finished.
    pending = {ref: ("model", name) for name, ref in trained.items()}
    for file, model in ev.missing():
        pending[_rollout.remote(args, file, trained[model] if model else None)] = ("rollout", file)
    nodes = {}
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        kind, what = pending.pop(done[0])
        if kind == "model":
            # Kept in the run folder as the serial eval keeps its models.
            _write(models_dir / what, ray.get(done[0]))
            progress(f"model {what}")
        else:
            text, node = ray.get(done[0])
            progress(ev.store(what, text))
            nodes[node] = nodes.get(node, 0) + 1
    rows = json.loads(ev.report())
    report = {"seconds": round(time.time() - clock, 1), "rollouts_per_node": nodes}
    (Path(out) / "ray.json").write_text(json.dumps(report, indent=1) + "\n")
    ev.unlock()
    return rows, nodes


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m limber.ray", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    e = sub.add_parser("eval", help="limber eval on Ray (the same flags)")
    e.add_argument("--address", help="a Ray cluster (auto, ray://host:10001); default: a local one")
    e.add_argument("--preset", default="quick")
    e.add_argument("--config")
    e.add_argument("--planner")
    e.add_argument("--tasks")
    e.add_argument("--task-file", action="append", dest="task_files")
    e.add_argument("--methods", default="mb,mb-de,gbac,rbac,mb-oracle,true-model,random")
    e.add_argument("--seeds", type=int, default=3)
    e.add_argument("--train-seeds", type=int, default=1)
    e.add_argument("--seed", type=int)
    e.add_argument("--out", default="runs/eval")
    e.add_argument("--json", action="store_true", help="print the table as one JSON line")
    a = parser.parse_args(argv)
    quiet = (lambda m: None) if a.json else (lambda m: print(m, file=sys.stderr))
    from . import LimberError

    try:
        rows, nodes = evaluate(
            a.out,
            address=a.address,
            progress=quiet,
            preset=a.preset,
            config=a.config,
            planner=a.planner,
            tasks=a.tasks,
            task_files=a.task_files,
            methods=a.methods.split(","),
            seeds=a.seeds,
            train_seeds=a.train_seeds,
            seed=a.seed,
        )
    except LimberError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    if a.json:
        print(json.dumps(rows))
    else:
        print((Path(a.out) / "eval.md").read_text())
        print(f"rollouts per Ray node: {nodes}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
