"""aeroscrew/HoleSearch-v1 keeps its contract (docs/gymnasium.md): Gymnasium's checkers over whole
episodes, every observation in the observation space, the reward from the true outcome, time
limits as truncations, the vector form equal to SyncVectorEnv over single environments (info
included), bit-for-bit resets, and bad input refused."""

import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.utils.passive_env_checker import env_reset_passive_checker, env_step_passive_checker

import aeroscrew
from aeroscrew.gym import (
    ENV_ID,
    INFO_KEYS,
    OBSERVATION_NAMES,
    HoleSearchEnv,
    HoleSearchVecEnv,
)

ALPHA = OBSERVATION_NAMES.index("alpha_h")
TIME = OBSERVATION_NAMES.index("search_time_s")

#: check_env's warnings about the estimates' infinite bounds, which are the derived ones (the
#: card: an estimate fed with Gaussian sensor noise has no finite bound). Every other warning of
#: Gymnasium's checkers fails the test.
INFINITE_BOUND = re.compile(r".*A Box observation space (minimum|maximum) value is -?infinity")


def spiral_policy(obs):
    """A hand-written policy: an outward spiral around where the search started."""
    y, z = obs[0], obs[1]
    r = max(np.hypot(y, z), 1e-3)
    # Tangential at 1.5 cm/s plus an outward drift of one 1.5 mm pitch per turn.
    vt, vr = 0.5, 0.5 * 0.0015 / (2 * np.pi * r)
    return np.array([(-z * vt + y * vr) / r, (y * vt + z * vr) / r], dtype=np.float32)


def run_episode(env, seed, policy, max_steps=None, check=None):
    """Fly one episode to its end; returns (observations, rewards, last terminated, last
    truncated, infos). `check(obs)` is called on every observation."""
    obs, info = env.reset(seed=seed)
    trace, rewards, infos = [obs], [], [info]
    if check:
        check(obs)
    steps = 0
    while True:
        obs, r, term, trunc, info = env.step(policy(obs))
        if check:
            check(obs)
        trace.append(obs)
        rewards.append(r)
        infos.append(info)
        steps += 1
        if term or trunc:
            return np.array(trace), np.array(rewards), term, trunc, infos
        assert max_steps is None or steps < max_steps, "the episode did not end"


def test_check_env_and_the_passive_checker_over_a_whole_episode():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=INFINITE_BOUND.pattern)
        check_env(HoleSearchEnv(), skip_render_check=True)
        # Every step of a whole episode through Gymnasium's passive checker (types, dtypes,
        # the observation in the space, bools, the info dict), warnings as errors.
        env = HoleSearchEnv(config={"mission": {"search_time_limit_s": 3.0}})
        rng = np.random.default_rng(5)
        env_reset_passive_checker(env, seed=2)
        for _ in range(5000):
            obs, r, term, trunc, info = env_step_passive_checker(
                env, rng.uniform(-1, 1, 2).astype(np.float32)
            )
            if term or trunc:
                break
        assert term or trunc


def test_registered_and_made_by_id():
    assert ENV_ID == "aeroscrew/HoleSearch-v1"
    env = gym.make(ENV_ID)
    obs, info = env.reset(seed=3)
    assert obs.shape == (len(OBSERVATION_NAMES),)
    assert tuple(info) == INFO_KEYS
    venv = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(venv.unwrapped, HoleSearchVecEnv)
    o, _ = venv.reset(seed=3)
    assert np.array_equal(o[0], obs)
    # The old id, whose reward and ends differ, is not silently the new environment.
    with pytest.raises(gym.error.Error, match="v1"):
        gym.make("aeroscrew/HoleSearch-v0")


def test_observation_space_is_the_derived_one():
    env = HoleSearchEnv(config={"mission": {"search_time_limit_s": 50.0, "hole_test_limit_s": 4.0}})
    space = env.observation_space
    assert space.dtype == np.float64 and space.shape == (9,)
    # alpha_h of Eq. (21): a weighted mean of two indicators clamped to [-1, 1].
    assert (space.low[ALPHA], space.high[ALPHA]) == (-1.0, 1.0)
    # The search time: to the limit, plus a hole test begun just before it, plus two periods.
    assert space.low[TIME] == 0.0
    assert space.high[TIME] == pytest.approx(50.0 + 4.0 + 2 * env.dt)
    # The estimates have no finite bound.
    others = [i for i in range(9) if i not in (ALPHA, TIME)]
    assert np.all(np.isneginf(space.low[others])) and np.all(np.isposinf(space.high[others]))


