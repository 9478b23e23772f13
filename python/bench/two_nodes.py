"""The eval on a simulated two-node Ray cluster on this machine (one CPU per node).

    .mujoco/venv/bin/python python/bench/two_nodes.py OUT

runs the issue's small table at the quick preset (tasks a, k; mb, gbac; 2 seeds) into OUT and
prints one JSON line: wall seconds, the alive nodes, rollouts per node.
"""

import json
import sys
import time

import ray
from ray.cluster_utils import Cluster

from limber import ray as limber_ray


def main():
    out = sys.argv[1]
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    cluster.add_node(num_cpus=1)
    try:
        ray.init(address=cluster.address, log_to_driver=False)
        cluster.wait_for_nodes()
        nodes = [n["NodeID"] for n in ray.nodes() if n["Alive"]]
        clock = time.time()
        _, used = limber_ray.evaluate(
            out, progress=lambda m: None, preset="quick", tasks="ak", methods=["mb", "gbac"], seeds=2
        )
        print(json.dumps({"seconds": round(time.time() - clock, 1), "nodes": nodes, "rollouts_per_node": used}))
    finally:
        ray.shutdown()
        cluster.shutdown()


if __name__ == "__main__":
    main()
