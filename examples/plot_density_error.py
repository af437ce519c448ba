"""Runs a scene from Python and plots the measured average density error per frame.

    pip install ./crates/iisph-py matplotlib
    python examples/plot_density_error.py [SCENE] [FRAMES] [--backend rayon] [--out density_error.png]
"""

import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

import iisph


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", nargs="?", default="breaking_dam")
    ap.add_argument("frames", nargs="?", type=int, default=100)
    ap.add_argument("--backend", default="auto", choices=["auto", "seq", "rayon", "gpu"])
    ap.add_argument("--scale", type=float, default=0.55, help="simulation.scale (0.55: about 3 700 particles)")
    ap.add_argument("--out", default="density_error.png")
    args = ap.parse_args()

    sim = iisph.Simulation(args.scene, backend=args.backend, overrides={"simulation.scale": args.scale})
    times, avg, worst, eta = [], [], [], None
    for _ in range(args.frames):
        sim.step(1)
        s = sim.stats
        times.append(s["time"])
        avg.append(100 * s["avg_density_error"])
        worst.append(100 * s["max_density_error"])
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(times, avg, label="average (measured)")
    ax.plot(times, worst, label="largest particle", alpha=0.6)
    ax.set_yscale("log")
    ax.set_xlabel("simulated time (s)")
    ax.set_ylabel("density error (%)")
    ax.set_title(f"{sim.scene}: {sim.fluid_count} particles, backend {sim.backend}")
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"{args.out}: {args.frames} frames, worst average {max(avg):.3f} %")


if __name__ == "__main__":
    main()
