"""Type stubs of the extension module (python/src/lib.rs); ``limber`` re-exports these."""

from os import PathLike
from typing import Any, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

StrPath = Union[str, PathLike]

#: The env names: cheetah, cheetah-slope, cheetah-pier, ant, arm.
ENVS: list[str]
EPISODE_STEPS: dict[str, int]

def config(
    preset: str = "quick",
    config: Optional[str] = None,
    env: Optional[str] = None,
    rule: Optional[str] = None,
    seed: Optional[int] = None,
) -> str:
    """The resolved config (TOML) of a preset or file for an env and rule, as ``limber config show
    --toml`` prints it."""

class LimberError(Exception):
    """An error of Limber's, with the command line's one-line message."""

class Env:
    """One MuJoCo environment with GrBAL's observations, rewards and perturbations.

    ``Env("ant")``; ``Env(task="c")`` (a test task's env and schedule); ``Env(task="my.toml")``.
    """

    def __init__(self, env: Optional[str] = None, task: Optional[str] = None) -> None: ...
    def reset(self, seed: int) -> npt.NDArray[np.float64]:
        """Starts an episode; the same seed and actions give the identical trajectory."""
    def step(
        self, action: npt.ArrayLike
    ) -> tuple[npt.NDArray[np.float64], float, bool, bool, dict[str, Any]]:
        """Gymnasium's 5-tuple: observation, reward, terminated (False), truncated (after the
        task's steps), info (``reward_<term>`` for every reward term, ``perturbation``)."""
    def render(self, width: int = 320, height: int = 240, camera: str = "auto") -> npt.NDArray[np.uint8]:
        """The current frame, height × width × 3 RGB (MuJoCo's offscreen renderer, EGL)."""
    def bench_steps(self, actions: npt.NDArray[np.float64], seed: int) -> float:
        """Seconds to step the rows of ``actions`` from ``reset(seed)`` in Rust alone (the
        wrapper's baseline)."""
    @property
    def kind(self) -> str: ...
    @property
    def obs_dim(self) -> int: ...
    @property
    def act_dim(self) -> int: ...
    @property
    def dt(self) -> float:
        """Seconds per control step."""
    @property
    def steps(self) -> int:
        """The task's episode length."""
    @property
    def t(self) -> int:
        """Control steps since the last reset."""
    @property
    def description(self) -> str: ...
    @property
    def observation_names(self) -> list[str]: ...

class Learner:
    """A trained model (``limber train``'s checkpoint) with its update rule."""

    def rollout(
        self,
        task: Optional[str] = None,
        seed: int = 0,
        steps: Optional[int] = None,
        rule: Optional[str] = None,
        planner: Optional[str] = None,
        candidates: Optional[int] = None,
        horizon: Optional[int] = None,
        precision: Optional[str] = None,
        out: Optional[StrPath] = None,
    ) -> dict[str, Any]:
        """One closed-loop rollout exactly as ``limber rollout`` runs it. Returns numpy arrays
        ``observations`` (T × O), ``actions`` (T × A), ``rewards``, ``reward_terms`` {name: (T)},
        ``pre_error``/``post_error`` (K-step errors, NaN where not yet known), ``adapt_ms``,
        ``plan_ms``, ``env_ms``, and ``events``, ``error_horizon``, ``total_return``, ``files``
        (the run folder's, with ``out``)."""
    @property
    def env(self) -> str: ...
    @property
    def rule(self) -> str: ...
    @property
    def checkpoint(self) -> str: ...
    @property
    def config(self) -> str:
        """The config it was trained with, as TOML."""

def load(checkpoint: StrPath) -> Learner:
    """Loads ``runs/…/checkpoint.safetensors``."""

class Planner:
    """rs, cem, icem or mppi (optionally QP-refined) over a ``Learner`` or the true model (an
    ``Env``); keeps its warm start from plan to plan."""

    def __init__(
        self,
        model: Union[Learner, Env],
        planner: str = "rs",
        candidates: int = 1000,
        horizon: int = 10,
        seed: int = 0,
        refine: bool = False,
        precision: str = "f32",
    ) -> None: ...
    def plan(
        self,
        state: Union[npt.ArrayLike, Env],
        observations: Optional[npt.NDArray[np.float64]] = None,
        actions: Optional[npt.NDArray[np.float64]] = None,
    ) -> npt.NDArray[np.float64]:
        """The action to take now. Learned model: from observation ``state``, adapted first on
        the newest transitions (``observations`` (N+1) × O ending with ``state``, ``actions``
        N × A). True model: ``state`` is the Env, planned from its physics state."""
    @property
    def predicted_return(self) -> Optional[float]:
        """The model's predicted return of the latest plan's sequence."""
    def reset(self) -> None:
        """Forgets the warm start (a new episode)."""

class Eval:
    """``limber eval`` taken apart into jobs (what ``limber.ray`` runs as Ray tasks)."""

    def __init__(
        self,
        out: StrPath,
        preset: str = "quick",
        config: Optional[StrPath] = None,
        planner: Optional[str] = None,
        tasks: Optional[str] = None,
        task_files: Sequence[StrPath] = (),
        methods: Optional[Sequence[str]] = None,
        seeds: int = 3,
        train_seeds: int = 1,
        seed: Optional[int] = None,
    ) -> None: ...
    def lock(self) -> None:
        """Takes OUT's lock (another writer is refused) until ``unlock()`` or this object goes."""
    def unlock(self) -> None: ...
    def models(self) -> list[str]:
        """The models the missing rollouts need (folders under ``OUT/models/``)."""
    def missing(self) -> list[tuple[str, Optional[str]]]:
        """The rollouts not cached yet: (cache file relative to OUT, model name or None)."""
    def train(self, name: str, dir: StrPath) -> None:
        """Trains model ``name`` into ``dir`` (resuming a killed training there)."""
    def rollout(self, file: str, model_dir: Optional[StrPath] = None) -> str:
        """Runs one rollout; returns the text of its cache file."""
    def store(self, file: str, text: str) -> str:
        """Stores a rollout's outcome in OUT; returns the progress line."""
    def report(self) -> str:
        """Writes eval.md, eval.json and the charts as ``limber eval`` does; eval.json's text."""
