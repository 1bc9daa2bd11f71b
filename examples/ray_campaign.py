"""A campaign as Ray tasks: one task per shard (`aeroscrew.campaign(..., shard="K/N")`), the
shards' files brought back to the driver and joined with `aeroscrew.merge` into the
`flights.csv` and `summary.json` that `aeroscrew campaign` writes on one machine (the CSV byte for
byte; the summary but for its wall-clock rates).

    pip install ./crates/py ray
    python examples/ray_campaign.py --flights 1000 --seed 1 --shards 8 --out runs/ray-1
    # on a cluster (every node with the aeroscrew package installed):
    python examples/ray_campaign.py --address auto --flights 100000 --shards 64 --cpus-per-shard 4 --out runs/big

The shards' files travel through Ray's object store, so the nodes need no shared file system. A
configuration file is read on the driver and sent to the tasks as a dict of its tables.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import tempfile
import tomllib

import ray

import aeroscrew

FILES = ("flights.csv", "summary.json", "shard.json")


@ray.remote
def fly_shard(flights: int, seed: int, shard: str, config, scenario: str, threads: int) -> dict:
    """Fly one shard on this node; return its three files' bytes."""
    with tempfile.TemporaryDirectory() as d:
        aeroscrew.campaign(
            flights, seed, config=config, scenario=scenario, threads=threads, shard=shard, out=d
        )
        return {name: pathlib.Path(d, name).read_bytes() for name in FILES}


def run(args: argparse.Namespace) -> dict:
    config = None
    if args.config:
        with open(args.config, "rb") as f:
            config = tomllib.load(f)
    if args.address:
        ray.init(address=args.address)
    else:
        ray.init(num_cpus=args.num_cpus, include_dashboard=False)
    try:
        n = args.shards
        refs = [
            fly_shard.options(num_cpus=args.cpus_per_shard).remote(
                args.flights, args.seed, f"{k}/{n}", config, args.scenario, args.cpus_per_shard
            )
            for k in range(n)
        ]
        out = pathlib.Path(args.out)
        dirs = []
        for k, files in enumerate(ray.get(refs)):
            d = out / "shards" / f"shard-{k}-of-{n}"
            d.mkdir(parents=True, exist_ok=True)
            for name, data in files.items():
                (d / name).write_bytes(data)
            dirs.append(d)
        return aeroscrew.merge(dirs, out)
    finally:
        ray.shutdown()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--flights", type=int, default=100)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--shards", type=int, default=4, help="Ray tasks (N of --shard K/N)")
    p.add_argument("--cpus-per-shard", type=int, default=1, help="threads of each task")
    p.add_argument("--scenario", default="standard", choices=["standard", "corner"])
    p.add_argument("--config", help="TOML configuration (read here, sent to the tasks)")
    p.add_argument("--address", help="a Ray cluster's address (`auto` on a cluster node)")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of a local Ray instance")
    p.add_argument("--out", required=True, help="output directory (flights.csv, summary.json)")
    p.add_argument("--json", action="store_true", help="print the merged summary as JSON")
    args = p.parse_args()
    summary = run(args)
    if args.json:
        print(json.dumps(summary))
    else:
        print(
            f"{summary['flights']} flights in {args.shards} Ray tasks, success rate "
            f"{100 * summary['success_rate']:.1f} %; written to {pathlib.Path(args.out) / 'flights.csv'}"
        )


if __name__ == "__main__":
    main()
