"""Baselines of aeroscrew/HoleSearch-v1, measured through the environment (docs/gymnasium.md).

    python crates/py/bench/baselines.py [--episodes 200] [--seed 0] [--num-envs 16] [--json]

- expert: the onboard software's own search (``search="builtin"``, by default the coverage
  search), through the same observations, rewards and ends as an agent;
- random: a uniformly random action every control period (the floor);
- still: the zero action, holding the tip where the search started;
- the coverage bound of the environment's world and prior (the ceiling: no search can find the
  hole sooner, in distribution).

Each policy flies the same episodes in the vector environment: the first ``ceil(episodes /
num_envs)`` episodes of each sub-environment of ``reset(seed=SEED)`` (sub-environment i's first
and its automatic resets), so that no policy's short episodes are counted before its long ones. Reported per policy: the
success rate (the screw in the wall, the privileged truth), the median search time of the
successful episodes, the median over all episodes with a failure counted as never found (the
figure the bound's median compares with), the mean return, how the episodes ended, the wall
time, and the range of every observation component seen (min, 0.1 % and 99.9 % quantiles, max).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections import Counter

import numpy as np

from aeroscrew.gym import OBSERVATION_NAMES, HoleSearchVecEnv

TIME = OBSERVATION_NAMES.index("search_time_s")


def run(policy: str, episodes: int, seed: int, num_envs: int) -> dict:
    search = "builtin" if policy == "expert" else "agent"
    env = HoleSearchVecEnv(num_envs, search=search)
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    obs, _ = env.reset(seed=seed)
    returns = np.zeros(num_envs)
    done = []  # (success, search time, return, end reason)
    mins, maxs = obs.min(axis=0), obs.max(axis=0)
    sample = [obs]
    steps = 0
    per_env = -(-episodes // num_envs)
    count = np.zeros(num_envs, dtype=int)
    while count.min() < per_env:
        if policy == "random":
            a = rng.uniform(-1, 1, (num_envs, 2)).astype(np.float32)
        else:
            a = np.zeros((num_envs, 2), dtype=np.float32)
        obs, r, term, trunc, info = env.step(a)
        steps += num_envs
        returns += r
        mins, maxs = np.minimum(mins, obs.min(axis=0)), np.maximum(maxs, obs.max(axis=0))
        if steps % (50 * num_envs) == 0:
            sample.append(obs)
        for i in np.flatnonzero(term | trunc):
            count[i] += 1
            if count[i] <= per_env:
                done.append((bool(info["is_success"][i]), float(obs[i, TIME]), float(returns[i]),
                             str(info["end_reason"][i])))
            returns[i] = 0.0
            sample.append(obs[i : i + 1])
    wall = time.perf_counter() - t0
    env.close()
    ok = [t for s, t, _, _ in done if s]
    every = sorted(t if s else float("inf") for s, t, _, _ in done)
    sample = np.concatenate(sample)
    return {
        "episodes": len(done),
        "success_rate": len(ok) / len(done),
        "median_search_time_success_s": statistics.median(ok) if ok else None,
        "median_search_time_all_s": every[len(every) // 2] if len(every) % 2 else
        0.5 * (every[len(every) // 2 - 1] + every[len(every) // 2]),
        "mean_return": statistics.fmean(r for _, _, r, _ in done),
        "ends": dict(Counter(("screw_in" if s else e) for s, _, _, e in done)),
        "env_steps": steps,
        "wall_s": wall,
        "observation_range": {
            name: [float(mins[k]), float(np.quantile(sample[:, k], 0.001)),
                   float(np.quantile(sample[:, k], 0.999)), float(maxs[k])]
            for k, name in enumerate(OBSERVATION_NAMES)
        },
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--num-envs", type=int, default=16)
    p.add_argument("--policies", default="expert,random,still")
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    out = {"coverage_bound": HoleSearchVecEnv(1).coverage_bound, "policies": {}}
    b = out["coverage_bound"]
    print(f"coverage bound: median {b['median_s']:.1f} s, p90 {b['p90_s']:.1f} s, "
          f"found within the search limit {100 * b['found_within_limit']:.1f} %", flush=True)
    for policy in args.policies.split(","):
        r = run(policy, args.episodes, args.seed, args.num_envs)
        out["policies"][policy] = r
        med = r["median_search_time_success_s"]
        print(f"{policy}: {100 * r['success_rate']:.1f} % screw in over {r['episodes']} episodes, "
              f"median search {'-' if med is None else f'{med:.1f} s'} (successes), "
              f"{r['median_search_time_all_s']:.1f} s (all, failures as never), "
              f"mean return {r['mean_return']:+.3f}, ends {r['ends']}, "
              f"{r['env_steps']:,} env steps in {r['wall_s']:.0f} s", flush=True)
    if args.json:
        print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
