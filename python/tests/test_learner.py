"""Learners and planners from Python: the same rollouts as the command line, to the bit."""

import numpy as np
import pytest
from conftest import limber, read_mcap

import limber as lb


def test_a_python_rollout_equals_the_command_lines_to_the_bit(checkpoint, tmp_path):
    limber("rollout", "--checkpoint", checkpoint, "--task", "a", "--seed", 4, "--steps", 80, "--out", tmp_path / "cli")
    log = read_mcap(tmp_path / "cli" / "rollout.mcap")
    r = lb.load(checkpoint).rollout(task="a", seed=4, steps=80)
    assert r["observations"].shape == (80, 20) and r["actions"].shape == (80, 6)
    assert np.array_equal(r["observations"], [m["values"] for m in log["/observation"]])
    assert np.array_equal(r["actions"], [m["values"] for m in log["/action"]])
    assert np.array_equal(r["rewards"], [m["total"] for m in log["/reward"]])
    errors = log["/model_error"]
    k = r["error_horizon"]
    assert np.array_equal(r["pre_error"][: len(errors)], [m["pre"] for m in errors])
    assert np.array_equal(r["post_error"][: len(errors)], [m["post"] for m in errors])
    # The K-step error of step t is known K steps later: none for the last K − 1.
    assert len(errors) == 80 - k + 1 and np.isnan(r["pre_error"][len(errors) :]).all()
    assert r["total_return"] == pytest.approx(r["rewards"].sum())
    assert set(r["reward_terms"]) == {"forward", "ctrl"}
    assert (r["plan_ms"] > 0).all() and r["files"] == []


def test_a_rollout_asked_to_write_writes_the_command_lines_run_folder(checkpoint, tmp_path):
    limber("rollout", "--checkpoint", checkpoint, "--seed", 1, "--steps", 30, "--out", tmp_path / "cli")
    r = lb.load(checkpoint).rollout(seed=1, steps=30, out=str(tmp_path / "py"))
    names = sorted(p.name for p in (tmp_path / "py").iterdir() if not p.name.startswith("."))
    assert names == sorted(p.name for p in (tmp_path / "cli").iterdir() if not p.name.startswith("."))
    assert {str(tmp_path / "py" / "rollout.mcap"), str(tmp_path / "py" / "summary.md")} <= set(r["files"])
    py, cli = read_mcap(tmp_path / "py" / "rollout.mcap"), read_mcap(tmp_path / "cli" / "rollout.mcap")
    assert py["/observation"] == cli["/observation"] and py["/action"] == cli["/action"]


def test_the_learner_says_what_it_is_and_refuses_bad_input(checkpoint, tmp_path):
    learner = lb.load(checkpoint)
    assert (learner.env, learner.rule) == ("cheetah", "gbac")
    assert 'kind = "gbac"' in learner.config
    with pytest.raises(lb.LimberError, match="is for env cheetah"):
        learner.rollout(task="h", steps=5)
    with pytest.raises(lb.LimberError, match="unknown rule"):
        learner.rollout(rule="fast", steps=5)
    bad = tmp_path / "broken.safetensors"
    bad.write_bytes(checkpoint.read_bytes()[:1000])
    with pytest.raises(lb.LimberError, match="broken.safetensors"):
        lb.load(bad)


def test_a_planner_over_the_learned_model_replans_the_closed_loop(checkpoint):
    """Fed the closed loop's states and its newest transitions, the planner gives its actions
    (GBAC adapts on them first); without them it plans with θ*, which predicts other returns."""
    learner = lb.load(checkpoint)
    r = learner.rollout(task="a", seed=9, steps=20, candidates=200, horizon=6)
    obs, act = r["observations"], r["actions"]
    adapted = lb.Planner(learner, candidates=200, horizon=6, seed=9)
    unadapted = lb.Planner(learner, candidates=200, horizon=6, seed=9)
    differs = 0
    for t in range(20):
        a = adapted.plan(obs[t], observations=obs[: t + 1], actions=act[:t]) if t else adapted.plan(obs[0])
        assert np.array_equal(a, act[t]), f"step {t}"
        unadapted.plan(obs[t])
        differs += adapted.predicted_return != unadapted.predicted_return
    assert differs == 19, "adapting did not change the model's predictions"
    with pytest.raises(lb.LimberError, match="20"):
        adapted.plan(np.zeros(3))
    with pytest.raises(lb.LimberError, match="actions"):
        adapted.plan(obs[1], observations=obs, actions=act)


def test_a_planner_over_the_true_model_drives_the_cheetah_forward():
    env = lb.make("cheetah", seed=0)
    planner = lb.Planner(env.unwrapped_env, candidates=200, horizon=8, seed=0)
    total = 0.0
    for _ in range(40):
        action = planner.plan(env.unwrapped_env)
        assert action.shape == (6,) and np.abs(action).max() <= 1
        total += env.step(action)[1]
    assert total > 10, total
    with pytest.raises(lb.LimberError, match="Env"):
        planner.plan(np.zeros(20))


def test_the_config_python_resolves_is_the_command_lines():
    for preset, env, rule in [("standard", "ant", "gbac"), ("standard", "cheetah", "rbac"), ("quick", None, None)]:
        flags = [f for k, v in (("--env", env), ("--rule", rule)) if v for f in (k, v)]
        cli = limber("config", "show", "--preset", preset, *flags, "--toml")
        assert lb.config(preset, env=env, rule=rule) == cli
    with pytest.raises(lb.LimberError, match="unknown rule 'gbca'"):
        lb.config("standard", rule="gbca")
