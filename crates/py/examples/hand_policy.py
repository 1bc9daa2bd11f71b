"""A hand-written hole-search policy on aeroscrew/HoleSearch-v1, end to end (no learning).

    python crates/py/examples/hand_policy.py [--episodes 10] [--seed 0]

The policy sweeps an Archimedean spiral out from where the search started, using only the
observation (the estimated TCP position): tangential speed 1.5 cm/s, the radius growing by
1.5 mm per turn (below the +-1 mm capture width of the hole). Each episode ends when the screw is
in the wall (+1), the mission fails (-1) or the 120 s search limit runs out (truncated); see
docs/gymnasium.md.
"""

import argparse

import gymnasium as gym
import numpy as np

from aeroscrew.gym import ENV_ID

PITCH = 0.0015  # m per turn
SPEED = 0.015  # m/s along the spiral


def spiral(obs: np.ndarray, v_max: float) -> np.ndarray:
    y, z = obs[0], obs[1]
    r = max(float(np.hypot(y, z)), 1e-3)
    vt, vr = SPEED, SPEED * PITCH / (2 * np.pi * r)
    v = np.array([(-z * vt + y * vr) / r, (y * vt + z * vr) / r])
    return np.clip(v / v_max, -1.0, 1.0).astype(np.float32)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    env = gym.make(ENV_ID)
    v_max = env.unwrapped.v_max
    found = 0
    for k in range(args.episodes):
        obs, info = env.reset(seed=args.seed + k)
        ret, steps = 0.0, 0
        while True:
            obs, r, term, trunc, info = env.step(spiral(obs, v_max))
            ret += r
            steps += 1
            if term or trunc:
                break
        ok = info["is_success"]
        found += ok
        end = "screw in" if ok else ("time limit" if trunc else f"failed ({info['end_reason']})")
        print(f"episode {k}: {end} after {obs[8]:.1f} s of search, {steps} steps, return {ret:+.2f}")
    print(f"{found}/{args.episodes} screws in")


if __name__ == "__main__":
    main()
