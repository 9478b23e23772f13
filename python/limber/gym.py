"""Limber's envs as Gymnasium envs: the same MuJoCo models, observations, rewards and
perturbations as the command line, one Rust call per step."""

import gymnasium
import numpy as np
from gymnasium import spaces

from ._limber import EPISODE_STEPS, Env

#: Gymnasium id → Limber env name.
ENV_IDS = {
    "limber/HalfCheetah-v0": "cheetah",
    "limber/HalfCheetahSlope-v0": "cheetah-slope",
    "limber/HalfCheetahPier-v0": "cheetah-pier",
    "limber/Ant-v0": "ant",
    "limber/Arm-v0": "arm",
}

_SEED_RANGE = 2**63


class LimberEnv(gymnasium.Env):
    """A Limber env (``cheetah``, ``cheetah-slope``, ``cheetah-pier``, ``ant``, ``arm``), or the
    env of a test task (``task="a"``) or a task file, whose perturbation schedule it runs.

    Observations are fresh float64 arrays; actions are float64 in [-1, 1], read in place when they
    are a contiguous float64 array (anything else array-like is converted).
    ``info`` holds every reward term (``reward_<name>``; they sum to the reward) and
    ``perturbation``: the perturbation that took effect at this step, or None. Episodes are
    truncated after the task's steps (1000 for the built-in envs); nothing terminates them.
    ``reset(seed=s)`` starts exactly the episode that ``limber rollout --seed s`` starts.
    An env pickles and deep-copies (worker pools, ``copy.deepcopy``): the copy is made from the
    same task and replays the episode so far, so it continues exactly as the original would.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, env=None, task=None, render_mode=None, width=320, height=240, camera="auto"):
        self._env = Env(env, task)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: {render_mode!r} (None or 'rgb_array')")
        self.render_mode = render_mode
        self._render = (width, height, camera)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self._env.dt)}
        self.observation_space = spaces.Box(-np.inf, np.inf, (self._env.obs_dim,), np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, (self._env.act_dim,), np.float64)

    @property
    def unwrapped_env(self):
        """The Rust env underneath (``limber.Env``), e.g. for ``limber.Planner`` on the true model."""
        return self._env

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        episode = seed if seed is not None else int(self.np_random.integers(_SEED_RANGE))
        return self._env.reset(episode), {"perturbation": None}

    def step(self, action):
        # Rust builds Gymnasium's whole 5-tuple; this frame is the wrapper's only Python (binding
        # the Rust method on the instance instead measured slower: python/bench/step.py).
        return self._env.step(action)

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        width, height, camera = self._render
        return self._env.render(width, height, camera)


def make(env=None, task=None, seed=None, **kwargs):
    """A ``LimberEnv``; with ``seed``, already reset with it (``env.reset(seed=seed)``)."""
    e = LimberEnv(env, task, **kwargs)
    if seed is not None:
        e.reset(seed=seed)
    return e


def register():
    """Registers ``ENV_IDS`` with Gymnasium (done on ``import limber``)."""
    for env_id, name in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point="limber.gym:LimberEnv",
                kwargs={"env": name},
                max_episode_steps=EPISODE_STEPS[name],
            )
