#!/usr/bin/env python3
"""Cross-check aeroscrew-sim against MuJoCo and RotorPy: fidelity and speed, side by side.

Setup (once; the venv is git-ignored):

    python3 -m venv tools/crosscheck/.venv && tools/crosscheck/.venv/bin/pip install -r tools/crosscheck/requirements.txt

Run (re-executes itself in the venv's python when started with another one):

    python3 tools/crosscheck/compare.py --json

What it does, all in one run:
  * builds the MJCF model in code (a free body with aeroscrew's mass and inertia, a body-frame
    wrench applied through six site actuators, optionally a plane wall with a sphere tip);
  * builds and runs this simulator's `replay` example (cargo, release mode) on the same inputs;
  * free flight (5 s, gravity, body-frame wrench sequence): aeroscrew vs MuJoCo (Euler, its
    default integrator, and RK4) vs a tight-tolerance reference (scipy DOP853);
  * wall (5 s): a body pushed onto the vertical wall, held by friction, slipping, held again;
    as a point contact at the centre of mass and with the vehicle's TCP 0.65 m ahead of it; MuJoCo
    with several contact settings (pyramidal / elliptic cone, with and without noslip iterations,
    MuJoCo's default solref/solimp or ones matched to aeroscrew's 5e4 N/m, 150 N s/m);
  * RotorPy: its own quadrotor flies a circle with its own SE(3) controller; the body wrench its
    model produced is replayed open loop through aeroscrew (and MuJoCo) over 1 s windows started
    from RotorPy's state; and RotorPy's wall-clock time for 10 s of flight;
  * speed: MuJoCo stepping the body-and-wall model in its C loop (mujoco.rollout, one thread) vs
    aeroscrew stepping the same model (timed inside the replay example); RotorPy's 10 s flight vs a
    whole aeroscrew mission (onboard autopilot and physics) per simulated second.

Prints one JSON object with --json (a readable summary otherwise).
"""

import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
VENV_PY = os.path.join(HERE, ".venv", "bin", "python")

if os.path.exists(VENV_PY) and os.path.realpath(sys.prefix) != os.path.realpath(os.path.join(HERE, ".venv")):
    os.execv(VENV_PY, [VENV_PY, os.path.abspath(__file__)] + sys.argv[1:])

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

try:
    import numpy as np  # noqa: E402
    import mujoco  # noqa: E402
    from mujoco import rollout  # noqa: E402
    from scipy.integrate import solve_ivp  # noqa: E402
except ImportError as e:  # pragma: no cover
    sys.exit(f"{e}: set up the venv first (see the top of {__file__})")

DT = 1e-3
G = 9.81  # aeroscrew's GRAVITY
MASS = 5.25
INERTIA = [0.18, 0.18, 0.32]
MG = MASS * G

# aeroscrew's WallParams defaults (crates/sim/src/wall.rs).
K_WALL = 5e4
C_WALL = 150.0
MU_S = 0.18
MU_K = 0.15
PLATE_Z = 1.5
TIP_RADIUS = 0.0085

# The MuJoCo settings the headline wall comparison uses.
MJ_MAIN = {"cone": "elliptic", "noslip": 20, "contact": "matched"}
# Impedance of the matched contact: small, so the contact acts as the reference spring-damper
# (MuJoCo's a1 = d a_ref + (1 - d) a0), with solref in its direct (-stiffness, -damping) form.
MJ_MATCHED_D = 0.01


# --------------------------------------------------------------------------------------------
# Inputs
# --------------------------------------------------------------------------------------------

def free_flight_case():
    """5 s of free flight under a body-frame wrench sequence: thrust near hover, torque steps,
    a spin about z with some tilt rate (gyroscopic coupling: Ixx = Iyy != Izz)."""
    seg = [
        (0.0, [0.0, 0.0, MG], [0.02, -0.01, 0.005]),
        (0.5, [0.3, -0.2, MG + 1.0], [-0.03, 0.02, 0.0]),
        (1.5, [0.0, 0.0, MG - 0.5], [0.0, -0.015, -0.01]),
        (2.5, [-0.4, 0.3, MG], [0.01, 0.01, 0.02]),
        (3.5, [0.0, 0.0, MG], [0.0, 0.0, 0.0]),
    ]
    return {
        "name": "free_flight",
        "duration": 5.0,
        "gravity": True,
        "p0": [0.0, 0.0, 1.0],
        "v0": [0.0, 0.0, 0.0],
        "q0": [1.0, 0.0, 0.0, 0.0],
        "omega0": [0.05, -0.03, 0.8],
        "wrench": [{"t": t, "force_b": f, "torque_b": tau} for t, f, tau in seg],
        "record_every": 1,
    }


