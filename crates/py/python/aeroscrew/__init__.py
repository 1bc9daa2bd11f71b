"""Autonomous aerial screwing with a fully actuated hexacopter, from Python.

The simulator and the unchanged onboard flight software of the ``aeroscrew`` Rust workspace:

* :func:`fly` flies one mission and returns what ``aeroscrew fly --json`` prints;
* :func:`campaign` flies many on all cores and returns the summary and the rows of
  ``flights.csv`` as NumPy arrays; ``shard="K/N"`` flies one shard of it and :func:`merge` joins
  shard directories into what one run writes;
* :mod:`aeroscrew.gym` holds the Gymnasium environment of the hole search.

Rust runs without the GIL; Ctrl-C interrupts a long call with ``KeyboardInterrupt``.
"""

from __future__ import annotations

import json
import os
from typing import Any, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from . import _aeroscrew

__all__ = ["fly", "campaign", "merge", "FAULTS", "CSV_COLUMNS", "MAX_FLIGHTS"]

#: Names of the fault catalogue (``fault=`` of :func:`fly`).
FAULTS: Tuple[str, ...] = tuple(_aeroscrew.fault_names())
#: Columns of ``flights.csv`` of an unrandomized campaign, in order (the keys of
#: ``campaign(...)["rows"]``; a randomized one adds a column per randomized parameter).
CSV_COLUMNS: Tuple[str, ...] = tuple(_aeroscrew.CSV_COLUMNS)

#: Most flights one campaign may fly, as on the command line (``campaign --flights``).
MAX_FLIGHTS = 1_000_000

Config = Union[None, str, "os.PathLike[str]", Mapping[str, Any]]
Prior = Union[None, str, Mapping[str, Any]]

#: The parameter of each kind of hole prior (the dict form of ``prior=``).
_PRIOR_PARAMETER = {"uniform": "radius", "gaussian": "sigma"}


def _config_args(config: Config) -> dict:
    """``config`` as the extension takes it: a TOML file's path, or JSON of the TOML's tables."""
    if config is None:
        return {}
    if isinstance(config, (str, os.PathLike)):
        return {"config_path": os.fspath(config)}
    if isinstance(config, Mapping):
        try:
            return {"config_json": json.dumps(config, allow_nan=False)}
        except (TypeError, ValueError) as e:
            raise ValueError(f"config: {e}") from None
    raise TypeError(
        "config must be None, a path to a TOML file or a dict of its tables, "
        f"not {type(config).__name__}"
    )


def _dist_text(name: str, prior: Prior) -> Optional[str]:
    """A hole distribution (``prior=``, ``hole_dist=``) as the text of ``--prior`` (``uniform:R``,
    ``gaussian:SIGMA``, metres), which the command line's parser reads and checks."""
    if prior is None:
        return None
    if isinstance(prior, str):
        return prior
    if isinstance(prior, Mapping):
        kind = prior.get("kind")
        param = _PRIOR_PARAMETER.get(kind) if isinstance(kind, str) else None
        if param is None:
            raise ValueError(
                f"`{name}` as a dict needs \"kind\": \"uniform\" or \"gaussian\", got {prior!r}"
            )
        extra = sorted(set(map(str, prior)) - {"kind", param})
        if extra or param not in prior:
            raise ValueError(
                f"`{name}` of kind {kind!r} takes exactly the keys \"kind\" and \"{param}\" "
                f"(metres), got {prior!r}"
            )
        v = prior[param]
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
            raise ValueError(f"`{name}` {param} must be a number (metres), got {v!r}")
        return f"{kind}:{float(v)!r}"
    raise ValueError(
        f"`{name}` must be None, \"uniform:R\" or \"gaussian:SIGMA\" (metres), or a dict such as "
        f"{{\"kind\": \"gaussian\", \"sigma\": 0.01}}, not {type(prior).__name__}"
    )


def _prior_arg(prior: Prior) -> dict:
    """``prior`` as the extension takes it."""
    text = _dist_text("prior", prior)
    return {} if text is None else {"prior": text}


def _hole_dist_arg(hole_dist: Prior) -> dict:
    """``hole_dist`` as the extension takes it (the same forms as ``prior``)."""
    text = _dist_text("hole_dist", hole_dist)
    return {} if text is None else {"hole_dist": text}


Randomize = Union[None, str, "os.PathLike[str]", Mapping[str, Any]]


def _randomize_arg(randomize: Randomize) -> dict:
    """``randomize`` as the extension takes it: the path of a TOML file holding a
    ``[randomize]`` table (what ``--randomize`` takes), or JSON of that table's entries."""
    if randomize is None:
        return {}
    if isinstance(randomize, (str, os.PathLike)):
        return {"randomize_path": os.fspath(randomize)}
    if isinstance(randomize, Mapping):
        try:
            return {"randomize_json": json.dumps(randomize, allow_nan=False)}
        except (TypeError, ValueError) as e:
            raise ValueError(f"randomize: {e}") from None
    raise TypeError(
        "randomize must be None, a path to a TOML file with a [randomize] table or a dict of its "
        f"entries, not {type(randomize).__name__}"
    )


def _point(name: str, p: Optional[Sequence[float]]) -> Optional[list]:
    if p is None:
        return None
    try:
        y, z = (float(v) for v in p)
    except (TypeError, ValueError):
        raise ValueError(f"`{name}` must be two numbers (y, z) in metres, got {p!r}") from None
    return [y, z]


def _seed(name: str, s: Any) -> int:
    if isinstance(s, (bool, float)) or not isinstance(s, (int, np.integer)) or not 0 <= s < 2**64:
        raise ValueError(f"`{name}` must be a whole number in [0, 2**64), got {s!r}")
    return int(s)


