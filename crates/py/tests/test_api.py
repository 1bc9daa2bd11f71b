"""aeroscrew.fly and aeroscrew.campaign against the command line, and bad input."""

import csv
import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest

import aeroscrew
from conftest import REPO


def test_fly_returns_exactly_the_cli_json(cli):
    args = dict(seed=2, hole=(0.004, -0.002), expected=(0.001, 0.0))
    got = aeroscrew.fly(**args)
    out = cli("fly", "--json", "--seed", 2, "--hole", "0.004,-0.002", "--expected", "0.001,0")
    want = json.loads(out.stdout)
    assert list(got) == list(want)
    assert got == want
    assert got["outcome"] in ("success", "aborted", "crashed", "timeout")


def test_fly_with_a_config_dict_equals_the_cli_with_that_toml(cli, tmp_path):
    toml = tmp_path / "c.toml"
    toml.write_text('[search]\npattern = "spiral"\nspeed = 0.015\n[mission]\nsearch_time_limit_s = 20.0\n')
    cfg = {"search": {"pattern": "spiral", "speed": 0.015}, "mission": {"search_time_limit_s": 20.0}}
    got = aeroscrew.fly(seed=4, config=cfg, fault="gust")
    assert got == aeroscrew.fly(seed=4, config=toml, fault="gust")
    want = json.loads(cli("fly", "--json", "--seed", 4, "--config", toml, "--fault", "gust").stdout)
    assert got == want


def _cli_rows(path):
    with open(path, newline="") as f:
        r = csv.reader(f)
        header = next(r)
        rows = list(r)
    return header, rows


def _assert_columns_equal_csv(rows, header, csv_rows):
    assert tuple(header) == aeroscrew.CSV_COLUMNS == tuple(rows)
    for k, name in enumerate(header):
        col = rows[name]
        assert len(col) == len(csv_rows), name
        cells = [r[k] for r in csv_rows]
        if col.dtype == np.uint64:
            assert col.tolist() == [int(c) for c in cells], name
        elif col.dtype == np.float64:
            want = np.array([float(c) if c else math.nan for c in cells])
            # Bit for bit, NaN where the CSV cell is empty.
            assert np.array_equal(col, want, equal_nan=True), name
        elif col.dtype == np.bool_:
            assert col.tolist() == [c == "true" for c in cells], name
        else:
            assert col.dtype.kind == "U", (name, col.dtype)
            assert col.tolist() == cells, name


def test_campaign_rows_are_the_cli_csv(cli, tmp_path):
    out_cli = tmp_path / "cli"
    cli("campaign", "--flights", 5, "--seed", 3, "--out", out_cli, "--threads", 2)
    header, csv_rows = _cli_rows(out_cli / "flights.csv")
    res = aeroscrew.campaign(5, 3, threads=1, out=tmp_path / "py")
    _assert_columns_equal_csv(res["rows"], header, csv_rows)
    # The files written are the CLI's byte for byte.
    assert (tmp_path / "py" / "flights.csv").read_bytes() == (out_cli / "flights.csv").read_bytes()
    want = json.loads((out_cli / "summary.json").read_text())
    got = res["summary"]
    for d in (want, got):
        del d["flights_per_second"], d["realtime_factor"]
    assert got == want


def test_corner_campaign_matches_the_cli(cli, tmp_path):
    cli("campaign", "--flights", 2, "--seed", 5, "--scenario", "corner", "--out", tmp_path)
    header, csv_rows = _cli_rows(tmp_path / "flights.csv")
    res = aeroscrew.campaign(2, 5, scenario="corner")
    _assert_columns_equal_csv(res["rows"], header, csv_rows)


def test_python_shards_merge_into_the_cli_single_run(cli, tmp_path):
    cli("campaign", "--flights", 5, "--seed", 8, "--out", tmp_path / "whole")
    dirs = []
    for k in range(2):
        d = tmp_path / f"s{k}"
        res = aeroscrew.campaign(5, 8, shard=f"{k}/2", out=d)
        assert res["rows"]["flight"].tolist() == list(range(k, 5, 2))
        dirs.append(d)
    s = aeroscrew.merge(dirs, tmp_path / "py-merged")
    assert s["flights"] == 5
    whole = (tmp_path / "whole" / "flights.csv").read_bytes()
    assert (tmp_path / "py-merged" / "flights.csv").read_bytes() == whole
    # The CLI merges the Python shards to the same bytes too.
    cli("merge", *dirs, "--out", tmp_path / "cli-merged")
    assert (tmp_path / "cli-merged" / "flights.csv").read_bytes() == whole
    with pytest.raises(ValueError, match="shards missing: 1/2"):
        aeroscrew.merge(dirs[:1], tmp_path / "refused")