WALL_PUSH = 10.0  # N, normal push
HOLD_LOAD = 1.0  # N of net downward load while held: below mu_k N = 1.5 N (both hold)
SLIP_LOAD = 2.0  # N: above mu_s N = 1.8 N (both slip)
T_SLIP = (1.5, 2.0)  # s
T_STOP = 2.5  # s: predicted end of the slide, (mu_k N - HOLD_LOAD)/m deceleration
WALL_DURATION = 5.0


def wall_case(name, lever):
    """The body pushed on the wall at a contact point `lever` m ahead of its centre of mass
    (along -x_B, towards the wall), held against gravity by friction, then made to slip, then held
    again. A body torque feeds forward the friction's moment about the centre of mass (what the
    vehicle's attitude control would supply), so that the body does not pitch open loop."""
    n = WALL_PUSH

    def seg(t, load, friction):
        # Friction on the body at the contact point, (0, 0, friction) in W, acts at
        # p_bt = (-lever, 0, 0): moment (0, lever * friction, 0). Cancel it.
        return {"t": t, "force_b": [-n, 0.0, MG - load], "torque_b": [0.0, -lever * friction, 0.0]}

    pen0 = n / K_WALL
    return {
        "name": name,
        "duration": WALL_DURATION,
        "gravity": True,
        "p0": [lever - pen0, 0.0, PLATE_Z + 0.05],
        "v0": [0.0, 0.0, 0.0],
        "q0": [1.0, 0.0, 0.0, 0.0],
        "omega0": [0.0, 0.0, 0.0],
        "wrench": [
            seg(0.0, HOLD_LOAD, HOLD_LOAD),
            seg(T_SLIP[0], SLIP_LOAD, MU_K * n),
            seg(T_SLIP[1], HOLD_LOAD, MU_K * n),
            seg(T_STOP, HOLD_LOAD, HOLD_LOAD),
        ],
        "record_every": 1,
        # The hole far from the sliding path; plate and contact parameters: aeroscrew's defaults.
        "wall": {"params": {}, "hole": [0.08, 0.08], "p_bt": [-lever, 0.0, 0.0]},
    }


def wrench_arrays(case):
    """Per-step (nstep, 6) body wrench of a case's piecewise-constant segments."""
    n = int(round(case["duration"] / DT))
    out = np.zeros((n, 6))
    segs = case["wrench"]
    j = 0
    for k in range(n):
        t = k * DT
        while j + 1 < len(segs) and segs[j + 1]["t"] <= t + 1e-12:
            j += 1
        out[k, :3] = segs[j]["force_b"]
        out[k, 3:] = segs[j]["torque_b"]
    return out


# --------------------------------------------------------------------------------------------
# aeroscrew (the replay example)
# --------------------------------------------------------------------------------------------

def build_replay():
    cmd = ["cargo", "build", "--release", "-q", "-p", "aeroscrew-sim", "--example", "replay"]
    subprocess.run(cmd, cwd=ROOT, check=True)
    meta = subprocess.run(["cargo", "metadata", "--format-version", "1", "--no-deps"], cwd=ROOT,
                          check=True, capture_output=True, text=True)
    target = json.loads(meta.stdout)["target_directory"]
    return os.path.join(target, "release", "examples", "replay")


def run_replay(exe, inp):
    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
        json.dump(inp, f)
        path = f.name
    try:
        out = subprocess.run([exe, path], check=True, capture_output=True, text=True)
    finally:
        os.unlink(path)
    return json.loads(out.stdout)


# --------------------------------------------------------------------------------------------
# MuJoCo
# --------------------------------------------------------------------------------------------

