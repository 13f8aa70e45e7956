#!/usr/bin/env python3
"""The scaling estimate of docs/performance.md: 10^7 balls on 16 to 256 MPI ranks, built
from the costs measured on this project's machine (docs/mpi-measured.jsonl, lines of
`sanding bench --json`) and an assumed network. An extrapolation, not a measurement.

    python3 docs/mpi_scaling.py [docs/mpi-measured.jsonl]
    python3 docs/mpi_scaling.py --rounds docs/mpi-rounds.jsonl   # docs/mpi.md's medians

Model of one step on P ranks, one core each, N/P balls per rank in cubic regions:
    t(P) = n t_ball + g t_ghost + m latency + b / bandwidth
  n        owned balls per rank, N / P
  t_ball   core-seconds per ball-step, measured (one process, CPU time per step / balls)
  g        ghosts per rank: the balls within the shell w around a cube holding n balls,
           (L + 2w)^3 - L^3 in mean ball spacings (L = n^(1/3)), w and the density measured
  t_ghost  the work a ghost adds: its share of pairs computed twice (half its pairs, at the
           measured cost per listed pair of the contact and bond stages) and its 72 bytes
           sent per step
  m        messages per step: two all-reduces (log2 P rounds each) and the ghost exchange,
           which today's all-to-all sends to every rank (P - 1)
  b        bytes per step: 72 per ghost
Efficiency E(P) = n t_ball / t(P). Rebuilds (migration, every 30-40 steps) are left out of
the model; the second table adds today's measured domain overhead: how much slower per
ball-step the 2-rank run went than the one-process run (rebuild re-assembly, waiting).
"""
import json
import math
import sys

# Assumed network: an InfiniBand HDR-class cluster (stated in docs/performance.md).
LATENCY_S = 2e-6
BANDWIDTH = 12.5e9  # bytes/s
N_BALLS = 1e7
RANKS = [16, 32, 64, 128, 256]
GHOST_BYTES = 72  # position, velocity and spin, 9 f64


def load(path):
    cases = [json.loads(l) for l in open(path) if l.startswith("{")]
    one = [c for c in cases if "ranks" not in c and c["case"] == "bonded"]
    two = [c for c in cases if c.get("ranks") == 2 and c["case"] == "bonded"]
    if not one or not two:
        sys.exit(f"{path}: needs a bonded case of one process and one of 2 ranks")
    return one[0], two[0]


RUNS = [
    ("old", "default build of e9407a1, 2 threads"),
    ("new", "default build of b6c5e7b, 2 threads"),
    ("mpi1x2", "`mpirun --bind-to none -np 1`, 2 threads"),
    ("mpi2x1", "`mpirun -np 2`, 1 thread each"),
    ("liggghts", "LIGGGHTS, `mpirun -np 2`"),
]


def rounds(path):
    """The medians table of docs/mpi.md from the interleaved rounds."""
    import statistics

    rows = [json.loads(l) for l in open(path) if l.startswith("{")]

    def med(build, case, key):
        v = [r[key] for r in rows if r["build"] == build and r.get("case", "linear") == case
             and r.get(key) is not None]
        return statistics.median(v) if v else None

    def fmt(x, spec):
        return "—" if x is None else format(x, spec)

    print("| run | linear, particle-steps/s | bonded | CPU s per step, linear / bonded |")
    print("|---|---|---|---|")
    for build, label in RUNS:
        lin, bon = med(build, "linear", "particle_steps_per_s"), med(build, "bonded", "particle_steps_per_s")
        cl, cb = med(build, "linear", "cpu_seconds_per_step"), med(build, "bonded", "cpu_seconds_per_step")
        cpu = "—" if cl is None else f"{cl:.4f} / {cb:.4f}"
        print(f"| {label} | {fmt(lin, '.1e')} | {fmt(bon, '.1e')} | {cpu} |")
    r = lambda a, b, c, k="particle_steps_per_s": med(a, c, k) / med(b, c, k)
    print()
    print(f"- 2 ranks × 1 thread against 1 rank × 2 threads: {r('mpi2x1', 'mpi1x2', 'linear'):.2f} "
          f"(linear) and {r('mpi2x1', 'mpi1x2', 'bonded'):.2f} (bonded).")
    print(f"- 2 ranks of sanding against 2 ranks of LIGGGHTS: {r('mpi2x1', 'liggghts', 'linear'):.2f} (linear).")
    print(f"- Without the feature the engine's speed is unchanged within this machine's noise: CPU seconds per step {r('new', 'old', 'linear', 'cpu_seconds_per_step'):.2f}× "
          f"(linear) and {r('new', 'old', 'bonded', 'cpu_seconds_per_step'):.2f}× (bonded) of the build before.")


def main():
    if len(sys.argv) > 2 and sys.argv[1] == "--rounds":
        return rounds(sys.argv[2])
    path = sys.argv[1] if len(sys.argv) > 1 else "docs/mpi-measured.jsonl"
    one, two = load(path)
    n1 = one["particles"]
    t_ball = one["cpu_seconds_per_step"] / n1
    pair_stages = one["stage_seconds"]["contacts"] + one["stage_seconds"]["bonds"]
    per_pair = pair_stages * one["threads"] / one["steps"] / (one["pairs"] + one["bonds"])
    pairs_per_ball = 2 * (one["pairs"] + one["bonds"]) / n1
    t_ghost_work = 0.5 * pairs_per_ball * per_pair
    # Shell width in mean ball spacings (rho^(-1/3)), from the measured shell and density.
    w_balls = two["shell_m"] * two["balls_per_m3"] ** (1 / 3)
    print(f"measured: {t_ball:.3e} core-s per ball-step, {per_pair:.3e} core-s per pair,")
    print(f"  {pairs_per_ball:.1f} pairs and bonds per ball, shell {w_balls:.2f} ball spacings,")
    print(f"  local all-reduce {two['latency_seconds']:.2e} s, exchange {two['bandwidth_bytes_per_s']:.2e} B/s")
    print(f"assumed network: latency {LATENCY_S:.0e} s, bandwidth {BANDWIDTH:.2e} B/s")
    print()
    print("| ranks | balls per rank | ghost fraction | predicted efficiency |")
    print("|---|---|---|---|")
    # Today's overhead of a domain beyond the model: the 2-rank run's core-seconds per
    # ball-step over the one-process run's (both on the same packing, back to back).
    t1 = one["threads"] / one["particle_steps_per_s"]
    t2 = two["ranks"] * two["threads_per_rank"] / two["particle_steps_per_s"]
    t_domain = max(t2 - t1, 0.0)
    rows = []
    for p in RANKS:
        n = N_BALLS / p
        side = n ** (1 / 3)  # in ball spacings
        g = (side + 2 * w_balls) ** 3 - side ** 3
        m = 2 * math.log2(p) + (p - 1)
        t = n * t_ball + g * (t_ghost_work + GHOST_BYTES / BANDWIDTH) + m * LATENCY_S
        rows.append((p, n, g / n, n * t_ball / t, n * t_ball / (t + n * t_domain)))
    for p, n, gf, e, _ in rows:
        print(f"| {p} | {n:,.0f} | {gf:.1%} | {e:.0%} |")
    print()
    print(f"measured domain overhead: {t_domain:.2e} core-s per ball-step "
          f"({t_domain / t1:.0%} of the one-process cost)")
    print()
    print("| ranks | predicted efficiency with today's overhead |")
    print("|---|---|")
    for p, _, _, _, e2 in rows:
        print(f"| {p} | {e2:.0%} |")


if __name__ == "__main__":
    main()
