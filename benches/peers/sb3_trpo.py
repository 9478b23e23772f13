"""Issue 49's check against a well-kept implementation: sb3-contrib's TRPO (Stable-Baselines3)
on Limber's Gymnasium half-cheetah, with the settings and budget of Limber's own TRPO (the MF
oracle's `limber rl train --env cheetah --task a`, thesis table B.1.5): 50,000 steps per
iteration, KL step 0.05, gamma 0.99, GAE lambda 0.97, a 32 x 32 tanh Gaussian policy with log
std 0. One difference is SB3's own: its baseline is a learned value network (32 x 32), Limber's
the thesis' linear feature baseline. Writes one JSON line per iteration, as Limber's train.jsonl:
{"iteration", "steps", "mean_return"} with the mean return of the episodes of that iteration.

Off CI (PyTorch is large); run it with the runner, which makes its own environment on first use:
    benches/peers/run sb3_trpo.py --task a --steps 1000000 --out docs/rl-check/sb3-trpo-a.jsonl
"""

import argparse
import json
import time

import gymnasium
import limber  # noqa: F401  (registers limber/HalfCheetah-v0)
import torch
from sb3_contrib import TRPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor


class PerIteration(BaseCallback):
    """Writes the mean return of the episodes that ended in each rollout (one TRPO iteration)."""

    def __init__(self, out):
        super().__init__()
        self.out = out
        self.returns = []
        self.iteration = 0
        self.start = time.monotonic()

    def _on_step(self):
        for info in self.locals["infos"]:
            if "episode" in info:
                self.returns.append(info["episode"]["r"])
        return True

    def _on_rollout_end(self):
        # Called after the rollout, before the update: the line of the batch just collected.
        line = {
            "iteration": self.iteration,
            "steps": self.num_timesteps,
            "mean_return": sum(self.returns) / max(len(self.returns), 1),
            "episodes": len(self.returns),
            "seconds": time.monotonic() - self.start,
        }
        self.out.write(json.dumps(line) + "\n")
        self.out.flush()
        self.returns, self.iteration, self.start = [], self.iteration + 1, time.monotonic()


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--task", default="a", help="a test task's letter, as limber rl train --task")
    p.add_argument("--steps", type=int, default=1_000_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True)
    a = p.parse_args()
    torch.set_num_threads(1)
    env = Monitor(gymnasium.make("limber/HalfCheetah-v0", task=a.task))
    model = TRPO(
        "MlpPolicy",
        env,
        n_steps=50_000,
        batch_size=125,  # the critic's minibatches (SB3: 128), a divisor of the batch
        target_kl=0.05,
        gamma=0.99,
        gae_lambda=0.97,
        policy_kwargs=dict(net_arch=dict(pi=[32, 32], vf=[32, 32]), activation_fn=torch.nn.Tanh, log_std_init=0.0),
        seed=a.seed,
        device="cpu",
    )
    with open(a.out, "w") as out:
        model.learn(total_timesteps=a.steps, callback=PerIteration(out))


if __name__ == "__main__":
    main()
