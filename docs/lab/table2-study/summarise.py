#!/usr/bin/env python3
"""Summarises the Table 2 study: one row per reading of run.sh, the mean and the min-max over
its seeds of
- the specimen before loading (specimens/, from specimens.sh, `sanding lab specimen --json`):
  porosity, mean coordination, the share of balls with fewer than three contacts (floaters),
  the share of balls without a bond in the plug and at the wall of an 8 mm hole cut on its
  axis;
- the envelope (run.sh, `sanding lab envelope --json`): UCS, E50, nu, c and phi, for the seeds
  whose envelope has finished.
Prints two Markdown tables and writes summary.csv beside this script; with --docs, also puts
the tables into docs/lab.md between its table2-study markers, and fills in every figure the
page's prose quotes from the study: `<!--f READING.KEY-->…<!--/f-->` is replaced by the mean of
KEY (a column of summary.csv without its _mean suffix, or KEY_min / KEY_max) over READING's
seeds, to 3 significant figures; `<!--f A.KEY/B.KEY-->` by the ratio of two (either may be a
number), to 2;
`<!--f EXPR:FMT-->` formats with the Python format FMT (for example `.0f`; `%.0f` shows a share
in per cent). `<!--reruns-->…<!--/reruns-->` lists the re-runs checked (pilots/rerun-*.json,
each the unconfined test of an envelope re-run by another build, which must equal it). A figure the data
do not yet give (a reading without envelopes) is refused, naming the marker. With --check it
writes nothing and fails if summary.csv or docs/lab.md differ from what the files give."""
import csv
import glob
import io
import json
import math
import os
import re
import statistics
import sys

here = os.path.dirname(os.path.abspath(__file__))
NAN = float("nan")


def reading_of(path):
    return os.path.basename(path).rsplit("-seed", 1)[0]


# The readings in run.sh's order.
with open(os.path.join(here, "run.sh")) as f:
    order = re.findall(r'^  "([a-z0-9.-]+)\|', f.read(), re.M)

envelopes = {}
for path in sorted(glob.glob(os.path.join(here, "*-seed*.json"))):
    with open(path) as f:
        env = json.load(f)
    ucs = next(t for t in env["tests"] if t["confining_mpa"] == 0)
    fit = env.get("fit") or {}
    envelopes.setdefault(reading_of(path), []).append({
        "ucs_mpa": ucs["peak_stress_mpa"],
        "e50_gpa": ucs["youngs_modulus_gpa"],
        "nu": ucs["poisson_ratio"],
        "c_mpa": fit.get("cohesion_mpa", NAN),
        "phi_deg": fit.get("friction_angle_deg", NAN),
        "peak_strain_pct_max": 100 * max(t["axial_strain_at_peak"] for t in env["tests"]),
        "all_peaked": all(t["stopped_by"] == "post-peak drop" for t in env["tests"]),
        # Files written before envelopes named their build say nothing of it.
        "build": env.get("build", "unrecorded"),
    })

specimens = {}
for path in sorted(glob.glob(os.path.join(here, "specimens", "*-seed*.json"))):
    with open(path) as f:
        s = json.load(f)
    specimens.setdefault(reading_of(path), []).append({
        "porosity": s["porosity"],
        "coordination": s["coordination"],
        # Written by builds that counted floaters; NaN (shown as –) for older files.
        "floater_share": s.get("floater_share", NAN),
        "contact_free_share": s.get("contact_free_share", NAN),
        "unbonded_share": s["unbonded_share"],
        "hole_wall_unbonded_share": s["hole_wall_unbonded_share"],
        "build": s.get("build", "unrecorded"),
    })

# Re-runs of an envelope's unconfined test by another build (pilots/rerun-*.json): each must
# equal that test, every field, or the study's files do not reproduce.
reruns = []
for path in sorted(glob.glob(os.path.join(here, "pilots", "rerun-*.json"))):
    with open(path) as f:
        r = json.load(f)
    with open(os.path.join(here, r["of"])) as f:
        env = json.load(f)
    original = next(t for t in env["tests"] if t["confining_mpa"] == 0)
    if r["test"] != original:
        sys.exit(f"{os.path.relpath(path)}: differs from the unconfined test of {r['of']}")
    reruns.append(f"{r['of']} (made by {env.get('build', 'an unrecorded build')}) by {r['build']}")

SPECIMEN_KEYS = ["porosity", "coordination", "floater_share", "contact_free_share",
                 "unbonded_share", "hole_wall_unbonded_share"]
ENVELOPE_KEYS = ["ucs_mpa", "e50_gpa", "nu", "c_mpa", "phi_deg"]


