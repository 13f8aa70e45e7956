"""Quick start: run the demo scenario from Python and plot the produced sand against time.

    python examples/python/quickstart.py [--out runs/demo-py] [--threads N]

Writes the run folder (as `sanding run --preset demo` does) and sand_vs_time.png in it.
"""

import argparse
import os

import matplotlib

matplotlib.use(os.environ.get("MPLBACKEND", "Agg"))
import matplotlib.pyplot as plt  # noqa: E402

import sanding  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/demo-py")
    ap.add_argument("--threads", type=int, default=None)
    args = ap.parse_args()

    scn = sanding.preset("demo")
    print(scn)
    run = sanding.run(scn, out=args.out, threads=args.threads)
    s = run.series  # a DataFrame with pandas, else a dict of numpy arrays
    t0 = run.summary["flow_start_time_s"]

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot((s["time_s"] - t0) * 1e3, s["produced_mass_g"], marker="o")
    ax.set_xlabel("time since the flow began (ms)")
    ax.set_ylabel("produced sand (g)")
    ax.set_title(f"{run.summary['name']}: {run.summary['produced_mass_g']:.3f} g of sand")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    png = run.path / "sand_vs_time.png"
    fig.savefig(png, dpi=120)
    print(f"produced {run.summary['produced_mass_g']:.4f} g; wrote {png}")


if __name__ == "__main__":
    main()
