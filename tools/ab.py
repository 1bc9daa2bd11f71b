#!/usr/bin/env python3
"""Time whole processes of several binaries, alternating them, in the same minutes.

    python3 tools/ab.py BIN_A,BIN_B[,...] RUNS ARGS...

Runs each binary RUNS times with ARGS (output discarded), in turn, the order reversed every
other round so that neither always runs first, and prints each binary's median, tenth and
ninetieth percentile of the wall time. On a machine whose speed moves from minute to minute
only figures from one such run compare.
"""
import statistics
import subprocess
import sys
import time


def main() -> None:
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    bins = sys.argv[1].split(",")
    runs = int(sys.argv[2])
    args = sys.argv[3:]
    times = {b: [] for b in bins}
    for i in range(runs):
        for b in bins if i % 2 == 0 else bins[::-1]:
            t0 = time.perf_counter()
            subprocess.run([b, *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
            times[b].append(time.perf_counter() - t0)
    for b in bins:
        x = sorted(times[b])
        q = lambda p: x[min(len(x) - 1, int(p * len(x)))]
        print(f"{b}: median {statistics.median(x):.4f} s  p10 {q(0.1):.4f} s  p90 {q(0.9):.4f} s  runs {len(x)}")


if __name__ == "__main__":
    main()