def stats(line, key, values):
    """Mean, min and max of `values` into `line` (NaN when there are none); the table cell."""
    values = [v for v in values if not math.isnan(v)]
    m, lo, hi = (statistics.fmean(values), min(values), max(values)) if values else (NAN,) * 3
    line[key + "_mean"], line[key + "_min"], line[key + "_max"] = m, lo, hi
    return "–" if math.isnan(m) else f"{m:.3g} ({lo:.3g}–{hi:.3g})"


out = []
tables = {"specimens": [], "envelopes": []}
for name in order:
    sp, en = specimens.get(name, []), envelopes.get(name, [])
    line = {"reading": name, "specimen_seeds": len(sp), "envelope_seeds": len(en)}
    cells = [stats(line, k, [s[k] for s in sp]) for k in SPECIMEN_KEYS]
    tables["specimens"].append(f"| {name} | {len(sp)} | " + " | ".join(cells) + " |")
    cells = [stats(line, k, [s[k] for s in en]) for k in ENVELOPE_KEYS]
    line["every_test_peaked"] = all(s["all_peaked"] for s in en) if en else ""
    line["peak_strain_pct_max"] = max((s["peak_strain_pct_max"] for s in en), default=NAN)
    line["specimen_builds"] = " ".join(sorted({s["build"] for s in sp}))
    line["envelope_builds"] = " ".join(sorted({s["build"] for s in en}))
    out.append(line)
    if en:
        peaked = "yes" if line["every_test_peaked"] else "no"
        tables["envelopes"].append(
            f"| {name} | {len(en)} | " + " | ".join(cells)
            + f" | {peaked}, by {line['peak_strain_pct_max']:.2g} % | {line['envelope_builds']} |")

text = "\n".join([
    "| reading | seeds | porosity | coordination | floaters (< 3 contacts) | touching nothing "
    "| unbonded | unbonded at an 8 mm hole's wall |",
    "|---|---|---|---|---|---|---|---|",
    *tables["specimens"],
    "",
    "| reading | seeds | UCS (MPa) | E50 (GPa) | ν | c (MPa) | φ (°) "
    "| every test peaked, by axial strain | builds |",
    "|---|---|---|---|---|---|---|---|---|",
    *tables["envelopes"],
])
check = "--check" in sys.argv[1:]
if not check:
    print(text)


def write(path, content):
    """Atomically, or with --check only compared with what is there."""
    if check:
        with open(path, newline="") as f:
            if f.read() != content:
                sys.exit(f"{os.path.relpath(path)} is not what the study's files give: "
                         "run python3 docs/lab/table2-study/summarise.py --docs")
        return
    with open(path + ".tmp", "w", newline="") as f:
        f.write(content)
    os.replace(path + ".tmp", path)


buf = io.StringIO(newline="")
w = csv.DictWriter(buf, fieldnames=list(out[0].keys()))
w.writeheader()
w.writerows(out)
write(os.path.join(here, "summary.csv"), buf.getvalue())

if "--docs" in sys.argv[1:] or check:
    docs = os.path.join(here, "..", "..", "lab.md")
    with open(docs) as f:
        page = f.read()
    begin, end = "<!-- table2-study:begin -->\n", "\n<!-- table2-study:end -->"
    a, b = page.index(begin) + len(begin), page.index(end)
    page = page[:a] + text + page[b:]
    rows = {line["reading"]: line for line in out}

    def value(term):
        try:
            return float(term)  # a number, such as a target: 21.6/as-read.ucs_mpa
        except ValueError:
            pass
        reading, key = term.rsplit(".", 1) if "." in term else ("", "")
        if reading not in rows:
            sys.exit(f"docs/lab.md: figure marker names an unknown reading: {term!r}")
        line = rows[reading]
        v = line.get(key if key.endswith(("_min", "_max")) else key + "_mean", NAN)
        if not isinstance(v, float) or math.isnan(v):
            sys.exit(f"docs/lab.md: figure marker {term!r} has no value yet")
        return v

    def figure(m):
        expr, _, fmt = m.group(1).strip().partition(":")
        terms = expr.split("/")
        v = value(terms[0]) / value(terms[1]) if len(terms) == 2 else value(expr)
        if fmt.startswith("%"):  # a share shown in per cent
            shown = format(100 * v, fmt[1:])
        elif fmt:
            shown = format(v, fmt)
        else:
            digits = 2 if len(terms) == 2 else 3
            shown = f"{float(f'{v:.{digits}g}'):,}"
            shown = shown[:-2] if shown.endswith(".0") else shown
        return f"<!--f {m.group(1).strip()}-->{shown}<!--/f-->"

    page = re.sub(r"<!--f (.+?)-->.*?<!--/f-->", figure, page, flags=re.S)
    page = re.sub(r"<!--reruns-->.*?<!--/reruns-->",
                  lambda m: "<!--reruns-->" + "; ".join(reruns) + "<!--/reruns-->", page,
                  flags=re.S)
    write(docs, page)
