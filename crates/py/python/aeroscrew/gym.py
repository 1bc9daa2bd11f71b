"""Gymnasium environments of the hole search: ``aeroscrew/HoleSearch-v1``.

One episode is the hole search of one simulated mission. The onboard flight software flies the
approach and makes contact; from the first control period of Search Pattern the agent commands,
every control period (4 ms at the default 250 Hz), the TCP's lateral reference velocity in the
plate's frame H (y, z), each component in [-1, 1] of ``v_max`` m/s. The onboard software keeps
everything else: the force control against the wall, the hole detector and the hole test
(while it runs the agent is not asked; the step returns when the search resumes or the episode
ends), screwing and detaching. ``search="builtin"`` lets the onboard software's own search
(the configured ``search.pattern``, by default the coverage search) command instead: the
expert, through the same observations, rewards and ends.

Observation (float64, 9; :data:`OBSERVATION_NAMES`): estimated TCP y and z in H (m), their rates
(m/s), the estimated contact force in W (x, y, z; N), the hole confidence alpha_h of Eq. (21)
(in [-1, 1]), the search time (s). Only what the onboard software knows: never the true hole.

Reward, from the simulator's truth (privileged: the onboard software never knows it): +1 when
the screw is fully in the wall, -1 when the mission can no longer put it in (an abort, a crash,
a screwing that ended without the screw in); every step costs the search time it spent over
``mission.search_time_limit_s`` (a whole episode at most 1). A hole test that passes where
there is no hole (at a hard stop) earns nothing: the onboard software finds out while screwing
and resumes the search, and so does the episode. ``terminated`` when the mission ends (screw in,
or failed); ``truncated`` at a time limit (the search's, or the simulator's mission time limit).

``reset(seed=s)`` gives the same episode bit for bit. :class:`HoleSearchVecEnv` steps N episodes
in Rust on all cores, NumPy arrays in and out, and equals Gymnasium's ``SyncVectorEnv`` over N
:class:`HoleSearchEnv` (``AutoresetMode.NEXT_STEP``) step for step, info included.

docs/gymnasium.md is the environment's card.
"""

from __future__ import annotations

from typing import Any, Optional, Sequence, Union

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding

from . import GYM_ENV_ID, _aeroscrew, _config_args, _hole_dist_arg, _prior_arg, _randomize_arg

__all__ = [
    "HoleSearchEnv",
    "HoleSearchVecEnv",
    "OBSERVATION_NAMES",
    "INFO_KEYS",
    "SEARCH_MODES",
    "ENV_ID",
    "DEFAULT_V_MAX",
]

#: The Gymnasium id (registered on ``import aeroscrew`` when Gymnasium is installed).
ENV_ID = GYM_ENV_ID

#: Names of the observation's components, in order.
OBSERVATION_NAMES = (
    "tcp_y_m",
    "tcp_z_m",
    "tcp_vy_m_s",
    "tcp_vz_m_s",
    "contact_force_x_n",
    "contact_force_y_n",
    "contact_force_z_n",
    "alpha_h",
    "search_time_s",
)

#: Keys of every ``info`` (of each reset and step, single and vector environment).
INFO_KEYS = (
    "state",
    "is_success",
    "end_reason",
    "hole_tests",
    "hole_tests_passed",
    "mission_seed",
    "flight_seed",
    "applied_action",
    "world",
)

#: Who commands the search velocity: the agent's action, or the onboard software's own search.
SEARCH_MODES = ("agent", "builtin")

#: Default scale of the action, m/s: 1.5 times the star pattern's 2 cm/s (a tip crossing the
#: hole at 3 cm/s still drops in; at 10 cm/s it passes over).
DEFAULT_V_MAX = 0.03

#: Mission seeds are drawn in [0, 2^63) (they fit the int64 of a vector env's info).
_SEED_END = 2**63

#: The vector form's codes of `state` and `end_reason`, as object arrays of their names.
_STATES = np.array(_aeroscrew.STATE_NAMES, dtype=object)
_END_REASONS = np.array(_aeroscrew.END_REASONS, dtype=object)


def _spaces(core):
    low, high = (np.array(b, dtype=np.float64) for b in core.bounds)
    obs = spaces.Box(low, high, dtype=np.float64)
    act = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
    return obs, act


def _prior_text(p) -> str:
    kind, radius, sigma = p
    value = radius if kind == "uniform" else sigma
    return f"{kind}:{value!r}"


def _mission_seed(rng: np.random.Generator) -> int:
    return int(rng.integers(0, _SEED_END))