def mjcf(mass, inertia, integrator="Euler", wall=None, cone="pyramidal", noslip=0, contact="default",
         impratio=1.0):
    """MJCF of a free body with a body-frame wrench input (six site actuators), optionally a
    plane wall at x = 0 (normal +x) and a sphere tip whose surface point nearest the wall is the
    contact point `wall['p_bt']` of aeroscrew."""
    solref = solimp = ""
    if contact == "matched":
        # Direct solref: mass-normalised stiffness and damping; the normal passes through the
        # centre of mass in these cases, so the effective mass is the body's.
        solref = f'solref="{-K_WALL / mass:.10g} {-C_WALL / mass:.10g}"'
        solimp = f'solimp="{MJ_MATCHED_D} {MJ_MATCHED_D} 0.001 0.5 2"'
    geoms_world = ""
    geom_body = ""
    if wall is not None:
        r = TIP_RADIUS
        c = [wall["p_bt"][0] + r, wall["p_bt"][1], wall["p_bt"][2]]
        geoms_world = (f'<geom name="wall" type="plane" zaxis="1 0 0" size="1 1 0.01" '
                       f'friction="{MU_K} 0 0" condim="3" {solref} {solimp}/>')
        geom_body = (f'<geom name="tip" type="sphere" size="{r}" pos="{c[0]} {c[1]} {c[2]}" '
                     f'friction="{MU_K} 0 0" condim="3" {solref} {solimp}/>')
    acts = "".join(
        f'<general site="b" gear="{" ".join("1" if j == i else "0" for j in range(6))}"/>'
        for i in range(6))
    return f"""<mujoco model="aeroscrew-crosscheck">
  <option timestep="{DT}" gravity="0 0 {-G}" integrator="{integrator}" cone="{cone}"
          noslip_iterations="{noslip}" impratio="{impratio}"/>
  <worldbody>
    {geoms_world}
    <body name="vehicle">
      <freejoint/>
      <inertial pos="0 0 0" mass="{mass}" diaginertia="{inertia[0]} {inertia[1]} {inertia[2]}"/>
      <site name="b"/>
      {geom_body}
    </body>
  </worldbody>
  <actuator>{acts}</actuator>
</mujoco>"""


def mj_model(case, mass=MASS, inertia=INERTIA, **kw):
    return mujoco.MjModel.from_xml_string(mjcf(mass, inertia, wall=case.get("wall"), **kw))


def mj_initial_state(model, case):
    data = mujoco.MjData(model)
    data.qpos[:3] = case["p0"]
    data.qpos[3:7] = case["q0"]
    data.qvel[:3] = case["v0"]
    data.qvel[3:6] = case["omega0"]  # a free joint's angular velocity is in the body frame
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    st = np.zeros(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, st, spec)
    return data, st


def mj_run(case, ctrl=None, **kw):
    """Trajectory (t, p, q) of a case in MuJoCo, the initial state included."""
    model = mj_model(case, **kw)
    data, st = mj_initial_state(model, case)
    ctrl = wrench_arrays(case) if ctrl is None else ctrl
    state, _ = rollout.rollout(model, data, st[None], ctrl[None])
    state = np.vstack([st[None], state[0]])
    return {"t": state[:, 0], "p": state[:, 1:4], "q": state[:, 4:8], "v": state[:, 8:11]}


def mj_time(case, repeats=7, **kw):
    """Median ns per mj_step over `repeats` runs of the whole case, one thread, two ways:
    mujoco.rollout (states written to a preallocated array) and mj_step(nstep=...) per wrench
    segment (MuJoCo's own C loop, nothing recorded)."""
    model = mj_model(case, **kw)
    data, st = mj_initial_state(model, case)
    ctrl = wrench_arrays(case)[None]
    n = ctrl.shape[1]
    out = np.zeros((1, n, st.size))
    rollout.rollout(model, data, st[None], ctrl, state=out)  # warm up
    t_roll = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        rollout.rollout(model, data, st[None], ctrl, state=out)
        t_roll.append(time.perf_counter() - t0)
    segs = case["wrench"]
    bounds = [int(round(sg["t"] / DT)) for sg in segs] + [n]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    t_loop = []
    for _ in range(repeats + 1):
        mujoco.mj_setState(model, data, st, spec)
        t0 = time.perf_counter()
        for j, sg in enumerate(segs):
            data.ctrl[:3] = sg["force_b"]
            data.ctrl[3:] = sg["torque_b"]
            mujoco.mj_step(model, data, nstep=bounds[j + 1] - bounds[j])
        t_loop.append(time.perf_counter() - t0)
    return {"rollout": float(np.median(t_roll)) / n * 1e9,
            "mj_step_nstep": float(np.median(t_loop[1:])) / n * 1e9}


