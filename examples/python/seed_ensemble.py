"""A seed ensemble of the demo, run concurrently from Python.

Each seed is one run with its own thread pool and its own stop token, in a thread of a
`concurrent.futures` pool (the runs release the GIL); the produced sand of every seed is
then plotted against time, with the ensemble's mean and spread of the final mass.

    python examples/python/seed_ensemble.py [--scenario demo|FILE] [--seeds 4] [--workers 2]
"""

import argparse
import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import matplotlib

matplotlib.use(os.environ.get("MPLBACKEND", "Agg"))
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import sanding  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="demo", help="a preset name or a TOML file")
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--workers", type=int, default=2, help="runs at a time")
    ap.add_argument("--out", default="runs/ensemble-py")
    args = ap.parse_args()

    base = sanding.preset(args.scenario) if args.scenario in dict(sanding.presets()) \
        else sanding.Scenario.from_toml(Path(args.scenario))
    threads = max(1, (os.cpu_count() or 1) // args.workers)

    def one(seed: int) -> sanding.Run:
        scn = base.copy()
        scn["run.seed"] = seed
        return sanding.run(scn, out=Path(args.out) / f"seed={seed}", threads=threads, progress=False)

    with ThreadPoolExecutor(max_workers=args.workers) as pool:
        runs = list(pool.map(one, range(1, args.seeds + 1)))

    fig, ax = plt.subplots(figsize=(6, 4))
    finals = []
    for seed, run in enumerate(runs, start=1):
        s = run.series
        t0 = run.summary["flow_start_time_s"]
        ax.plot((np.asarray(s["time_s"]) - t0) * 1e3, s["produced_mass_g"], label=f"seed {seed}")
        finals.append(run.summary["produced_mass_g"])
    mean, sd = np.mean(finals), np.std(finals, ddof=1) if len(finals) > 1 else 0.0
    ax.set_xlabel("time since the flow began (ms)")
    ax.set_ylabel("produced sand (g)")
    ax.set_title(f"{base['run.name']}: {len(runs)} seeds, final {mean:.3f} ± {sd:.3f} g")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    png = Path(args.out) / "ensemble.png"
    fig.savefig(png, dpi=120)
    for seed, m in enumerate(finals, start=1):
        print(f"seed {seed}: {m:.4f} g")
    print(f"wrote {png}")


if __name__ == "__main__":
    main()
