#!/usr/bin/env python3
"""Summarises run.sh's runs: one row per specimen in runs.csv (rock, case, rule, ensemble
seed, specimen seed, sand, failed zone, V-shape ratio, the first and the outer ring of
blocks' porosity at the start of the flow and the outer ring's permeability at its end), and
a Markdown table of the means per rock, case and rule, with the iso/aniso sand ratio.
   usage: python3 summarise.py WORK   (WORK as given to run.sh)"""
import csv
import glob
import json
import os
import statistics
import sys

here = os.path.dirname(os.path.abspath(__file__))
work = sys.argv[1] if len(sys.argv) > 1 else "runs/bias-rules"
ROCKS = {"quick-seeds": "Table 2", "quick-seeds-castlegate": "Castlegate"}
RULES = ["default", "clipped", "produced"]


def rings(path):
    """Mean porosity of the first and the last ring at the first time, and mean permeability
    of the last ring at the last time."""
    with open(path) as f:
        rows = list(csv.DictReader(f))
    times = sorted({float(r["time_s"]) for r in rows})
    nr = max(int(r["i"]) for r in rows)

    def mean(t, i, key):
        v = [float(r[key]) for r in rows if float(r["time_s"]) == t and int(r["i"]) == i]
        return statistics.fmean(v)

    return (mean(times[0], 0, "porosity"), mean(times[0], nr, "porosity"),
            mean(times[-1], nr, "permeability_darcy"))


out = []
for rock in ROCKS:
    for case in ["block-iso", "block-aniso"]:
        for rule in RULES:
            for d in sorted(glob.glob(os.path.join(work, rock, case, "s*", rule))):
                if not os.path.exists(os.path.join(d, "done")):
                    continue
                s = int(os.path.basename(os.path.dirname(d))[1:])
                for sd in sorted(glob.glob(os.path.join(d, "seed=*"))):
                    with open(os.path.join(sd, "summary.json")) as f:
                        j = json.load(f)
                    p0, pn, kn = rings(os.path.join(sd, "blocks.csv"))
                    out.append({
                        "rock": ROCKS[rock], "case": case, "rule": rule, "seed": s,
                        "specimen_seed": j["seed"],
                        "produced_mass_g": j["produced_mass_g"],
                        "failed_zone_depth_max_mm": j["failed_zone_depth_max_mm"],
                        "failed_zone_depth_mean_mm": j["failed_zone_depth_mean_mm"],
                        "v_shape_ratio": j["v_shape_ratio"],
                        "first_ring_porosity_start": p0,
                        "outer_ring_porosity_start": pn,
                        "outer_ring_permeability_end_d": kn,
                    })

if not out:
    sys.exit(f"no finished runs under {work}")
with open(os.path.join(here, "runs.csv"), "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=list(out[0].keys()))
    w.writeheader()
    w.writerows(out)

keys = ["produced_mass_g", "failed_zone_depth_max_mm", "failed_zone_depth_mean_mm",
        "v_shape_ratio", "first_ring_porosity_start", "outer_ring_porosity_start",
        "outer_ring_permeability_end_d"]
print("| rock | case | rule | specimens | " + " | ".join(keys) + " |")
print("|---|---|---|---|" + "---|" * len(keys))
sand = {}
for rock in ROCKS.values():
    for case in ["block-iso", "block-aniso"]:
        for rule in RULES:
            rs = [r for r in out if (r["rock"], r["case"], r["rule"]) == (rock, case, rule)]
            if not rs:
                continue
            cells = [f"{statistics.fmean(r[k] for r in rs):.3g}" for k in keys]
            sand[(rock, case, rule)] = statistics.fmean(r["produced_mass_g"] for r in rs)
            print(f"| {rock} | {case} | {rule} | {len(rs)} | " + " | ".join(cells) + " |")
print()
print("| rock | rule | sand aniso / iso (means) |")
print("|---|---|---|")
for rock in ROCKS.values():
    for rule in RULES:
        a, i = sand.get((rock, "block-aniso", rule)), sand.get((rock, "block-iso", rule))
        if a is not None and i:
            print(f"| {rock} | {rule} | {a / i:.2f} |")

# The same specimens under each rule: the change from the paper's rule, specimen by specimen.
print()
print("| rock | case | rule | sand change, mean (min to max) | deepest failed zone change, mm, mean (min to max) |")
print("|---|---|---|---|---|")
base = {(r["rock"], r["case"], r["specimen_seed"]): r for r in out if r["rule"] == "default"}
for rock in ROCKS.values():
    for case in ["block-iso", "block-aniso"]:
        for rule in RULES[1:]:
            ds, dz = [], []
            for r in out:
                b = base.get((r["rock"], r["case"], r["specimen_seed"]))
                if (r["rock"], r["case"], r["rule"]) != (rock, case, rule) or b is None:
                    continue
                ds.append(100 * (r["produced_mass_g"] / b["produced_mass_g"] - 1))
                dz.append(r["failed_zone_depth_max_mm"] - b["failed_zone_depth_max_mm"])
            if ds:
                print(f"| {rock} | {case} | {rule} | {statistics.fmean(ds):+.1f} % "
                      f"({min(ds):+.1f} to {max(ds):+.1f} %) | {statistics.fmean(dz):+.2f} "
                      f"({min(dz):+.2f} to {max(dz):+.2f}) |")