def _in_space(space, seen):
    def check(obs):
        assert obs.dtype == np.float64 and np.isfinite(obs).all()
        assert space.contains(obs), dict(zip(OBSERVATION_NAMES, obs))
        seen.append(obs)

    return check


def test_every_observation_of_whole_episodes_is_in_the_space():
    """Random actions and the built-in search, several seeds, single and vector environments:
    every observation episodes produce, the last ones included."""
    seen = []
    ends = []
    rng = np.random.default_rng(11)
    random_policy = lambda obs: rng.uniform(-1, 1, 2).astype(np.float32)  # noqa: E731
    for search, policy, seeds in (
        ("agent", random_policy, range(3)),
        ("builtin", lambda obs: np.zeros(2, np.float32), range(3, 7)),
    ):
        env = HoleSearchEnv(config={"mission": {"search_time_limit_s": 40.0}}, search=search)
        for seed in seeds:
            *_, term, trunc, infos = run_episode(env, seed, policy, check=_in_space(env.observation_space, seen))
            ends.append((search, infos[-1]["end_reason"], infos[-1]["is_success"]))
    # The vector form: three sub-environments through their automatic resets.
    for search in ("agent", "builtin"):
        venv = HoleSearchVecEnv(3, config={"mission": {"search_time_limit_s": 4.0}}, search=search)
        obs, _ = venv.reset(seed=20)
        assert venv.observation_space.contains(obs)
        done = 0
        for _ in range(3000):
            obs, _, term, trunc, _ = venv.step(rng.uniform(-1, 1, (3, 2)).astype(np.float32))
            assert venv.observation_space.contains(obs), obs
            seen.extend(obs)
            done += int(np.sum(term | trunc))
        assert done >= 3, "the vector episodes should have ended and reset"
    seen = np.array(seen)
    # The episodes exercise the declared ranges: a sliding tip gives a negative alpha_h (the old
    # space's [0, 1] did not hold it), and the built-in search found holes.
    assert seen[:, ALPHA].min() < 0.0 < seen[:, ALPHA].max()
    assert any(ok for search, _, ok in ends if search == "builtin"), ends


def _return(rewards):
    return float(np.sum(rewards))


def test_builtin_search_is_the_cli_flight_and_the_reward_is_the_true_outcome():
    """search="builtin" flies exactly the flight `aeroscrew fly --seed FLIGHT_SEED` flies (the
    environment does not perturb it); the reward is +1 exactly when that flight left the screw
    in, and the return orders success above failure."""
    env = HoleSearchEnv(search="builtin")
    limit = 120.0
    outcomes = []
    for seed in range(4):
        trace, rewards, term, trunc, infos = run_episode(env, seed, lambda o: np.zeros(2, np.float32))
        last = infos[-1]
        r = aeroscrew.fly(seed=int(last["flight_seed"]))
        assert last["is_success"] == r["screwed_in"], (seed, last, r["outcome"], r["reason"])
        searching = False
        tests = 0
        for t in r["transitions"]:
            searching = searching or t["to"] == "search_pattern"
            tests += searching and t["to"] == "hole_test"
        assert last["hole_tests"] == tests, (last, r["transitions"])
        ret, t_end = _return(rewards), trace[-1][TIME]
        cost = min(t_end, limit) / limit
        if last["is_success"]:
            assert term and not trunc and last["end_reason"] == "tightened"
            assert rewards[-1] > 0.5 and ret == pytest.approx(1.0 - cost, abs=1e-9)
            assert 0.0 <= ret <= 1.0
        elif trunc:
            assert last["end_reason"] == "search_timeout" and ret == pytest.approx(-1.0, abs=1e-9)
        else:
            assert term and ret == pytest.approx(-1.0 - cost, abs=1e-9) and ret <= -1.0
        # No step but the last carries the outcome.
        assert np.all(np.abs(rewards[:-1]) < 0.01)
        outcomes.append((last["is_success"], trunc))
    assert any(ok for ok, _ in outcomes), outcomes