@pytest.mark.parametrize(
    "prior, py_prior, flights, seed",
    [
        ("gaussian:0.01", "gaussian:0.01", 3, 6),
        ("uniform:0.02", {"kind": "uniform", "radius": 0.02}, 2, 7),
    ],
)
def test_campaign_with_a_prior_equals_the_cli(cli, tmp_path, prior, py_prior, flights, seed):
    out_cli = tmp_path / "cli"
    cli("campaign", "--flights", flights, "--seed", seed, "--prior", prior, "--out", out_cli, "--threads", 2)
    header, csv_rows = _cli_rows(out_cli / "flights.csv")
    res = aeroscrew.campaign(flights, seed, prior=py_prior, out=tmp_path / "py")
    _assert_columns_equal_csv(res["rows"], header, csv_rows)
    assert (tmp_path / "py" / "flights.csv").read_bytes() == (out_cli / "flights.csv").read_bytes()
    # The summary too, with the coverage bound of this prior.
    want = json.loads((out_cli / "summary.json").read_text())
    got = res["summary"]
    for d in (want, got):
        del d["flights_per_second"], d["realtime_factor"]
    assert got == want
    # The holes are drawn from the prior, not from the default (uniform over 3 cm).
    default = aeroscrew.campaign(flights, seed)
    for axis in ("hole_offset_y_m", "hole_offset_z_m"):
        assert not np.array_equal(res["rows"][axis], default["rows"][axis]), axis
    if prior.startswith("uniform"):
        r = np.hypot(res["rows"]["hole_offset_y_m"], res["rows"]["hole_offset_z_m"])
        assert np.all(r <= 0.02)


def test_fly_with_a_prior_equals_the_cli_json(cli):
    # The coverage search reads the prior (its map), so both the hole draw and what the search
    # knows must come through.
    cfg = {"search": {"pattern": "coverage"}}
    got = aeroscrew.fly(seed=3, prior="gaussian:0.01", config=cfg)
    toml = REPO / "configs" / "coverage.toml"
    out = cli("fly", "--json", "--seed", 3, "--prior", "gaussian:0.01", "--config", toml)
    assert got == json.loads(out.stdout)
    # prior= replaces the configuration's [search.prior], as --prior does.
    in_config = {"search": {"pattern": "coverage", "prior": {"kind": "uniform", "radius": 0.02}}}
    assert aeroscrew.fly(seed=3, prior={"kind": "gaussian", "sigma": 0.01}, config=in_config) == got
    assert aeroscrew.fly(seed=3, config=cfg)["hole_m"] != got["hole_m"]


@pytest.mark.parametrize("prior", ["paper", "uniform:x", "disc:0.01", "gaussian:0", "uniform:1.5"])
def test_bad_prior_raises_value_error_with_the_cli_message(cli, prior):
    out = cli("fly", "--prior", prior, check=False)
    assert out.returncode == 2
    # clap's "error: invalid value 'X' for '--prior <...>': MESSAGE".
    first = out.stderr.splitlines()[0]
    assert first.startswith(f"error: invalid value '{prior}' for '--prior "), first
    message = first.split("': ", 1)[1]
    for call in (
        lambda: aeroscrew.fly(prior=prior),
        lambda: aeroscrew.campaign(1, 1, prior=prior),
    ):
        with pytest.raises(ValueError) as e:
            call()
        assert str(e.value) == f"invalid value '{prior}' for `prior`: {message}"


@pytest.mark.parametrize(
    "prior, needle",
    [
        ({"kind": "gaussian"}, '"kind" and "sigma"'),
        ({"kind": "gaussian", "radius": 0.01}, '"kind" and "sigma"'),
        ({"kind": "uniform", "radius": 0.02, "sigma": 0.01}, '"kind" and "radius"'),
        ({"kind": "disc", "radius": 0.02}, '"uniform" or "gaussian"'),
        ({"kind": "uniform", "radius": "2 cm"}, "must be a number"),
        ({"kind": "gaussian", "sigma": float("nan")}, r"must be a length in \(0, 1\) m"),
        (0.01, "not float"),
    ],
)
def test_bad_prior_dict_raises_value_error(prior, needle):
    with pytest.raises(ValueError, match=needle):
        aeroscrew.campaign(1, 1, prior=prior)