def _info(t, world: dict) -> dict:
    state, ok, reason, tests, passed, mission_seed, flight_seed, applied = t
    return {
        "state": state,
        "is_success": bool(ok),
        "end_reason": reason,
        "hole_tests": int(tests),
        "hole_tests_passed": int(passed),
        "mission_seed": int(mission_seed),
        "flight_seed": np.uint64(flight_seed),
        "applied_action": np.asarray(applied, dtype=np.float32),
        "world": dict(world),
    }


def _vec_info(cols, mask: np.ndarray, world: dict, partial: Optional[bool] = None) -> dict:
    """The columns of the Rust core's info as ``SyncVectorEnv`` lays out N single infos: one
    array per key (str as an object array) and its mask ``_key``, the dict ``world`` as a dict of
    such arrays; where ``mask`` is False (an environment not reset) the value is what
    ``SyncVectorEnv`` leaves there (0, or None). ``partial=False``: ``mask`` is all True (a
    step), not checked; it is only copied."""
    state, ok, reason, tests, passed, mission_seed, flight_seed, applied = cols
    values = (
        _STATES[state],
        ok,
        _END_REASONS[reason],
        tests,
        passed,
        mission_seed,
        flight_seed,
        applied,  # float32 from the Rust core
    )
    if partial is None:
        partial = not mask.all()
    infos = {}
    for key, v in zip(INFO_KEYS, values):
        if partial:
            v[~mask] = None if v.dtype == object else 0
        infos[key] = v
        infos[f"_{key}"] = mask.copy()
    w = {}
    for name, v in world.items():
        w[name] = np.where(mask, v, 0.0) if partial else v.copy()
        w[f"_{name}"] = mask.copy()
    infos["world"], infos["_world"] = w, mask.copy()
    return infos


def _check_search(search: str) -> str:
    if search not in SEARCH_MODES:
        raise ValueError(
            f'`search` must be "agent" (the action commands the search velocity) or "builtin" '
            f"(the onboard software's own search), got {search!r}"
        )
    return search