def test_no_reward_for_a_hole_test_passed_at_a_hard_stop():
    """The paper's hole test made lenient (5 cm tolerance, as the sim's screw-not-advancing test)
    passes with the tip pushed into a corner of the plate's raised border, where there is no hole:
    the onboard software starts screwing, finds that the screw does not advance and resumes the
    search, and the episode goes on without a reward. (The default, friction-proof hole test
    rejects that corner, so the test names the paper's; and the default hole detector's depth
    veto does not start a hole test on a tip pinned at the plate's surface at all, so it is off,
    as the paper has it.)"""
    cfg = {
        "mission": {
            "hole_test": "paper",
            "hole_test_tolerance": 0.05,
            "search_time_limit_s": 60.0,
        },
        "hole": {"min_depth": 0.0},
    }
    env = HoleSearchEnv(config=cfg)
    env.reset(seed=1)
    passed_steps = []
    prev_passed = 0
    for _ in range(60 * 250):
        obs, r, term, trunc, info = env.step(np.array([1.0, 1.0], dtype=np.float32))
        if info["hole_tests_passed"] > prev_passed:
            passed_steps.append((r, term, trunc, info["state"]))
            prev_passed = info["hole_tests_passed"]
        if term or trunc or len(passed_steps) >= 2:
            break
    assert passed_steps, "the lenient hole test should pass at the hard stop"
    for r, term, trunc, state in passed_steps:
        assert not term and not trunc and state == "search_pattern"
        assert -0.1 < r <= 0.0, r


def test_an_abort_is_never_better_than_a_late_success():
    # An abort: the motion capture silent for 2 s in the search (beyond the 1 s estimator
    # timeout, the fault catalogue's mocap_gap_2s) makes the mission detach.
    env = HoleSearchEnv(config={"faults": {"mocap_gaps": [[14.0, 2.0]]}})
    _, rewards, term, trunc, infos = run_episode(env, 1, lambda o: np.zeros(2, np.float32))
    assert term and not trunc and infos[-1]["end_reason"] == "estimator_lost"
    abort = _return(rewards)
    assert abort <= -1.0
    # A late success: the built-in search's latest find over a few seeds; a success at the very
    # limit returns 1 - 1 = 0, still above any failure.
    env = HoleSearchEnv(search="builtin")
    late = None
    for seed in range(8):
        trace, rewards, term, _, infos = run_episode(env, seed, lambda o: np.zeros(2, np.float32))
        if infos[-1]["is_success"] and (late is None or trace[-1][TIME] > late[0]):
            late = (trace[-1][TIME], _return(rewards))
    assert late is not None
    assert late[1] >= 0.0 > abort


def test_time_limits_truncate_and_mission_ends_terminate():
    env = HoleSearchEnv(config={"mission": {"search_time_limit_s": 0.4}})
    trace, rewards, term, trunc, infos = run_episode(env, 4, lambda o: np.zeros(2, np.float32), 1000)
    assert trunc and not term and infos[-1]["end_reason"] == "search_timeout"
    assert trace[-1][TIME] == pytest.approx(0.4, abs=2 * env.dt)
    assert _return(rewards) == pytest.approx(-1.0, abs=1e-9)
    # The simulator's mission time limit, reached in the search, is a time limit too.
    env = HoleSearchEnv(config={"sim": {"time_limit_s": 14.0}})
    _, _, term, trunc, infos = run_episode(env, 4, lambda o: np.zeros(2, np.float32), 5000)
    assert trunc and not term and infos[-1]["end_reason"] == "mission_time_limit"
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2, np.float32))


def test_reset_with_a_seed_gives_the_same_episode_bit_for_bit():
    def roll(env, seed, steps):
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for _ in range(steps):
            obs, r, term, trunc, _ = env.step(spiral_policy(obs))
            out.append(np.append(obs, r))
            if term or trunc:
                break
        return np.concatenate(out)

    a = roll(HoleSearchEnv(), 11, 400)
    env = HoleSearchEnv()
    roll(env, 5, 50)  # another episode first
    assert a.tobytes() == roll(env, 11, 400).tobytes()
    assert a.tobytes() != roll(HoleSearchEnv(), 12, 400).tobytes()