@pytest.mark.parametrize(
    "config, field",
    [
        ({"vehicle": {"mass": "heavy"}}, "vehicle.mass"),
        ({"contact": {"threshold": 3.0}}, "contact.threshold"),
        ({"vehicle": {"mass": -1.0}}, "vehicle.mass"),
        ({"search": {"no_such_key": 1}}, "no_such_key"),
    ],
)
def test_bad_config_raises_value_error_naming_the_field_as_the_cli(cli, tmp_path, config, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")) as e:
        aeroscrew.fly(config=config)
    # The same file through the CLI: the same message after the file name.
    table, values = next(iter(config.items()))
    key, value = next(iter(values.items()))
    toml = tmp_path / "bad.toml"
    toml.write_text(f"[{table}]\n{key} = {json.dumps(value)}\n")
    out = cli("fly", "--config", toml, check=False)
    assert out.returncode == 2
    with pytest.raises(ValueError) as from_file:
        aeroscrew.fly(config=toml)
    assert out.stderr.strip() == f"error: {from_file.value}"
    assert str(e.value).split(": ", 1)[1] == str(from_file.value).split(": ", 1)[1]


@pytest.mark.parametrize(
    "call, needle",
    [
        (lambda: aeroscrew.fly(hole=(0.5, 0.0)), "--hole"),
        (lambda: aeroscrew.fly(hole=(float("nan"), 0.0)), "hole"),
        (lambda: aeroscrew.fly(hole=(1.0,)), "hole"),
        (lambda: aeroscrew.fly(fault="no_such_fault"), "mocap_gap_2s"),
        (lambda: aeroscrew.fly(seed=-1), "seed"),
        (lambda: aeroscrew.fly(config="/no/such/file.toml"), "cannot read"),
        (lambda: aeroscrew.fly(config={"vehicle": {"mass": None}}), "null"),
        (lambda: aeroscrew.campaign(0, 1), "flights"),
        (lambda: aeroscrew.campaign(2, 1, scenario="nope"), "standard, corner"),
        (lambda: aeroscrew.campaign(2, 1, threads=0), "threads"),
        (lambda: aeroscrew.campaign(2, 1, shard="2/2"), "shard"),
        (lambda: aeroscrew.campaign(aeroscrew.MAX_FLIGHTS + 1, 1), "flights"),
        (lambda: aeroscrew.fly(config={"vehicle": 5.0}), "vehicle"),
    ],
)
def test_bad_input_raises_value_error(call, needle):
    with pytest.raises(ValueError, match=needle):
        call()


def test_the_gil_is_released_while_rust_flies():
    ticks = 0
    done = threading.Event()

    def fly():
        aeroscrew.campaign(4, 2, threads=1)
        done.set()

    t = threading.Thread(target=fly)
    t.start()
    while not done.is_set():
        ticks += 1
        time.sleep(0.001)
    t.join()
    # Held GIL: the loop above could not run at all while the flights were flown.
    assert ticks > 20


def test_ctrl_c_interrupts_a_long_campaign():
    script = textwrap.dedent(
        """
        import signal, sys, time, aeroscrew
        # Python's own Ctrl-C handler, whatever the test runner inherited: a job started in the
        # background of a non-interactive shell has SIGINT ignored, and Python then installs no
        # handler at all (seen once in CI: the child ran on, ignoring the signal).
        signal.signal(signal.SIGINT, signal.default_int_handler)
        print("start", flush=True)
        try:
            aeroscrew.campaign(100000, 1, threads=1)
        except KeyboardInterrupt:
            print("interrupted", flush=True)
            sys.exit(0)
        sys.exit(3)
        """
    )
    p = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "start"
    time.sleep(1.0)
    t0 = time.monotonic()
    p.send_signal(signal.SIGINT)
    out, _ = p.communicate(timeout=60)
    assert p.returncode == 0, out
    assert "interrupted" in out
    assert time.monotonic() - t0 < 30


def test_campaign_out_that_cannot_be_written_raises_os_error(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    with pytest.raises(OSError, match="cannot write"):
        aeroscrew.campaign(1, 1, out=blocker / "run")
    assert not (blocker.parent / "run").exists()
