"""Benchmark: the paper's 1716-case sweep over parameter draws (probabilistic maps).

`drft.sweep_draws` runs every case of the paper's grid (3 gravities x 4 cohesions x 13
speeds x 11 angles) once per draw of the medium (zeta, lambda and the cohesion spread
log-normally by `--spread`), all in one vmapped batch on the refilling solver that
`drft.sweep` uses, each trajectory stopped once its outcome is certain; its time includes
the nominal sweep it runs first. The plain sweep (`drft.sweep`, stopped once decided) is
the baseline, timed in the same process. Both are warm: the plain sweep's second call;
the draws after a warm-up batch of the same shape whose rows start at rest (one step
each), so the compilation is not timed and the warm-up costs no integration. Prints
trajectories per second of each (median of `--repeat` timed runs), their ratio, the draws'
wall time and CPU time (CPU time over `DRFT_THREADS` estimates the wall time on unshared
cores, less sensitive to other jobs than the wall time), the load average before and after,
and the fraction of cases whose outcome varies between draws.

    python benchmarks/draws.py [--draws 64] [--spread 0.1] [--seed 0] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import numpy as np

import drft


def _timed(fn, repeat: int):
    """Median wall time [s], median CPU time of the process [s] (all threads), last result."""
    times, cpus, out = [], [], None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        times.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return statistics.median(times), statistics.median(cpus), out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--draws", type=int, default=64, help="parameter draws per case (default 64)")
    p.add_argument(
        "--spread", type=float, default=0.1, help="log-normal spread of each parameter (default 0.1)"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--repeat", type=int, default=3, help="timed runs of each, the median reported (default 3)"
    )
    args = p.parse_args()
    print(
        f"machine: {platform.processor() or platform.machine()}, {platform.platform()}, {os.cpu_count()} cores; "
        f"load average {os.getloadavg()[0]:.1f} at start"
    )
    cohesions = [drft.tensile_strength_fit(g) for g in drft.PAPER_GAMMA_S]
    res = drft.sweep(cohesions=cohesions)  # compiles
    plain, plain_cpu, res = _timed(lambda: drft.sweep(cohesions=cohesions), args.repeat)
    n = len(res.outcome)
    # Warm-up of the draws' batch shape: rows at rest below the surface end at the first step.
    rest = np.zeros((args.draws * n, drft.N_STATE))
    rest[:, drft.STATE.z] = 0.5
    ones = np.ones(len(rest))
    drft.simulate_batch(
        rest, drft.Coefficients(ones, ones, ones), stop_when_decided=True, samples=False, chunk=32
    )
    spread = {"zeta": args.spread, "lam": args.spread, "cohesion": args.spread}
    draws, draws_cpu, out = _timed(
        lambda: drft.sweep_draws(args.draws, spread=spread, seed=args.seed, cohesions=cohesions), args.repeat
    )
    varies = float(np.mean(np.max(out.probability, axis=1) < 1.0))
    total = args.draws * n
    rate_plain, rate_draws = n / plain, total / draws
    print(
        f"plain sweep: {n} trajectories in {plain:.2f} s warm ({rate_plain:.0f} trajectories/s), "
        f"{plain_cpu:.2f} CPU-s"
    )
    print(
        f"draws: {args.draws} x {n} = {total} trajectories in {draws:.1f} s warm "
        f"({rate_draws:.0f} trajectories/s); ratio draws/plain {rate_draws / rate_plain:.2f}"
    )
    # The batch splits into DRFT_THREADS parts of equal work: CPU time over them is about
    # the wall time of cores no other job shares (other jobs still cost some cache).
    threads = drft._simulate._POOL_THREADS
    print(
        f"draws CPU time {draws_cpu:.1f} CPU-s ({1e3 * draws_cpu / total:.2f} ms per trajectory): "
        f"{draws_cpu / threads:.1f} s on {threads} unshared cores; load average {os.getloadavg()[0]:.1f} at the end"
    )
    print(f"cases whose outcome varies between draws (spread {args.spread:g}): {varies:.2f}")


if __name__ == "__main__":
    main()