def test_observation_is_the_onboard_view_and_actions_move_the_tip():
    env = HoleSearchEnv()
    obs, info = env.reset(seed=1)
    # The search starts near the expected hole (the pattern's centre), time 0.
    assert abs(obs[0]) < 0.01 and abs(obs[1]) < 0.01 and obs[TIME] == 0.0
    assert info["state"] == "search_pattern" and not info["is_success"] and info["end_reason"] == ""
    obs, r, term, trunc, info = env.step(np.array([1.0, -0.5], dtype=np.float32))
    assert not (term or trunc) and info["state"] == "search_pattern"
    # One control period of search: its share of the limit; the action applied as given.
    assert r == pytest.approx(-env.dt / 120.0)
    assert obs[TIME] == pytest.approx(env.dt)
    np.testing.assert_allclose(info["applied_action"], [1.0, -0.5], atol=1e-6)
    # Pushed along +y at full speed for 0.5 s, the tip moves along +y.
    y0 = obs[0]
    for _ in range(125):
        obs, r, term, trunc, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
        if term or trunc:
            break
    assert obs[0] > y0 + 0.005
    # The built-in search's command, as an action, is within its speed over v_max.
    env = HoleSearchEnv(search="builtin")
    env.reset(seed=1)
    applied = np.array([env.step(np.zeros(2, np.float32))[4]["applied_action"] for _ in range(500)])
    speed = np.hypot(applied[:, 0], applied[:, 1]) * env.v_max
    assert speed.max() > 0.005 and speed.max() < 0.025 + 1e-6


def _assert_infos_equal(a, b):
    assert list(a) == list(b)
    for k in a:
        if isinstance(a[k], dict):
            _assert_infos_equal(a[k], b[k])
            continue
        assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, (k, a[k], b[k])
        assert np.array_equal(a[k], b[k]), (k, a[k], b[k])


def test_vector_env_equals_sync_vector_env_of_single_envs():
    """The Rust-stepped vector form against Gymnasium's own SyncVectorEnv over N single
    environments: observations, rewards, ends and infos (keys, dtypes, values, masks, the drawn
    world of a randomized one) step for step, through several automatic resets and a masked
    reset."""
    n, cfg = 3, {"mission": {"search_time_limit_s": 0.4}}
    rand = {"wall.mu_kinetic": {"uniform": [0.1, 0.2]}, "imu.accel_noise": {"uniform": [0.02, 0.1]}}
    venv = HoleSearchVecEnv(num_envs=n, config=cfg, randomize=rand)
    sync = gym.vector.SyncVectorEnv(
        [lambda: HoleSearchEnv(config=cfg, randomize=rand) for _ in range(n)],
        autoreset_mode=gym.vector.AutoresetMode.NEXT_STEP,
    )
    o1, i1 = venv.reset(seed=20)
    o2, i2 = sync.reset(seed=20)
    assert o1.tobytes() == o2.tobytes()
    _assert_infos_equal(i1, i2)
    assert sorted(k for k in i1 if not k.startswith("_")) == sorted(INFO_KEYS)
    assert sorted(k for k in i1["world"] if not k.startswith("_")) == sorted(rand)
    rng = np.random.default_rng(0)
    resets = 0
    for step in range(400):
        actions = rng.uniform(-1, 1, size=(n, 2)).astype(np.float32)
        r1, r2 = venv.step(actions), sync.step(actions)
        for x, y in zip(r1[:4], r2[:4]):
            assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), step
        _assert_infos_equal(r1[4], r2[4])
        resets += int(np.sum(r1[2] | r1[3]))
        if step == 200:
            mask = np.array([True, False, True])
            m1 = venv.reset(seed=7, options={"reset_mask": mask})
            m2 = sync.reset(seed=7, options={"reset_mask": mask})
            assert m1[0].tobytes() == m2[0].tobytes()
            _assert_infos_equal(m1[1], m2[1])
    assert resets >= 3 * n, "a 0.4 s search limit should end many episodes"


