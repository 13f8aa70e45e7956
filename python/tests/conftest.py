"""Shared fixtures: the command-line binary, a small scenario, and its run by the CLI.

The suite runs from a checkout of the repository: it needs `target/release/sanding`
(`cargo build --release`; SANDING_BIN overrides the path) and tests/scenarios/tiny.toml.
"""

import os
import subprocess
from pathlib import Path

import pytest

import sanding

REPO = Path(__file__).resolve().parents[2]
# The preparation stages print unless told not to; the suite's output stays pytest's.
os.environ.setdefault("SANDING_QUIET", "1")
THREADS = 2


@pytest.fixture(scope="session")
def cli() -> Path:
    b = Path(os.environ.get("SANDING_BIN", REPO / "target" / "release" / "sanding"))
    if not b.is_file():
        pytest.fail(f"{b} is missing: build it with `cargo build --release`")
    return b


@pytest.fixture(scope="session")
def tiny_toml() -> Path:
    return REPO / "tests" / "scenarios" / "tiny.toml"


@pytest.fixture()
def tiny(tiny_toml) -> sanding.Scenario:
    """A ~10 s scenario: 30 × 30 × 8 mm block, a 2 × 6 grid, 2 load steps."""
    return sanding.Scenario.from_toml(tiny_toml)


@pytest.fixture(scope="session")
def reference(cli, tiny_toml, tmp_path_factory) -> Path:
    """The small scenario run by `sanding run` with the suite's thread count."""
    out = tmp_path_factory.mktemp("cli") / "run"
    subprocess.run(
        [str(cli), "run", str(tiny_toml), "--out", str(out), "--threads", str(THREADS), "--quiet"],
        check=True,
        capture_output=True,
    )
    return out


# Fields of summary.json that measure the machine, not the simulation.
WALL_FIELDS = {"wall_time_s", "flow_wall_time_s", "flow_cpu_time_s", "flow_stage_seconds"}


def same_run(a: Path, b: Path, tables=("series.csv", "breaks.csv", "blocks.csv", "rings.csv", "produced.csv", "breakout.csv")):
    """Asserts two run folders hold byte-identical tables and equal summaries (wall times
    aside)."""
    import json

    for t in tables:
        assert (a / t).read_bytes() == (b / t).read_bytes(), t
    sa = json.loads((a / "summary.json").read_text())
    sb = json.loads((b / "summary.json").read_text())
    for s in (sa, sb):
        for k in WALL_FIELDS:
            s.pop(k, None)
    assert sa == sb
