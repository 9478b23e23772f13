"""The Gymnasium envs: Gymnasium's own checker, bit-equality with the Rust rollouts, errors."""

import gymnasium
import numpy as np
import pytest
from conftest import limber, read_mcap
from gymnasium.utils.env_checker import check_env

import limber as lb


@pytest.mark.parametrize("name", lb.ENVS)
def test_check_env_passes(name):
    check_env(lb.make(name), skip_render_check=True)


@pytest.mark.parametrize("env_id", list(lb.ENV_IDS))
def test_registered_ids_make_the_env(env_id):
    env = gymnasium.make(env_id)
    obs, _ = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape and obs.dtype == np.float64
    assert env.unwrapped.unwrapped_env.kind == lb.ENV_IDS[env_id]


def test_render_gives_the_frame_as_rgb():
    env = lb.make("cheetah", render_mode="rgb_array", width=64, height=48)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8
    for _ in range(20):
        env.step(np.ones(6))
    assert (env.render() != frame).any(), "the picture did not change as the cheetah moved"


def test_the_same_seed_gives_the_same_episode_and_another_seed_another():
    a, b, c = (lb.make("ant") for _ in range(3))
    oa, ob, oc = a.reset(seed=5)[0], b.reset(seed=5)[0], c.reset(seed=6)[0]
    assert np.array_equal(oa, ob) and not np.array_equal(oa, oc)
    action = np.linspace(-1, 1, 8)
    for _ in range(10):
        assert np.array_equal(a.step(action)[0], b.step(action)[0])


def test_replaying_a_rust_rollouts_actions_reproduces_it_to_the_bit(checkpoint, tmp_path):
    """The env of task (c) (a joint switch at step 500) stepped with the actions `limber rollout`
    logged gives its observations and rewards exactly, and the switch as an event."""
    limber("rollout", "--checkpoint", checkpoint, "--task", "c", "--seed", 3, "--steps", 520, "--out", tmp_path)
    log = read_mcap(tmp_path / "rollout.mcap")
    env = lb.make(task="c")
    obs, _ = env.reset(seed=3)
    events = {}
    for t, (o, a, r) in enumerate(zip(log["/observation"], log["/action"], log["/reward"])):
        assert o["t"] == t and np.array_equal(obs, np.array(o["values"])), f"observation {t}"
        obs, reward, terminated, truncated, info = env.step(np.array(a["values"]))
        assert reward == r["total"], f"reward {t}"
        assert not terminated and not truncated
        assert sum(v for k, v in info.items() if k.startswith("reward_")) == pytest.approx(reward)
        if info["perturbation"]:
            events[t] = info["perturbation"]
    assert list(events) == [500] and "fshin" in events[500]
    assert events[500] == log["/perturbation"][-1]["event"]


def test_episodes_are_truncated_at_the_tasks_steps():
    env = lb.make(task="k")
    env.reset(seed=0)
    steps = 0
    while True:
        steps += 1
        if env.step(np.zeros(7))[3]:
            break
    assert steps == env.unwrapped_env.steps == 500


def test_bad_input_is_a_limber_error_naming_what():
    env = lb.make("cheetah", seed=0)
    with pytest.raises(lb.LimberError, match="6"):
        env.step(np.zeros(5))
    with pytest.raises(lb.LimberError, match="finite|NaN"):
        env.step(np.array([0, 0, np.nan, 0, 0, 0]))
    with pytest.raises(lb.LimberError, match="env"):
        lb.make("walker")
    with pytest.raises(lb.LimberError, match="not cheetah"):
        lb.make("cheetah", task="h")
    with pytest.raises(lb.LimberError, match="no test task"):
        lb.make(task="z")
