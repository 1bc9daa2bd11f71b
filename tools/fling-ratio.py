#!/usr/bin/env python3
"""Success of a randomized campaign against the fling of the tip across the bore.

    tools/fling-ratio.py FLIGHTS.csv [--mass 5.25] [--lever 0.65] [--inertia 0.18,0.32]

Over the bore the sliding tip loses its support and the friction `mu_k N` the body was pushing
against; that push, on the tip's lateral effective mass `m_eff = 1 / (1/m + l^2 / I)` (the body's
mass m, its inertia I about the axis the lateral motion turns it about, the shaft's lever l from
the centre of mass to the tip), flings the tip across the bore by `b = mu_k h m / m_eff` while
the normal push sinks it the catch depth h (whatever the push). The tip is caught only if it
crosses less than the chord it is offered, at most the bore's play `2 c` (c the clearance). This
script bins the flights of a campaign by `b / (2 c)`, with `m / m_eff` averaged over the two
lateral directions (about body z and body y), and prints the success in each bin. The flights
must have drawn `wall.mu_kinetic`, `wall.catch_depth` and `wall.hole_clearance`
(`configs/randomize.toml`); the defaults are the default vehicle's (`aeroscrew config --defaults`:
`vehicle.mass`, `vehicle.p_bt`, `vehicle.inertia`).
"""

import argparse
import csv
import sys

BINS = [(0.0, 0.25), (0.25, 0.4), (0.4, 0.55), (0.55, 0.7), (0.7, 1.0), (1.0, float("inf"))]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("flights")
    p.add_argument("--mass", type=float, default=5.25)
    p.add_argument("--lever", type=float, default=0.65)
    p.add_argument("--inertia", default="0.18,0.32", help="I_yy,I_zz in kg m^2")
    a = p.parse_args()
    iyy, izz = (float(x) for x in a.inertia.split(","))
    if not (a.mass > 0 and a.lever >= 0 and iyy > 0 and izz > 0):
        print("error: mass and inertias must be positive, the lever not negative", file=sys.stderr)
        return 2
    ratio = a.mass * 0.5 * sum(1.0 / a.mass + a.lever**2 / i for i in (iyy, izz))
    try:
        rows = list(csv.DictReader(open(a.flights, newline="")))
    except OSError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    need = ("wall.mu_kinetic", "wall.catch_depth", "wall.hole_clearance", "outcome")
    if not rows or any(k not in rows[0] for k in need):
        print(f"error: {a.flights} lacks one of the columns {', '.join(need)}", file=sys.stderr)
        return 2
    counts = [[0, 0] for _ in BINS]
    for r in rows:
        mu, h, c = (float(r[k]) for k in need[:3])
        x = mu * h * ratio / (2.0 * c)
        for k, (lo, hi) in enumerate(BINS):
            if lo <= x < hi:
                counts[k][0] += 1
                counts[k][1] += r["outcome"] == "success"
    print(f"m / m_eff = {ratio:.2f}; {len(rows)} flights")
    print("  b / (2 c)    flights   success")
    for (lo, hi), (n, s) in zip(BINS, counts):
        rate = f"{100.0 * s / n:6.1f} %" if n else "      -"
        print(f"  {lo:4.2f}-{hi:<5.2f}  {n:8d}  {rate}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