# --------------------------------------------------------------------------------------------
# Reference (free flight only): the rigid-body equations integrated to 1e-12
# --------------------------------------------------------------------------------------------

def quat_mul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def quat_rot(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def reference_run(case, mass=MASS, inertia=INERTIA):
    inertia = np.diag(inertia)
    inv = np.linalg.inv(inertia)
    segs = case["wrench"]
    n = int(round(case["duration"] / DT))
    t_all = np.arange(n + 1) * DT
    s = np.concatenate([case["p0"], case["v0"], case["q0"], case["omega0"]]).astype(float)
    out = [s.copy()]
    for j, sg in enumerate(segs):
        t0 = sg["t"]
        t1 = segs[j + 1]["t"] if j + 1 < len(segs) else case["duration"]
        f_b = np.array(sg["force_b"])
        tau = np.array(sg["torque_b"])

        def rhs(_t, y):
            q = y[6:10] / np.linalg.norm(y[6:10])
            w = y[10:13]
            a = quat_rot(q) @ f_b / mass + np.array([0.0, 0.0, -G])
            qd = 0.5 * quat_mul(q, np.array([0.0, *w]))
            wd = inv @ (tau - np.cross(w, inertia @ w))
            return np.concatenate([y[3:6], a, qd, wd])

        te = t_all[(t_all > t0 + 1e-12) & (t_all <= t1 + 1e-12)]
        sol = solve_ivp(rhs, (t0, t1), s, method="DOP853", t_eval=te, rtol=1e-12, atol=1e-12)
        for y in sol.y.T:
            out.append(y.copy())
        s = sol.y[:, -1].copy()
        s[6:10] /= np.linalg.norm(s[6:10])
    out = np.array(out)
    return {"t": t_all, "p": out[:, 0:3], "q": out[:, 6:10] / np.linalg.norm(out[:, 6:10], axis=1)[:, None]}


# --------------------------------------------------------------------------------------------
# Metrics
# --------------------------------------------------------------------------------------------

def att_err_deg(qa, qb):
    d = np.abs(np.sum(np.asarray(qa) * np.asarray(qb), axis=1)).clip(0.0, 1.0)
    return np.degrees(2.0 * np.arccos(d))


def errors_at(a, b, times):
    pa, pb = np.asarray(a["p"]), np.asarray(b["p"])
    qa, qb = np.asarray(a["q"]), np.asarray(b["q"])
    m = min(len(pa), len(pb))
    pos = np.linalg.norm(pa[:m] - pb[:m], axis=1)
    att = att_err_deg(qa[:m], qb[:m])
    res = {}
    for t in times:
        k = min(int(round(t / DT)), m - 1)
        res[f"{t:g}s"] = {"position_m": float(pos[k]), "attitude_deg": float(att[k])}
    res["max"] = {"position_m": float(pos.max()), "attitude_deg": float(att.max())}
    return res


def creep_mm_s(traj, t0, t1):
    p = np.asarray(traj["p"])
    k0, k1 = int(round(t0 / DT)), int(round(t1 / DT))
    return float((p[k1, 2] - p[k0, 2]) / (t1 - t0) * 1e3)


def wall_summary(traj, case):
    p = np.asarray(traj["p"])
    z0 = case["p0"][2]
    lever = -case["wall"]["p_bt"][0]
    return {
        "creep_hold_0.5_1.5s_mm_s": creep_mm_s(traj, 0.5, 1.5),
        "creep_hold_3_5s_mm_s": creep_mm_s(traj, 3.0, 5.0),
        "slide_mm": float((p[int(round(T_STOP / DT)), 2] - p[int(round(T_SLIP[0] / DT)), 2]) * 1e3),
        "drop_at_5s_mm": float((p[-1, 2] - z0) * 1e3),
        "penetration_at_1s_mm": float((-(p[1000, 0] - lever)) * 1e3),
        "pitch_at_5s_deg": float(np.degrees(2 * np.arcsin(np.asarray(traj["q"])[-1, 2]))),
    }


# --------------------------------------------------------------------------------------------
# RotorPy
# --------------------------------------------------------------------------------------------

def rotorpy_flight(sim_rate, aero, t_final=10.0):
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.environments import Environment
    from rotorpy.trajectories.circular_traj import ThreeDCircularTraj
    from rotorpy.vehicles.hummingbird_params import quad_params
    from rotorpy.vehicles.multirotor import Multirotor

    np.random.seed(0)
    traj = ThreeDCircularTraj(center=np.zeros(3), radius=np.array([1.0, 1.0, 0.25]),
                              freq=np.array([0.2, 0.2, 0.1]))
    x0 = traj.update(0.0)["x"]
    v0 = traj.update(0.0)["x_dot"]
    hover = float(np.sqrt(quad_params["mass"] * 9.81 / (4 * quad_params["k_eta"])))
    init = {"x": x0, "v": v0, "q": np.array([0, 0, 0, 1.0]), "w": np.zeros(3), "wind": np.zeros(3),
            "rotor_speeds": np.full(4, hover)}
    vehicle = Multirotor(quad_params, initial_state=init, aero=aero)
    env = Environment(vehicle=vehicle, controller=SE3Control(quad_params), trajectory=traj,
                      sim_rate=sim_rate)
    t0 = time.perf_counter()
    res = env.run(t_final=t_final, terminate=False, plot=False, animate_bool=False, verbose=False)
    wall = time.perf_counter() - t0
    return vehicle, quad_params, res, wall


def rotorpy_windows(exe, window=1.0):
    """RotorPy's quadrotor flying its circle at 1 kHz (aero off): the body wrench its model
    produced (the exact mean over each step, from the rotor speeds in its state) replayed open loop
    from RotorPy's state at the start of each window, through aeroscrew and MuJoCo."""
    vehicle, qp, res, wall = rotorpy_flight(1000, aero=False)
    st = res["state"]
    x, v, q_xyzw, w, rs = st["x"], st["v"], st["q"], st["w"], st["rotor_speeds"]
    n = len(res["time"])
    # Over each step a rotor speed relaxes exponentially (time constant tau_m) from its value at the
    # step's start towards the command held over the step; the command follows from the speeds at
    # both ends, and the exact mean of speed^2 over the step from the exponential. With aero off the
    # body wrench is linear in the squared speeds: the wrench of the RMS speeds is the step's mean.
    h, tau = DT, qp["tau_m"]
    e1, e2 = np.exp(-h / tau), np.exp(-2 * h / tau)
    w0, w1 = rs[:-1], rs[1:]
    cmd = (w1 - w0 * e1) / (1 - e1)
    d = w0 - cmd
    mean_sq = cmd ** 2 + 2 * cmd * d * tau * (1 - e1) / h + d ** 2 * tau * (1 - e2) / (2 * h)
    rs_eff = np.sqrt(np.maximum(mean_sq, 0.0))
    wr_mid = np.zeros((n - 1, 6))
    for k in range(n - 1):
        f, m = vehicle.compute_body_wrench(w[k], rs_eff[k], np.zeros(3))
        wr_mid[k, :3], wr_mid[k, 3:] = f, m
    mass = qp["mass"]
    inertia = [qp["Ixx"], qp["Iyy"], qp["Izz"]]
    q_wxyz = q_xyzw[:, [3, 0, 1, 2]]
    steps = int(round(window / DT))
    cases, ctrls, truths = [], [], []
    for start in range(0, n - steps, steps):
        seg = [{"t": j * DT, "force_b": list(wr_mid[start + j, :3]), "torque_b": list(wr_mid[start + j, 3:])}
               for j in range(steps)]
        cases.append({"name": f"rotorpy_{start * DT:g}s", "duration": window, "gravity": True,
                      "p0": list(x[start]), "v0": list(v[start]), "q0": list(q_wxyz[start]),
                      "omega0": list(w[start]), "wrench": seg, "record_every": 1})
        ctrls.append(wr_mid[start:start + steps])
        truths.append({"p": x[start:start + steps + 1], "q": q_wxyz[start:start + steps + 1]})
    ours = run_replay(exe, {"dt": DT, "mass": mass, "inertia": inertia, "cases": cases})["cases"]
    e_ours, e_mj, e_ours_mj, e_rk4 = [], [], [], []
    for c, ctrl, truth, o in zip(cases, ctrls, truths, ours):
        mj = mj_run(c, ctrl=ctrl, mass=mass, inertia=inertia)
        rk4 = mj_run(c, ctrl=ctrl, mass=mass, inertia=inertia, integrator="RK4")
        e_ours.append(errors_at(o, truth, [window]))
        e_mj.append(errors_at(mj, truth, [window]))
        e_ours_mj.append(errors_at(o, mj, [window]))
        e_rk4.append(errors_at(rk4, truth, [window]))

    def stat(es):
        key = f"{window:g}s"
        pos = np.array([e[key]["position_m"] for e in es])
        att = np.array([e[key]["attitude_deg"] for e in es])
        return {"median_position_m": float(np.median(pos)), "max_position_m": float(pos.max()),
                "median_attitude_deg": float(np.median(att)), "max_attitude_deg": float(att.max())}

    tracking = np.linalg.norm(x - np.asarray(res["flat"]["x"]), axis=1)
    return {
        "vehicle": "RotorPy's AscTec Hummingbird quadrotor (0.5 kg), aero off, SE3Control, "
                   "ThreeDCircularTraj (radius 1 m at 0.2 Hz, 0.25 m up and down at 0.1 Hz, "
                   "yaw 0), sim_rate 1000 Hz",
        "rotorpy_tracking_error_rms_m": float(np.sqrt(np.mean(tracking ** 2))),
        "windows": len(cases),
        "window_s": window,
        "aeroscrew_vs_rotorpy_after_window": stat(e_ours),
        "mujoco_vs_rotorpy_after_window": stat(e_mj),
        "aeroscrew_vs_mujoco_after_window": stat(e_ours_mj),
        "mujoco_rk4_vs_rotorpy_after_window": stat(e_rk4),
        "wall_s_rotorpy_10s_at_1kHz": wall,
        "note": "RotorPy's rotor dynamics and its controller cannot run in aeroscrew (a fully actuated "
                "hexacopter with its own autopilot), so its flight is compared through the body wrench "
                "its model produced, replayed open loop over 1 s windows from RotorPy's state: this "
                "checks the rigid-body integration against RotorPy's RK45 under a realistic "
                "closed-loop wrench history, not RotorPy's rotor or aerodynamic models. aeroscrew and "
                "MuJoCo's Euler are both first order at 1 ms (semi-implicit Euler lags by about "
                "a t dt / 2 in position); MuJoCo's RK4 on the same input shows what is left when the "
                "integration error is gone.",
    }


# --------------------------------------------------------------------------------------------

def machine():
    model = ""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        with open("/proc/loadavg") as f:
            load = f.read().split()[:3]
    except OSError:
        load = None
    try:
        import rotorpy  # noqa: F401
        from importlib.metadata import version
        rotorpy_version = version("rotorpy")
    except Exception:
        rotorpy_version = None
    return {"nproc": os.cpu_count(), "cpu": model, "loadavg_at_start": load,
            "python": platform.python_version(), "mujoco": mujoco.__version__,
            "numpy": np.__version__, "rotorpy": rotorpy_version}


def summary(out):
    """The headline numbers, picked from the full report."""
    ff = out["free_flight"]
    wp = out["wall"]["wall_point"]
    wt = out["wall"]["wall_tcp"]
    main_key = f"{MJ_MAIN['cone']}_noslip{MJ_MAIN['noslip']}_{MJ_MAIN['contact']}"
    sp = out["speed"]
    s = {
        "free_flight_aeroscrew_vs_mujoco": {k: ff["aeroscrew_vs_mujoco_euler"][k] for k in ("1s", "2s", "5s")},
        "free_flight_aeroscrew_vs_reference_5s": ff["aeroscrew_vs_reference"]["5s"],
        "free_flight_mujoco_euler_vs_reference_5s": ff["mujoco_euler_vs_reference"]["5s"],
        "wall_settings": main_key,
        "wall_point_aeroscrew_vs_mujoco": {k: wp["aeroscrew_vs_mujoco_main"][k] for k in ("1s", "2s", "5s")},
        "wall_point_slide_mm": {"aeroscrew": wp["aeroscrew"]["slide_mm"], "mujoco": wp["mujoco"][main_key]["slide_mm"]},
        "wall_tcp_aeroscrew_vs_mujoco": {k: wt["aeroscrew_vs_mujoco_main"][k] for k in ("1s", "2s", "5s")},
        "held_creep_mm_s": {"aeroscrew": wp["aeroscrew"]["creep_hold_3_5s_mm_s"],
                            **{k: v["creep_hold_3_5s_mm_s"] for k, v in wp["mujoco"].items()}},
        "speed_mujoco_over_aeroscrew_body_and_wall": sp["mujoco_over_aeroscrew_main"],
        "speed_mujoco_default_settings_over_aeroscrew": sp["mujoco_over_aeroscrew_default"],
        "aeroscrew_mission_ms_per_sim_s": sp["aeroscrew_mission"]["wall_s_per_sim_s"] * 1e3,
    }
    if "rotorpy_over_aeroscrew_mission_per_sim_s" in sp:
        s["speed_rotorpy_over_aeroscrew_mission"] = sp["rotorpy_over_aeroscrew_mission_per_sim_s"]
    if "aeroscrew_vs_rotorpy_after_window" in out.get("rotorpy", {}):
        s["rotorpy_replay_1s_aeroscrew_vs_rotorpy"] = out["rotorpy"]["aeroscrew_vs_rotorpy_after_window"]
    return s


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--no-rotorpy", action="store_true", help="skip RotorPy (faster)")
    args = ap.parse_args()

    exe = build_replay()
    free = free_flight_case()
    wall_point = wall_case("wall_point", TIP_RADIUS)
    wall_tcp = wall_case("wall_tcp", 0.65)
    timing_case = dict(wall_point, timing_repeats=7, name="wall_point_timing")
    ours = run_replay(exe, {
        "dt": DT, "mass": MASS, "inertia": INERTIA,
        "cases": [free, wall_point, wall_tcp, timing_case],
        "mission_timing": {"hole": [0.0, 0.0], "seed": 1, "repeats": 5},
    })
    o_free, o_point, o_tcp, o_timing = ours["cases"]
    mission = ours["mission_timing"]

    out = {"machine": machine(), "dt_s": DT}

    # Free flight.
    ref = reference_run(free)
    mj_euler = mj_run(free, integrator="Euler")
    mj_rk4 = mj_run(free, integrator="RK4")
    times = [1.0, 2.0, 5.0]
    out["free_flight"] = {
        "description": "5 s, gravity, 5.25 kg, inertia diag(0.18, 0.18, 0.32), body-frame wrench "
                       "sequence of 5 segments, initial spin (0.05, -0.03, 0.8) rad/s",
        "aeroscrew_vs_mujoco_euler": errors_at(o_free, mj_euler, times),
        "aeroscrew_vs_reference": errors_at(o_free, ref, times),
        "mujoco_euler_vs_reference": errors_at(mj_euler, ref, times),
        "mujoco_rk4_vs_reference": errors_at(mj_rk4, ref, times),
        "reference": "scipy DOP853, rtol = atol = 1e-12, per wrench segment",
        "travel_m": float(np.linalg.norm(np.asarray(ref["p"])[-1] - np.asarray(ref["p"])[0])),
    }

    # Wall.
    variants = [
        {"cone": "pyramidal", "noslip": 0, "contact": "default"},
        {"cone": "elliptic", "noslip": 0, "contact": "default"},
        {"cone": "elliptic", "noslip": 20, "contact": "default"},
        {"cone": "pyramidal", "noslip": 0, "contact": "matched"},
        {"cone": "pyramidal", "noslip": 20, "contact": "matched"},
        {"cone": "elliptic", "noslip": 0, "contact": "matched"},
        {"cone": "elliptic", "noslip": 20, "contact": "matched"},
    ]
    wall_out = {
        "description": (f"body pushed on the vertical wall with {WALL_PUSH} N; net downward load "
                        f"{HOLD_LOAD} N (held), {SLIP_LOAD} N over {T_SLIP[0]}-{T_SLIP[1]} s (slips), "
                        f"{HOLD_LOAD} N after (slows, held again); friction moment fed forward as a "
                        "body torque"),
        "aeroscrew_contact": f"penalty spring-damper {K_WALL:g} N/m, {C_WALL:g} N s/m; Coulomb "
                             f"friction with stiction mu_s {MU_S}, mu_k {MU_K} (stick anchor)",
        "mujoco_main_settings": dict(MJ_MAIN, friction=MU_K, integrator="Euler", impratio=1.0,
                                     solref=[-K_WALL / MASS, -C_WALL / MASS],
                                     solimp=[MJ_MATCHED_D, MJ_MATCHED_D, 0.001, 0.5, 2]),
        "mujoco_contact_settings": {
            "default": "MuJoCo's default solref (0.02, 1) and solimp (0.9, 0.95, 0.001, 0.5, 2)",
            "matched": f"solref (-{K_WALL:g}/m, -{C_WALL:g}/m) (direct stiffness, damping per kg), "
                       f"solimp d = {MJ_MATCHED_D}: the normal contact acts as aeroscrew's spring-damper",
        },
        "note": "MuJoCo has one friction coefficient: set to mu_k; the held loads are below mu_k N "
                "and the slip load above mu_s N, so both models hold and slip in the same phases.",
        "note_cases": "wall_point: the contact point 8.5 mm ahead of the centre of mass (the headline "
                      "comparison of the contact models); wall_tcp: the vehicle's TCP 0.65 m ahead. "
                      "Open loop, a body held at a point 0.65 m from its centre of mass pivots "
                      "about it: the feed-forward torque is exact only while the friction is what "
                      "the schedule assumes, so any difference at the slip and re-stick transitions "
                      "grows into a pitch drift; its agreement before the slip (1 s) is the contact "
                      "comparison, after it the open-loop drift.",
    }
    for case, o in [(wall_point, o_point), (wall_tcp, o_tcp)]:
        res = {"aeroscrew": wall_summary(o, case), "mujoco": {}}
        for var in variants:
            key = f"{var['cone']}_noslip{var['noslip']}_{var['contact']}"
            mj = mj_run(case, cone=var["cone"], noslip=var["noslip"], contact=var["contact"])
            res["mujoco"][key] = wall_summary(mj, case)
            if var == MJ_MAIN:
                res["aeroscrew_vs_mujoco_main"] = errors_at(o, mj, [1.0, 2.0, 3.0, 5.0])
                res["aeroscrew_vs_mujoco_main"]["normal_offset_at_1s_mm"] = float(
                    (np.asarray(o["p"])[1000, 0] - mj["p"][1000, 0]) * 1e3)
        wall_out[case["name"]] = res
    out["wall"] = wall_out

    # Speed.
    ns_ours = o_timing["ns_per_step"]
    mj_main = mj_time(wall_point, **MJ_MAIN)
    mj_default = mj_time(wall_point, cone="pyramidal", noslip=0, contact="default")
    mj_free = mj_time(free)
    best_main = min(mj_main.values())
    best_default = min(mj_default.values())
    speed = {
        "body_and_wall_model": "one free body, the wall_point case (5 s, 5000 steps of 1 ms)",
        "aeroscrew_ns_per_step": ns_ours,
        "mujoco_ns_per_step_main_settings": mj_main,
        "mujoco_ns_per_step_default_settings": mj_default,
        "mujoco_ns_per_step_free_flight": mj_free,
        "aeroscrew_ms_per_sim_s": ns_ours * 1e-6 / DT,
        "mujoco_ms_per_sim_s_main_settings": best_main * 1e-6 / DT,
        "mujoco_ms_per_sim_s_default_settings": best_default * 1e-6 / DT,
        "mujoco_over_aeroscrew_main": best_main / ns_ours,
        "mujoco_over_aeroscrew_default": best_default / ns_ours,
        "aeroscrew_mission": mission,
        "timing": "medians of 7 repeats; ratios use MuJoCo's faster way (rollout or mj_step nstep); "
                  "aeroscrew timed inside the replay example (wall contact and rigid body, nothing "
                  "recorded)",
    }

    if not args.no_rotorpy:
        try:
            _, _, res10, wall10 = rotorpy_flight(100, aero=True)
            speed["rotorpy_10s_wall_s"] = wall10
            speed["rotorpy_settings"] = ("Hummingbird, aero on, SE3Control, ThreeDCircularTraj, sim_rate 100 Hz "
                                         "(defaults), solve_ivp RK45 per step")
            speed["rotorpy_wall_s_per_sim_s"] = wall10 / 10.0
            speed["rotorpy_over_aeroscrew_mission_per_sim_s"] = (wall10 / 10.0) / mission["wall_s_per_sim_s"]
            out["rotorpy"] = rotorpy_windows(exe)
            speed["rotorpy_10s_at_1kHz_wall_s"] = out["rotorpy"]["wall_s_rotorpy_10s_at_1kHz"]
        except Exception as e:  # keep the rest of the report
            out["rotorpy"] = {"error": f"{type(e).__name__}: {e}"}
    out["speed"] = speed

    out["summary"] = summary(out)
    if args.json:
        print(json.dumps(out))
    else:
        print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
