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


@pytest.mark.parametrize("env_id", list(lb.ENV_IDS))
def test_each_id_is_registered_with_its_task_length(env_id):
    spec = gymnasium.spec(env_id)
    assert spec.max_episode_steps == lb.make(lb.ENV_IDS[env_id]).unwrapped_env.steps
    assert spec.max_episode_steps in (500, 1000)


def _continue(env, actions):
    return [env.step(a)[0] for a in actions]


def test_a_pickled_or_copied_env_continues_exactly_as_the_original():
    import copy
    import pickle

    # Task (c) switches its disabled joint during the episode: the copy must be in the same phase.
    env = lb.make(task="c", seed=3)
    rng = np.random.default_rng(0)
    for a in rng.uniform(-1, 1, (40, 6)):
        env.step(a)
    later = rng.uniform(-1, 1, (30, 6))
    copies = [pickle.loads(pickle.dumps(env)), copy.deepcopy(env)]
    want = _continue(env, later)
    for c in copies:
        assert c.unwrapped_env.t == 40 and c.unwrapped_env.description == env.unwrapped_env.description
        got = _continue(c, later)
        assert all((g == w).all() for g, w in zip(got, want))
    # Before any reset too, and the copy is another env, not a view of the same one.
    fresh = pickle.loads(pickle.dumps(lb.make("ant")))
    assert fresh.unwrapped_env.kind == "ant"
    assert (fresh.reset(seed=1)[0] == lb.make("ant").reset(seed=1)[0]).all()


def test_envs_shipped_to_a_worker_pool_step_there():
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    # A fresh interpreter per worker ("spawn"): the env travels by pickle alone.
    env = lb.make("cheetah", seed=5)
    for a in np.random.default_rng(1).uniform(-1, 1, (10, 6)):
        env.step(a)
    action = np.full(6, 0.3)
    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as pool:
        there = pool.submit(env.step, action).result()
    here = env.step(action)
    assert (there[0] == here[0]).all() and there[1:4] == here[1:4]


def test_vector_envs_and_the_usual_wrappers_run():
    envs = gymnasium.make_vec("limber/Arm-v0", num_envs=2, vectorization_mode="async")
    try:
        obs, _ = envs.reset(seed=[0, 1])
        assert obs.shape == (2, 7 * 3) or obs.shape[0] == 2
        obs, rewards, _, _, _ = envs.step(np.zeros((2, envs.single_action_space.shape[0])))
        assert np.isfinite(rewards).all()
    finally:
        envs.close()
    env = gymnasium.wrappers.RecordEpisodeStatistics(
        gymnasium.wrappers.ClipAction(gymnasium.make("limber/HalfCheetah-v0"))
    )
    env.reset(seed=0)
    env.step(np.full(6, 3.0))  # clipped into [-1, 1]
