"""aeroscrew/HoleSearch-v0: Gymnasium's checker, bit-for-bit resets, the vector form against N
single environments, and episodes that end as the issue defines."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import aeroscrew
from aeroscrew.gym import HoleSearchEnv, HoleSearchVecEnv, OBSERVATION_NAMES


def spiral_policy(obs, t0=None):
    """A hand-written policy: an outward spiral around where the search started."""
    y, z, t = obs[0], obs[1], obs[8]
    r = max(np.hypot(y, z), 1e-3)
    # Tangential at 1.5 cm/s plus an outward drift of one 1.5 mm pitch per turn.
    vt, vr = 0.5, 0.5 * 0.0015 / (2 * np.pi * r)
    return np.array([(-z * vt + y * vr) / r, (y * vt + z * vr) / r], dtype=np.float32)


def test_check_env_passes():
    env = HoleSearchEnv()
    check_env(env, skip_render_check=True)


def test_registered_and_made_by_id():
    env = gym.make("aeroscrew/HoleSearch-v0")
    obs, info = env.reset(seed=3)
    assert obs.shape == (len(OBSERVATION_NAMES),)
    assert "mission_seed" in info
    venv = gym.make_vec("aeroscrew/HoleSearch-v0", num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(venv.unwrapped, HoleSearchVecEnv)
    o, _ = venv.reset(seed=3)
    assert np.array_equal(o[0], obs)


def rollout(env, seed, steps, policy=spiral_policy):
    obs, _ = env.reset(seed=seed)
    trace = [obs]
    rewards = []
    for _ in range(steps):
        obs, r, term, trunc, _ = env.step(policy(obs))
        trace.append(obs)
        rewards.append(r)
        if term or trunc:
            break
    return np.array(trace), np.array(rewards)


def test_reset_with_a_seed_gives_the_same_episode_bit_for_bit():
    a = rollout(HoleSearchEnv(), 11, 400)
    env = HoleSearchEnv()
    rollout(env, 5, 50)  # another episode first
    b = rollout(env, 11, 400)
    assert a[0].tobytes() == b[0].tobytes() and a[1].tobytes() == b[1].tobytes()
    c = rollout(HoleSearchEnv(), 12, 400)
    assert a[0].tobytes() != c[0].tobytes()


def test_observation_is_the_onboard_view_and_reward_is_minus_dt():
    env = HoleSearchEnv()
    obs, _ = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    # The search starts near the expected hole (the pattern's centre), time 0.
    assert abs(obs[0]) < 0.01 and abs(obs[1]) < 0.01 and obs[8] == 0.0
    obs, r, term, trunc, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
    assert info["state"] in ("search_pattern", "screwing", "detaching", "trajectory_tracking")
    if not (term or trunc) and info["state"] == "search_pattern":
        assert r == pytest.approx(-env.dt)
        assert obs[8] == pytest.approx(env.dt)
    # Pushed along +y at full speed for 0.5 s, the tip moves along +y.
    y0 = obs[0]
    for _ in range(125):
        obs, r, term, trunc, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
        if term or trunc:
            break
    assert obs[0] > y0 + 0.005


def test_hand_written_policy_runs_episodes_to_their_end():
    env = HoleSearchEnv(config={"mission": {"search_time_limit_s": 30.0}})
    ends = []
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        total, steps = 0.0, 0
        while True:
            obs, r, term, trunc, info = env.step(spiral_policy(obs))
            total += r
            steps += 1
            if term or trunc:
                break
        ends.append((term, trunc, info["state"]))
        # -dt for every control period (at least the search time), +1 for a passed hole test
        # (the onboard software then screws), -1 for an abort (it detaches).
        if trunc:
            assert info["state"] == "detaching"
            assert obs[8] == pytest.approx(30.0, abs=0.05)
            assert total <= -obs[8] + 0.01
        elif info["state"] == "screwing":
            assert total <= 1.0 - obs[8] + 0.01
        else:
            assert term and total <= -1.0 - obs[8] + 0.01
    assert len(ends) == 3


def test_vector_env_equals_single_envs_and_autoresets():
    n, seed, steps = 4, 20, 300
    venv = HoleSearchVecEnv(num_envs=n, config={"mission": {"search_time_limit_s": 0.4}})
    singles = [HoleSearchEnv(config={"mission": {"search_time_limit_s": 0.4}}) for _ in range(n)]
    obs, _ = venv.reset(seed=seed)
    assert obs.shape == (n, len(OBSERVATION_NAMES)) and obs.dtype == np.float64
    s_obs = [e.reset(seed=seed + i)[0] for i, e in enumerate(singles)]
    for i in range(n):
        assert obs[i].tobytes() == s_obs[i].tobytes()
    rng = np.random.default_rng(0)
    ended_once = np.zeros(n, dtype=bool)
    for _ in range(steps):
        actions = rng.uniform(-1, 1, size=(n, 2)).astype(np.float32)
        obs, rew, term, trunc, _ = venv.step(actions)
        assert rew.shape == (n,) and term.dtype == np.bool_
        for i, e in enumerate(singles):
            if ended_once[i]:
                continue
            o, r, te, tr, _ = e.step(actions[i])
            assert o.tobytes() == obs[i].tobytes() and r == rew[i] and te == term[i] and tr == trunc[i]
            ended_once[i] = te or tr
        if ended_once.all():
            break
    # A 0.4 s search limit ends every episode within 100 steps; the next step resets it.
    assert ended_once.all()
    obs, rew, term, trunc, _ = venv.step(np.zeros((n, 2), dtype=np.float32))
    assert np.isfinite(obs).all()


def test_bad_actions_and_arguments():
    env = HoleSearchEnv()
    env.reset(seed=2)
    obs, *_ = env.step(np.array([np.nan, np.inf]))  # taken as 0 and clamped, not a crash
    assert np.isfinite(obs).all()
    with pytest.raises(ValueError, match="v_max"):
        HoleSearchEnv(v_max=1.0)
    with pytest.raises(ValueError, match="mission.search_time_limit_s|search_time_limit_s"):
        HoleSearchEnv(config={"mission": {"search_time_limit_s": "long"}})
    venv = HoleSearchVecEnv(num_envs=2)
    venv.reset(seed=1)
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((3, 2)))


def test_hand_policy_example_runs_end_to_end():
    import subprocess
    import sys

    from conftest import REPO

    out = subprocess.run(
        [sys.executable, str(REPO / "crates/py/examples/hand_policy.py"), "--episodes", "2"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    lines = out.stdout.strip().splitlines()
    assert len(lines) == 3 and lines[-1].endswith("/2 holes found"), out.stdout


def _zero_policy_successes(env, seeds, steps=2500):
    """Episodes of `seeds` in which holding still at the expected position passes a hole test."""
    found = 0
    for seed in seeds:
        env.reset(seed=seed)
        for _ in range(steps):
            _, _, term, trunc, info = env.step(np.zeros(2, dtype=np.float32))
            if term or trunc:
                found += info["state"] == "screwing"
                break
    return found


def test_prior_sets_where_the_episodes_holes_are_drawn():
    assert HoleSearchEnv().prior == "uniform:0.03"
    env = HoleSearchEnv(prior="gaussian:0.001")
    assert env.prior == "gaussian:0.001"
    in_config = {"search": {"prior": {"kind": "gaussian", "sigma": 0.005}}}
    assert HoleSearchEnv(config=in_config).prior == "gaussian:0.005"
    assert HoleSearchEnv(config=in_config, prior={"kind": "uniform", "radius": 0.01}).prior == "uniform:0.01"
    assert gym.make("aeroscrew/HoleSearch-v0", prior="uniform:0.02").unwrapped.prior == "uniform:0.02"
    venv = HoleSearchVecEnv(2, prior="gaussian:0.001")
    assert venv.prior == "gaussian:0.001"
    o, _ = venv.reset(seed=4)
    assert np.array_equal(o[1], env.reset(seed=5)[0])
    # Holding still finds a hole 1 mm (sigma) from the expected position in most episodes, one
    # drawn from the default 3 cm disc in (almost) none.
    seeds = range(1, 7)
    tight = _zero_policy_successes(env, seeds)
    assert tight >= 3 and tight > _zero_policy_successes(HoleSearchEnv(), seeds)
    for bad in ("gaussian:0", {"kind": "uniform"}):
        with pytest.raises(ValueError, match="prior"):
            HoleSearchEnv(prior=bad)
        with pytest.raises(ValueError, match="prior"):
            HoleSearchVecEnv(2, prior=bad)
