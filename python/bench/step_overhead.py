"""The cost of stepping through Python.

1. `Simulation.step(1)` on 10 balls: microseconds per call (median of 5 batches).
2. `step(1000)` on the 50,000-ball benchmark packing (the LIGGGHTS model: kn = 1e6 N/m,
   friction 0.5, dt = 1e-7 s, six walls) from Python and from the Rust engine alone
   (examples/step_state.rs, same state file, same thread count), in interleaved rounds;
   prints each round, the medians and their ratio.

    python python/bench/step_overhead.py PACKING.txt.gz [--rounds 5] [--threads 2]
"""

import argparse
import gzip
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

import sanding

REPO = Path(__file__).resolve().parents[2]


def small_overhead() -> float:
    sim = sanding.Simulation(seed=1, threads=1)
    sim.add_balls(np.array([(i * 2.1e-3, 0.0, 0.0) for i in range(10)]), np.full(10, 1e-3))
    sim.update_timestep()
    sim.step(10)
    per = []
    for _ in range(5):
        n = 20000
        t = time.perf_counter()
        for _ in range(n):
            sim.step(1)
        per.append((time.perf_counter() - t) / n * 1e6)
    return statistics.median(per)


def packing_state(path: Path, out: Path, threads: int) -> int:
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt") as f:
        data = np.loadtxt(f, comments="#")
    pos, radii = data[:, :3], data[:, 3]
    sim = sanding.Simulation(seed=1, threads=threads)
    sim.add_balls(pos, radii, density=2650.0, friction=0.5, kn=1e6, ks=0.5e6)
    lo = (pos - radii[:, None]).min(axis=0)
    hi = (pos + radii[:, None]).max(axis=0)
    for a in range(3):
        e = np.eye(3)[a]
        area = float(np.prod(np.delete(hi - lo, a)))
        sim.add_plane_wall(lo[a] * e, e, kn=1e6, area=area)
        sim.add_plane_wall(hi[a] * e, -e, kn=1e6, area=area)
    sim.reorder_spatially()
    sim.set_timestep(1e-7)
    sim.step(500)  # the same warm-up for both sides
    sim.save(out)
    return len(sim)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("packing", type=Path)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--exe", type=Path, default=REPO / "target/release/examples/step_state")
    a = ap.parse_args()

    print(f"step(1) on 10 balls: {small_overhead():.1f} µs per call (median of 5 × 20,000)")
    with tempfile.TemporaryDirectory() as d:
        state = Path(d) / "start.state"
        n = packing_state(a.packing, state, a.threads)
        py_s, rust_s = [], []
        for r in range(a.rounds):
            sim = sanding.Simulation.load(state, threads=a.threads)
            t = time.perf_counter()
            sim.step(a.steps)
            py_s.append(time.perf_counter() - t)
            out = subprocess.run(
                [str(a.exe), str(state), str(a.steps), str(Path(d) / "rust.state")],
                check=True, capture_output=True, text=True,
                env={"RAYON_NUM_THREADS": str(a.threads)},
            )
            rust_s.append(float(out.stdout.strip()))
            print(f"round {r + 1}: python {py_s[-1]:.3f} s, rust {rust_s[-1]:.3f} s")
        mp, mr = statistics.median(py_s), statistics.median(rust_s)
        print(
            f"{n} balls, {a.steps} steps, {a.threads} threads: median python {mp:.3f} s, "
            f"rust {mr:.3f} s, ratio {mp / mr:.3f} "
            f"({n * a.steps / mp:.3g} vs {n * a.steps / mr:.3g} particle-steps/s)"
        )


if __name__ == "__main__":
    main()
