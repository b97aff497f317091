"""Benchmark: start-up of the command line, `drft simulate` in fresh processes.

Runs `python -m analysis._entry simulate --gravity earth --speed 2 --angle 30` (what the
`drft` script runs) in fresh processes with an empty solver cache: the first run (cold:
traces, exports and compiles the solver) separately, then the median of the following
runs (warm: the exported solver and its compiled code come from the caches). Also times
the bare imports, and, as the baseline, the same command without the export cache.
Prints the machine.

    python benchmarks/startup.py [--runs 5]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time

CMD = [
    sys.executable,
    "-m",
    "analysis._entry",
    "simulate",
    "--gravity",
    "earth",
    "--speed",
    "2",
    "--angle",
    "30",
]


def wall(cmd, env) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", type=int, default=5)
    args = p.parse_args()
    print(
        f"machine: {platform.processor() or platform.machine()}, {platform.platform()}, {os.cpu_count()} cores"
    )
    with tempfile.TemporaryDirectory() as tmp:
        env = {
            **os.environ,
            "DRFT_EXPORT_CACHE": os.path.join(tmp, "export"),
            "DRFT_JAX_CACHE": os.path.join(tmp, "jax"),
        }
        cold = wall(CMD, env)
        warm = [wall(CMD, env) for _ in range(args.runs)]
        imports = [wall([sys.executable, "-c", "import analysis.cli, drft"], env) for _ in range(args.runs)]
        # Baseline: persistent compilation cache only (the solver is traced in every process).
        base_env = {**env, "DRFT_EXPORT_CACHE": ""}
        wall(CMD, base_env)
        base = [wall(CMD, base_env) for _ in range(args.runs)]
    med, base_med = statistics.median(warm), statistics.median(base)
    print(
        f"drft simulate: cold {cold:.2f} s (empty caches); warm median {med:.2f} s of {args.runs} "
        f"({', '.join(f'{w:.2f}' for w in warm)})"
    )
    print(f"imports (analysis.cli, drft): median {statistics.median(imports):.2f} s")
    print(f"baseline, compilation cache only: median {base_med:.2f} s; speed-up {base_med / med:.2f}x")
    print(f"target on the 2-core box: warm <= 2.5 s ({'met' if med <= 2.5 else 'NOT met'})")


if __name__ == "__main__":
    main()
