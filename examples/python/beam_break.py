"""A custom experiment on the engine: three-point bending of a bonded beam.

A beam of two rows of bonded balls rests on two fixed cylinders; a third cylinder above
mid-span grows (a wall moving at a set speed into the beam) until the bonds break. Plots
the indenter's force against its travel, and the beam with its broken bonds.

    python examples/python/beam_break.py [--out beam.png] [--steps 40000]
"""

import argparse
import os

import matplotlib

matplotlib.use(os.environ.get("MPLBACKEND", "Agg"))
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import sanding  # noqa: E402

R = 1e-3  # ball radius (m)


def beam(n: int = 30) -> np.ndarray:
    """Two rows of touching balls in a hexagonal stack, along x, centred on x = 0."""
    bottom = [((i - (n - 1) / 2) * 2 * R, 0.0, 0.0) for i in range(n)]
    top = [((i - (n - 2) / 2) * 2 * R, np.sqrt(3) * R, 0.0) for i in range(n - 1)]
    return np.array(bottom + top)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="beam.png")
    ap.add_argument("--steps", type=int, default=40000)
    args = ap.parse_args()

    sim = sanding.Simulation(seed=1, threads=1)
    pos = beam()
    sim.add_balls(pos, np.full(len(pos), R), friction=0.5)
    bonded = sim.bond_contacts(1.0, gap_tolerance=1e-6, tensile_strength=20e6, shear_strength=40e6)
    half = pos[:, 0].max() - 2 * R
    rs = 3 * R  # support and indenter radius
    for x in (-half, half):
        sim.add_cylinder_wall(rs, axis=(x, -R - rs), inside=False, kn=1e8)
    top = pos[:, 1].max() + R
    speed = 0.05  # m/s: slow against the beam's wave speed, so the loading is near-static
    indenter = sim.add_cylinder_wall(rs, axis=(0.0, top + rs), inside=False, kn=1e8, velocity=speed)
    sim.update_timestep()
    print(sim, f"({bonded} bonds)")

    travel, force, broken = [], [], []
    every = 200
    for _ in range(args.steps // every):
        sim.step(every)
        w = sim.walls()[indenter]
        travel.append(w["radius"] - rs)
        force.append(w["normal_force"])
        broken.append(sum(sim.broken))
    print(f"{sum(sim.broken)} bonds broken (tension, shear = {sim.broken}) after {sim.steps} steps")

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5), gridspec_kw={"height_ratios": [3, 1]})
    a1.plot(np.array(travel) * 1e6, force, label="indenter force")
    a1.set_xlabel("indenter travel (µm)")
    a1.set_ylabel("force (N)")
    a1b = a1.twinx()
    a1b.plot(np.array(travel) * 1e6, broken, color="tab:red", label="bonds broken")
    a1b.set_ylabel("bonds broken", color="tab:red")
    a1.set_title("three-point bending of a bonded beam")
    p = sim.positions
    a2.scatter(p[:, 0] * 1e3, p[:, 1] * 1e3, s=18, color="0.6")
    b = sim.bonds()
    for ia, ib, ok in zip(b["a"], b["b"], b["intact"]):
        if ok:
            a2.plot(p[[ia, ib], 0] * 1e3, p[[ia, ib], 1] * 1e3, color="tab:blue", lw=1)
    br = sim.breaks()
    a2.scatter(br["x_mm"], br["y_mm"], marker="x", color="tab:red", label="breaks")
    a2.set_aspect("equal")
    a2.set_xlabel("x (mm)")
    a2.set_ylabel("y (mm)")
    a2.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
