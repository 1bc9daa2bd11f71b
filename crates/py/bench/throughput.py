"""Environment steps per second: aeroscrew/HoleSearch-v1 (single and vectorised) beside RotorPy's
and gym-pybullet-drones' Gymnasium environments, in one run on one machine.

    python crates/py/bench/throughput.py [--seconds 10] [--num-envs 64] [--json]
    python crates/py/bench/throughput.py --step-times 200000

Each environment is stepped with a fixed action for about --seconds of wall clock (resetting when
an episode ends; resets count in the time, not in the steps) after a short warm-up; the median of
--repeats such runs is reported. A peer that is not installed is reported as such with the import
error, never silently left out.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time

import numpy as np


def steps_per_second(make, action, seconds: float, vector: int = 0) -> float:
    env = make()
    obs, _ = env.reset(seed=0)
    for _ in range(50):  # warm-up
        obs, _, term, trunc, _ = env.step(action)
        if not vector and (term or trunc):
            env.reset()
    steps, t0, c0 = 0, time.perf_counter(), time.process_time()
    while time.perf_counter() - t0 < seconds:
        for _ in range(100):
            obs, _, term, trunc, _ = env.step(action)
            if not vector and (term or trunc):
                env.reset()
        steps += 100 * (vector or 1)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    env.close()
    # Steps per second of wall clock, and per second of this process's CPU time (all its threads):
    # the second does not depend on what else the machine runs.
    return steps / wall, steps / cpu


def step_times(steps: int) -> dict:
    """The single environment's step times under the fixed action: how many steps run more
    than 0.5 ms (a step that leaves Search Pattern runs until the mission is back in it or
    over: a whole hole test, the detaching and return), and their share of the time. A vector
    step with such a world in it waits for that world."""
    from aeroscrew.gym import HoleSearchEnv

    env = HoleSearchEnv()
    env.reset(seed=0)
    action = np.array([0.5, 0.2], dtype=np.float32)
    times = np.empty(steps)
    for i in range(steps):
        t0 = time.perf_counter()
        _, _, term, trunc, _ = env.step(action)
        times[i] = time.perf_counter() - t0
        if term or trunc:
            env.reset()
    heavy = times > 5e-4
    return {
        "steps": steps,
        "median_us": float(np.median(times) * 1e6),
        "p99_9_us": float(np.percentile(times, 99.9) * 1e6),
        "max_ms": float(times.max() * 1e3),
        "over_0_5_ms": int(heavy.sum()),
        "share_of_time_over_0_5_ms": float(times[heavy].sum() / times.sum()),
    }


def aeroscrew_single():
    from aeroscrew.gym import HoleSearchEnv

    return HoleSearchEnv, np.array([0.5, 0.2], dtype=np.float32), 0


def aeroscrew_vector(n):
    from aeroscrew.gym import HoleSearchVecEnv

    return (
        lambda: HoleSearchVecEnv(num_envs=n),
        np.tile(np.array([0.5, 0.2], dtype=np.float32), (n, 1)),
        n,
    )


class RotorPyVehicle:
    """RotorPy's numpy vehicle model (``rotorpy.vehicles.multirotor.Multirotor``, Crazyflie,
    ``cmd_motor_speeds``) stepped at 100 Hz, its Gymnasium environment's default rate, behind the
    loop's reset/step. RotorPy 3.0.0's Gymnasium ``Quadrotor-v0`` is built on torch and
    stable-baselines3 (``BatchedMultirotor``), which this CPU-only benchmark venv does not
    install (torch from PyPI brings the CUDA libraries): its vehicle step is what is measured."""

    def __init__(self):
        from rotorpy.vehicles.crazyflie_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor

        self.vehicle = Multirotor(quad_params, control_abstraction="cmd_motor_speeds")
        hover = np.sqrt(quad_params["mass"] * 9.81 / (4 * quad_params["k_eta"]))
        self.control = {"cmd_motor_speeds": np.full(4, hover)}
        self.state = None

    def reset(self, seed=None):
        self.state = dict(self.vehicle.initial_state)
        return self.state, {}

    def step(self, action):
        self.state = self.vehicle.step(self.state, self.control, 0.01)
        return self.state, 0.0, False, False, {}

    def close(self):
        pass


def rotorpy_env():
    return RotorPyVehicle, None, 0


def pybullet_drones_env():
    from gym_pybullet_drones.envs.HoverAviary import HoverAviary

    make = lambda: HoverAviary(gui=False)  # noqa: E731
    env = make()
    a = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    env.close()
    return make, a, 0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--num-envs", type=int, default=64)
    p.add_argument("--only", help="comma-separated names to run")
    p.add_argument("--json", action="store_true")
    p.add_argument(
        "--step-times",
        type=int,
        metavar="N",
        help="instead: time N single-environment steps and print their distribution",
    )
    args = p.parse_args()
    if args.step_times:
        r = step_times(args.step_times)
        print(json.dumps(r) if args.json else "\n".join(f"{k}: {v:.6g}" for k, v in r.items()))
        return
    cases = {
        "aeroscrew HoleSearch-v1 (single)": aeroscrew_single,
        f"aeroscrew HoleSearchVecEnv (N={args.num_envs})": lambda: aeroscrew_vector(args.num_envs),
        "RotorPy 3.0.0 Multirotor.step (100 Hz)": rotorpy_env,
        "gym-pybullet-drones 2.1.0 (90b178a) HoverAviary": pybullet_drones_env,
    }
    results = {}
    for name, setup in cases.items():
        if args.only and not any(o.strip() in name for o in args.only.split(",")):
            continue
        try:
            make, action, vector = setup()
            # A peer may import its package only when it is built (RotorPy's vehicle does).
            runs = [
                steps_per_second(make, action, args.seconds, vector) for _ in range(args.repeats)
            ]
        except Exception as e:  # an absent peer is reported, not hidden
            results[name] = {"error": f"{type(e).__name__}: {e}"}
            print(f"{name}: not run ({type(e).__name__}: {e})", flush=True)
            continue
        rates = [w for w, _ in runs]
        cpu_rates = [c for _, c in runs]
        results[name] = {
            "median_steps_per_s": statistics.median(rates),
            "median_steps_per_cpu_s": statistics.median(cpu_rates),
            "runs": rates,
            "runs_per_cpu_s": cpu_rates,
        }
        print(
            f"{name}: median {statistics.median(rates):,.0f} env steps/s (wall), "
            f"{statistics.median(cpu_rates):,.0f} per CPU-second  {[round(r) for r in rates]}",
            flush=True,
        )
    machine = {
        "cpus": os.cpu_count(),
        "processor": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "load_average": os.getloadavg(),
    }
    if args.json:
        print(json.dumps({"machine": machine, "results": results}))
    else:
        print(f"machine: {machine}")


if __name__ == "__main__":
    main()