def test_bad_actions_and_arguments():
    env = HoleSearchEnv()
    env.reset(seed=2)
    obs, *_ = env.step(np.array([np.nan, np.inf]))  # taken as 0 and clamped, not a crash
    assert np.isfinite(obs).all()
    with pytest.raises(ValueError, match="v_max"):
        HoleSearchEnv(v_max=1.0)
    with pytest.raises(ValueError, match="search"):
        HoleSearchEnv(search="expert")
    with pytest.raises(ValueError, match="search"):
        HoleSearchVecEnv(2, search="")
    with pytest.raises(ValueError, match="mission.search_time_limit_s|search_time_limit_s"):
        HoleSearchEnv(config={"mission": {"search_time_limit_s": "long"}})
    venv = HoleSearchVecEnv(num_envs=2)
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros((2, 2)))
    venv.reset(seed=1)
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="seeds"):
        venv.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": np.array([False, False])})


def test_coverage_bound_is_the_campaigns():
    env = HoleSearchEnv()
    b = env.coverage_bound
    s = aeroscrew.campaign(1, seed=1)["summary"]
    assert b["median_s"] == pytest.approx(s["coverage_bound_median_s"])
    assert b["p90_s"] == pytest.approx(s["coverage_bound_p90_s"])
    assert 0.0 < b["found_within_limit"] <= 1.0 and b["rate_m2_s"] > 0.0
    assert HoleSearchVecEnv(2).coverage_bound == b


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
    assert len(lines) == 3 and lines[-1].endswith("/2 screws in"), out.stdout


def _zero_policy_successes(env, seeds, steps=2500):
    """Episodes of `seeds` in which holding still at the expected position puts the screw in."""
    found = 0
    for seed in seeds:
        env.reset(seed=seed)
        for _ in range(steps):
            _, _, term, trunc, info = env.step(np.zeros(2, dtype=np.float32))
            if term or trunc:
                found += info["is_success"]
                break
    return found


def test_prior_sets_where_the_episodes_holes_are_drawn():
    assert HoleSearchEnv().prior == "uniform:0.03"
    env = HoleSearchEnv(prior="gaussian:0.001")
    assert env.prior == "gaussian:0.001"
    in_config = {"search": {"prior": {"kind": "gaussian", "sigma": 0.005}}}
    assert HoleSearchEnv(config=in_config).prior == "gaussian:0.005"
    assert HoleSearchEnv(config=in_config, prior={"kind": "uniform", "radius": 0.01}).prior == "uniform:0.01"
    assert gym.make(ENV_ID, prior="uniform:0.02").unwrapped.prior == "uniform:0.02"
    venv = HoleSearchVecEnv(2, prior="gaussian:0.001")
    assert venv.prior == "gaussian:0.001"
    o, _ = venv.reset(seed=4)
    assert np.array_equal(o[1], env.reset(seed=5)[0])
    # Holding still puts the screw in a hole 1 mm (sigma) from the expected position in most
    # episodes, one drawn from the default 3 cm disc in (almost) none. On a plate where the
    # mission believes it: the default world's plate-pose error (+-3 mm) carries the hole with
    # the plate, away from a still tip (measured: 1 of these 6 episodes then succeeds). A still
    # tip beside the hole reaches it through the hole test's push, which the detector starts on a
    # still tip only without its depth veto (`hole.min_depth`, off here: with it 2 of the 6).
    exact = {"wall": {"pose_error_x_m": 0.0, "pose_error_y_m": 0.0, "pose_error_z_m": 0.0,
                      "pose_error_tilt_deg": 0.0}, "hole": {"min_depth": 0.0}}
    seeds = range(1, 7)
    tight = _zero_policy_successes(HoleSearchEnv(prior="gaussian:0.001", config=exact), seeds)
    assert tight >= 3 and tight > _zero_policy_successes(HoleSearchEnv(config=exact), seeds)
    for bad in ("gaussian:0", {"kind": "uniform"}):
        with pytest.raises(ValueError, match="prior"):
            HoleSearchEnv(prior=bad)
        with pytest.raises(ValueError, match="prior"):
            HoleSearchVecEnv(2, prior=bad)
