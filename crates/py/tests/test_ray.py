"""examples/ray_campaign.py on a local Ray instance gives the single-machine campaign's files."""

import json
import subprocess
import sys

from conftest import REPO


def test_ray_example_equals_the_single_machine_campaign(cli, tmp_path):
    cli("campaign", "--flights", 6, "--seed", 7, "--out", tmp_path / "one")
    out = subprocess.run(
        [
            sys.executable,
            str(REPO / "examples" / "ray_campaign.py"),
            "--flights", "6", "--seed", "7", "--shards", "3", "--num-cpus", "2",
            "--out", str(tmp_path / "ray"), "--json",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["flights"] == 6
    one = (tmp_path / "one" / "flights.csv").read_bytes()
    assert (tmp_path / "ray" / "flights.csv").read_bytes() == one
    want = json.loads((tmp_path / "one" / "summary.json").read_text())
    got = json.loads((tmp_path / "ray" / "summary.json").read_text())
    for d in (want, got):
        del d["flights_per_second"], d["realtime_factor"]
    assert got == want
