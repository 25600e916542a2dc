"""The force loop across delay: stability and the stiffness the hand feels, per round trip.

    python bench/bench_kinesthetic.py [--seconds 3] [--plots docs/kinesthetic] [--hand relaxed|firm]

Simulated time (integrations/delay_loop.py): the simulated Omega.7 and hand push into the
cell's floor at 5 cm/s and hold, through 0, 10, 25, 50, 100 and 200 ms of round trip with
±20 % order-preserving jitter and 1 % loss each way. For each round trip, passivity off (run
as `observer`, which acts as off and measures what off injects) and `controller`, with the
walls in the cell's replies only and with the walls rendered at the handle. Prints one table
row per case: peak-to-peak of the handle from 0.5 s into the hold, the observer's peak energy,
the largest force commanded, ΔF/Δx while pressing in and F/depth while holding. With
--plots, one PNG per round trip (position and force over time, off vs controller).
"""

from __future__ import annotations

import argparse
import pathlib
import platform
import time

from grasplook.integrations.delay_loop import run_floor
from grasplook.integrations.sim_device import HandParams

RTTS_S = (0.0, 0.010, 0.025, 0.050, 0.100, 0.200)


def plot(path: pathlib.Path, rtt_s: float, runs: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_z, ax_f) = plt.subplots(2, 1, figsize=(7, 4.5), sharex=True)
    for label, run in runs.items():
        ax_z.plot(run.t_s, [z * 1000 for z in run.z_m], label=label, linewidth=1)
        ax_f.plot(run.t_s, run.fz_n, label=label, linewidth=1)
    surface = next(iter(runs.values())).surface_z_m * 1000
    ax_z.axhline(surface, color="grey", linestyle=":", linewidth=1, label="floor")
    ax_z.set_ylabel("handle z (mm)")
    ax_f.set_ylabel("force z (N)")
    ax_f.set_xlabel("time (s)")
    ax_z.set_title(f"push into the floor, {rtt_s * 1000:.0f} ms round trip (±20 %, 1 % loss), relaxed hand")
    ax_z.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--hand", choices=("relaxed", "firm"), default="relaxed")
    ap.add_argument("--plots", default=None, metavar="DIR", help="write one PNG per round trip here")
    args = ap.parse_args()
    hand = HandParams.firm() if args.hand == "firm" else HandParams.relaxed()
    print(f"# {platform.node()} {time.strftime('%Y-%m-%d')}; hand {args.hand} ({hand.stiffness_n_m:.0f} N/m, "
          f"{hand.damping_n_s_m:.0f} N·s/m); wall 300 N/m, 2 N·s/m, 8 N cap; {args.seconds:.0f} s simulated")
    print("| round trip | passivity | walls | p2p after 0.5 s (mm) | peak energy (mJ) | max force (N) "
          "| ΔF/Δx pressing (N/m) | F/depth holding (N/m) |")
    print("|---|---|---|---|---|---|---|---|")
    started = time.perf_counter()
    for rtt_s in RTTS_S:
        runs = {}
        for walls in ("in replies", "at the handle"):
            for mode in ("observer", "controller"):
                run = run_floor(rtt_s, passivity=mode, local_walls=walls != "in replies", hand=hand,
                                seconds=args.seconds, jitter=0.2, loss=0.01)
                name = "off" if mode == "observer" else "controller"
                runs[f"{name}, walls {walls}"] = run
                print(f"| {rtt_s * 1000:.0f} ms | {name} | {walls} | {run.peak_to_peak_m(0.5) * 1000:.2f} "
                      f"| {run.peak_energy_j * 1000:.2f} | {run.max_force_n:.2f} | {run.stiffness_n_m():.0f} "
                      f"| {run.hold_stiffness_n_m():.0f} |", flush=True)
        if args.plots:
            out = pathlib.Path(args.plots)
            out.mkdir(parents=True, exist_ok=True)
            plot(out / f"floor-{rtt_s * 1000:.0f}ms.png", rtt_s,
                 {k: v for k, v in runs.items() if "replies" in k or k.startswith("controller")})
    print(f"# {len(RTTS_S) * 4} runs in {time.perf_counter() - started:.1f} s")


if __name__ == "__main__":
    main()