class HoleSearchEnv(gym.Env):
    """The hole search of one mission (see the module's documentation and docs/gymnasium.md).

    ``config``: a TOML file's path or a dict of its tables, as for :func:`aeroscrew.fly`;
    ``v_max``: the speed of a full action, m/s (at most the onboard bound, 0.05 m/s);
    ``prior``: the hole prior the episodes' holes are drawn from, as for :func:`aeroscrew.fly`
    (``"gaussian:0.01"``; default the configuration's ``[search.prior]``, uniform over the 6 cm
    pattern), which :attr:`prior` reads back as that text; ``hole_dist``: the true hole's
    distribution apart from the prior, as for :func:`aeroscrew.fly`; ``randomize``: world
    parameters drawn per episode from its mission seed (domain randomization), as for
    :func:`aeroscrew.fly` (a TOML file's path or a dict of ``[randomize]`` entries), the drawn
    world in ``info["world"]`` (a dict by dotted name), never in the observation; ``search``:
    ``"agent"`` (the action commands the search) or ``"builtin"`` (the onboard software's own
    search does, the action is ignored; ``info["applied_action"]`` is its command as an action).
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        config: Any = None,
        v_max: float = DEFAULT_V_MAX,
        prior: Any = None,
        search: str = "agent",
        randomize: Any = None,
        hole_dist: Any = None,
    ):
        self.search = _check_search(search)
        self._core = _aeroscrew.HoleSearch(
            float(v_max),
            **_prior_arg(prior),
            **_hole_dist_arg(hole_dist),
            **_randomize_arg(randomize),
            **_config_args(config),
            search=search,
        )
        self.observation_space, self.action_space = _spaces(self._core)
        self.v_max = float(v_max)
        #: Control period, s.
        self.dt = self._core.dt
        self._world: dict = {}

    @property
    def prior(self) -> str:
        """The hole prior of the episodes, as ``prior=`` takes it (``"uniform:0.03"``)."""
        return _prior_text(self._core.prior)

    @property
    def coverage_bound(self) -> Optional[dict]:
        """The coverage bound of the episodes' world and true hole distribution: ``median_s`` and
        ``p90_s`` of the bound's search time, ``found_within_limit`` (the most any search could
        find within the search time limit) and ``rate_m2_s`` (the fastest coverage); ``None``
        when ``randomize`` draws a wall or screw parameter (each episode has its own bound)."""
        return self._core.coverage_bound()

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        obs, info = self._core.reset(_mission_seed(self.np_random))
        self._world = dict(self._core.world)
        return obs, _info(info, self._world)

    def step(self, action):
        a = np.asarray(action, dtype=np.float64).reshape(2)
        obs, reward, terminated, truncated, info = self._core.step(float(a[0]), float(a[1]))
        return obs, reward, terminated, truncated, _info(info, self._world)


class HoleSearchVecEnv(gym.vector.VectorEnv):
    """``num_envs`` hole searches stepped together in Rust (rayon, all cores).

    ``step(actions)`` takes an array of shape (num_envs, 2) and returns NumPy arrays. A
    sub-environment whose episode ended is reset at the next step, which ignores its action and
    returns its first observation with reward 0 (``AutoresetMode.NEXT_STEP``). Sub-environment
    ``i`` draws its episodes as a :class:`HoleSearchEnv` would: ``reset(seed=s)`` seeds it with
    ``s + i``, and its automatic resets draw from that generator, so this environment equals
    ``SyncVectorEnv`` over ``num_envs`` single ones, ``info`` included (same keys, masks
    ``_key``; ``info["world"]`` a dict of arrays, one per randomized parameter, of each
    sub-environment's current episode). ``reset(options={"reset_mask": mask})`` resets only
    where ``mask`` is True.
    """

    metadata = {"render_modes": [], "autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 64,
        config: Any = None,
        v_max: float = DEFAULT_V_MAX,
        prior: Any = None,
        search: str = "agent",
        randomize: Any = None,
        hole_dist: Any = None,
    ):
        self.num_envs = int(num_envs)
        self.search = _check_search(search)
        self._core = _aeroscrew.HoleSearchVec(
            self.num_envs,
            float(v_max),
            **_prior_arg(prior),
            **_hole_dist_arg(hole_dist),
            **_randomize_arg(randomize),
            **_config_args(config),
            search=search,
        )
        #: Each randomized parameter's value in each sub-environment's current episode.
        self._world = {n: np.zeros(self.num_envs) for n in self._core.world_names}
        self.single_observation_space, self.single_action_space = _spaces(self._core)
        self.observation_space = gym.vector.utils.batch_space(
            self.single_observation_space, self.num_envs
        )
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self.v_max = float(v_max)
        #: Control period, s.
        self.dt = self._core.dt
        self._rngs: list = [None] * self.num_envs
        self._autoreset = np.zeros(self.num_envs, dtype=np.bool_)
        #: All True (never written: the infos' masks are copies of it).
        self._all = np.ones(self.num_envs, dtype=np.bool_)
        self._started = False

    @property
    def prior(self) -> str:
        """The hole prior of the episodes, as ``prior=`` takes it (``"uniform:0.03"``)."""
        return _prior_text(self._core.prior)

    @property
    def coverage_bound(self) -> Optional[dict]:
        """As :attr:`HoleSearchEnv.coverage_bound`."""
        return self._core.coverage_bound()

    def _draw(self, i: int, seed: Optional[int]) -> int:
        """The mission seed of sub-environment ``i``'s next episode, as ``HoleSearchEnv.reset``
        draws it."""
        if seed is not None:
            self._rngs[i], _ = seeding.np_random(int(seed))
        elif self._rngs[i] is None:
            self._rngs[i], _ = seeding.np_random()
        return _mission_seed(self._rngs[i])

    def reset(
        self,
        *,
        seed: Union[None, int, Sequence[Optional[int]]] = None,
        options: Optional[dict] = None,
    ):
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"{len(seeds)} seeds for {self.num_envs} environments")
        super().reset(seed=seeds[0])
        mask = np.ones(self.num_envs, dtype=np.bool_)
        if options is not None and "reset_mask" in options:
            mask = np.asarray(options["reset_mask"])
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(
                    f"options['reset_mask'] must be a bool array of shape ({self.num_envs},) "
                    f"with at least one True, got {mask!r}"
                )
            if not self._started and not mask.all():
                raise ValueError("the first reset must reset every sub-environment")
        draws = [self._draw(i, s) if mask[i] else None for i, s in enumerate(seeds)]
        obs, cols = self._core.reset(draws)
        self._update_world(np.flatnonzero(mask))
        self._autoreset[mask] = False
        self._started = True
        return obs, _vec_info(cols, mask, self._world)

    def _update_world(self, which: np.ndarray) -> None:
        if self._world and len(which):
            for i, w in zip(which, self._core.worlds([int(i) for i in which])):
                for n, v in w.items():
                    self._world[n][i] = v

    def step(self, actions):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        a = np.ascontiguousarray(actions, dtype=np.float64).reshape(self.num_envs, 2)
        resets = [None] * self.num_envs
        which = self._autoreset.nonzero()[0]
        if len(which):
            for i in which:
                resets[i] = self._draw(i, None)
        obs, rewards, terminated, truncated, cols = self._core.step(a, resets)
        self._update_world(which)
        self._autoreset = terminated | truncated
        info = _vec_info(cols, self._all, self._world, partial=False)
        return obs, rewards, terminated, truncated, info
