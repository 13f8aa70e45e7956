import json
import math
import subprocess

import numpy as np
import pytest

import sanding


def cli_json(cli, *args):
    out = subprocess.run([str(cli), "analytical", *args, "--json"], check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def plain(x):
    """The record with arrays as lists and NaN as None, as the CLI's JSON has them."""
    if isinstance(x, dict):
        return {k: plain(v) for k, v in x.items()}
    if isinstance(x, np.ndarray):
        return [plain(v) for v in x.tolist()]
    if isinstance(x, list):
        return [plain(v) for v in x]
    if isinstance(x, float) and math.isnan(x):
        return None
    return x


def test_risnes_defaults_equal_the_cli(cli):
    r = sanding.analytical.risnes()
    assert isinstance(r["profile"]["r_mm"], np.ndarray)
    assert r["profile"]["sigma_r_mpa"].shape == (len(r["profile"]["r_mm"]),)
    assert plain(r) == cli_json(cli, "risnes")


def test_risnes_with_flow_equals_the_cli(cli):
    r = sanding.analytical.risnes(sigma=40, p0=5, pi=1, ro=60, points=11, outer_stress="total")
    assert plain(r) == cli_json(
        cli, "risnes", "--sigma", "40", "--p0", "5", "--pi", "1", "--ro", "60", "--points", "11",
        "--outer-stress", "total",
    )


def test_kirsch_equals_the_cli(cli):
    k = sanding.analytical.kirsch(sigma_H=55, sigma_h=15, ri=6, theta_step=10, r_points=9)
    assert k["map"]["failed"].dtype == bool
    assert k["map"]["r_mm"].shape == (36 * 9,)
    assert plain(k) == cli_json(
        cli, "kirsch", "--sigma-H", "55", "--sigma-h", "15", "--ri", "6", "--theta-step", "10",
        "--r-points", "9",
    )


def test_bad_input_names_the_argument():
    with pytest.raises(sanding.AnalyticalError, match=r"friction_angle must be in \(0, 90\) deg \(got 95 deg\)"):
        sanding.analytical.risnes(friction_angle=95)
    with pytest.raises(sanding.AnalyticalError, match="ro must be greater than ri"):
        sanding.analytical.risnes(ro=5)
