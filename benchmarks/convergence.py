"""Outcome convergence of the paper's 1716-case DRFT sweep.

Default settings (each trajectory stopped once its outcome is certain) against a reference
with 10x tighter tolerances run to the trajectories' ends; prints the agreement and every
differing case with its margin to the nearest classifier threshold.

    python benchmarks/convergence.py [--factor 10]
"""

from __future__ import annotations

import argparse
import platform
import time

import drft


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--factor", type=float, default=10.0)
    args = p.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {platform.platform()}")
    cohesions = [drft.tensile_strength_fit(g) for g in drft.PAPER_GAMMA_S]
    t0 = time.perf_counter()
    rep = drft.sweep_convergence(cohesions=cohesions, factor=args.factor)
    print(f"{rep['cases']} cases in {time.perf_counter() - t0:.0f} s; classifier {drft.CLASSIFIER_VERSION}")
    print(
        f"outcome agreement with the reference (tolerances / {args.factor:g}, full length): "
        f"{100 * rep['agreement']:.2f} % ({len(rep['differing'])} differ)"
    )
    for row in rep["differing"]:
        print(
            f"  g {row['g']:g} Fr {row['froude']:.2f} {row['angle_deg']:g} deg c {row['cohesion']:.4g} Pa: "
            f"{row['outcome']} (default) vs {row['reference']} (reference); margin {row['margin']:.2e} a "
            f"(default {row['margin_default']:.2e} a)"
        )
    ref = rep["reference"]
    print("reference statuses:", {s: int((ref.status == s).sum()) for s in set(ref.status)})
    print("outcomes:", {o: int((rep["result"].outcome == o).sum()) for o in drft.OUTCOMES})


if __name__ == "__main__":
    main()
