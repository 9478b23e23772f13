"""Limber from Python: model-based control that learns to adapt.

- ``limber.make(env, task=None, seed=None)``: a Gymnasium env on real MuJoCo physics (also
  ``gymnasium.make("limber/HalfCheetah-v0")`` and the other ids in ``limber.ENV_IDS``).
- ``limber.config(preset, config=None, env=None, rule=None, seed=None)``: the resolved config
  (TOML), as ``limber config show --toml`` prints it.
- ``limber.load(checkpoint)``: a trained model (``limber train``); ``learner.rollout(...)`` runs
  the closed loop exactly as ``limber rollout`` does and returns its per-step records as numpy
  arrays.
- ``limber.Planner(model, ...)`` / ``limber.plan(model, state, ...)``: random shooting, CEM, iCEM
  or MPPI over a learned model or the true one.
- ``python -m limber.ray eval ...``: ``limber eval`` on a Ray cluster (``limber.ray``).

Errors are ``limber.LimberError`` with the command line's one-line messages.
"""

import ctypes as _ctypes
import importlib.util as _util
import os as _os

_MUJOCO = "3.17.0"


def _load_libmujoco():
    """Loads the libmujoco of the ``mujoco`` wheel, which the extension links by its soname."""
    spec = _util.find_spec("mujoco")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError(
            f"limber needs the mujoco=={_MUJOCO} package (pip install mujoco=={_MUJOCO}): "
            "it ships the libmujoco that Limber links"
        )
    for folder in spec.submodule_search_locations:
        path = _os.path.join(folder, f"libmujoco.so.{_MUJOCO}")
        if _os.path.exists(path):
            _ctypes.CDLL(path, mode=_ctypes.RTLD_GLOBAL)
            return
    raise ImportError(
        f"limber needs mujoco=={_MUJOCO}; the installed mujoco package has no libmujoco.so.{_MUJOCO} "
        f"(pip install mujoco=={_MUJOCO})"
    )


_load_libmujoco()

from ._limber import ENVS, Env, Eval, Learner, LimberError, Planner, config, load  # noqa: E402
from .gym import ENV_IDS, LimberEnv, make, register  # noqa: E402


def plan(model, state, *, observations=None, actions=None, **planner):
    """One plan from ``state`` with a fresh ``Planner(model, **planner)``: the action to take now.

    ``model`` is a ``Learner`` (``state`` an observation; ``observations``/``actions`` the newest
    transitions to adapt on first) or an ``Env`` (the true model; ``state`` is that env).
    """
    return Planner(model, **planner).plan(state, observations, actions)


register()

__all__ = [
    "ENVS",
    "ENV_IDS",
    "Env",
    "Eval",
    "Learner",
    "LimberEnv",
    "LimberError",
    "Planner",
    "config",
    "load",
    "make",
    "plan",
    "register",
]