def fly(
    seed: int = 1,
    hole: Optional[Sequence[float]] = None,
    expected: Optional[Sequence[float]] = None,
    config: Config = None,
    fault: Optional[str] = None,
    prior: Prior = None,
    hole_dist: Prior = None,
    randomize: Randomize = None,
) -> dict:
    """Fly one mission; returns the fields of ``aeroscrew fly --json`` for the same arguments.

    ``hole`` and ``expected``: the true hole and the search-pattern centre, (y, z) metres from the
    plate centre (default: the hole drawn from the seed from the hole prior). ``config``: a TOML
    file's path or a dict of its tables (``{"search": {"pattern": "spiral"}}``). ``fault``: one of
    :data:`FAULTS`. ``prior``: the hole prior of the mission, as ``--prior`` takes it:
    ``"uniform:R"`` (a disc of radius R m; the default is ``"uniform:0.03"``, the 6 cm pattern)
    or ``"gaussian:SIGMA"`` (SIGMA m per axis), or the same as a dict
    (``{"kind": "gaussian", "sigma": 0.01}``, ``{"kind": "uniform", "radius": 0.02}``); it
    replaces the configuration's ``[search.prior]``; the search knows it, and the hole is drawn
    from it unless ``hole_dist`` (the same forms, as ``--hole-dist``) gives the true hole's
    distribution apart from the belief. ``randomize``: world parameters drawn from the seed, as
    ``--randomize`` takes them: the path of a TOML file with a ``[randomize]`` table, or a dict
    of its entries (``{"wall.mu_kinetic": {"uniform": [0.05, 0.4]}}``); they join the
    configuration's ``[randomize]`` table, and the drawn values are the result's ``world``. A
    wrong value raises ``ValueError`` naming the field, as the command line does.
    """
    text = _aeroscrew.fly_json(
        _seed("seed", seed),
        hole=_point("hole", hole),
        expected=_point("expected", expected),
        fault=fault,
        **_prior_arg(prior),
        **_hole_dist_arg(hole_dist),
        **_randomize_arg(randomize),
        **_config_args(config),
    )
    return json.loads(text)


def campaign(
    flights: int,
    seed: int,
    config: Config = None,
    scenario: str = "standard",
    prior: Prior = None,
    threads: Optional[int] = None,
    shard: Optional[str] = None,
    out: Union[None, str, "os.PathLike[str]"] = None,
    hole_dist: Prior = None,
    randomize: Randomize = None,
) -> dict:
    """Fly ``flights`` missions on all cores (``threads`` to limit), as ``aeroscrew campaign``.

    Returns ``{"summary": dict, "rows": {column: numpy array}}``: the summary of ``--json`` and
    the rows of ``flights.csv`` (the same values: counts ``uint64``, numbers ``float64`` with NaN
    for an empty cell, ``screwed_in`` ``bool``, text ``str``). ``shard="K/N"`` flies only flights
    ``i`` with ``i % N == K``; ``out`` writes ``flights.csv``, ``summary.json`` (and
    ``shard.json``) there, as ``--out`` does, for :func:`merge`. ``prior``, ``hole_dist`` and
    ``randomize``: as for :func:`fly` (``campaign --prior``, ``--hole-dist``, ``--randomize``);
    with ``randomize`` the rows have one more column per randomized parameter, named by its
    dotted path (``rows["wall.mu_kinetic"]``), each flight's drawn value.
    """
    prior_arg = _prior_arg(prior)
    prior_arg.update(_hole_dist_arg(hole_dist))
    prior_arg.update(_randomize_arg(randomize))
    if (
        isinstance(flights, bool)
        or not isinstance(flights, (int, np.integer))
        or not 1 <= flights <= MAX_FLIGHTS
    ):
        raise ValueError(f"`flights` must be a whole number from 1 to {MAX_FLIGHTS}, got {flights!r}")
    if threads is not None and (
        isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1
    ):
        raise ValueError(f"`threads` must be a whole number >= 1 or None, got {threads!r}")
    summary, cols = _aeroscrew.campaign_rows(
        int(flights),
        _seed("seed", seed),
        scenario=scenario,
        threads=None if threads is None else int(threads),
        shard=shard,
        out=None if out is None else os.fspath(out),
        **prior_arg,
        **_config_args(config),
    )
    rows = {k: (np.asarray(v, dtype=str) if isinstance(v, list) else v) for k, v in cols.items()}
    return {"summary": json.loads(summary), "rows": rows}


def merge(dirs: Sequence[Union[str, "os.PathLike[str]"]], out: Union[str, "os.PathLike[str]"]) -> dict:
    """Join the shard directories ``dirs`` into ``out`` as ``aeroscrew merge DIR... --out OUT``
    does; returns the merged summary. ``ValueError`` when the shards do not make one campaign."""
    return json.loads(_aeroscrew.merge_dirs([os.fspath(d) for d in dirs], os.fspath(out)))


#: The Gymnasium id of the hole-search environment (:mod:`aeroscrew.gym`).
GYM_ENV_ID = "aeroscrew/HoleSearch-v1"


def _register_gym() -> None:
    """Register ``aeroscrew/HoleSearch-v1`` when Gymnasium is installed (the classes load on use)."""
    try:
        import gymnasium
    except ImportError:
        return
    if GYM_ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=GYM_ENV_ID,
            entry_point="aeroscrew.gym:HoleSearchEnv",
            vector_entry_point="aeroscrew.gym:HoleSearchVecEnv",
        )


_register_gym()
