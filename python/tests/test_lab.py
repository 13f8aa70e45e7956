import json
import subprocess

import sanding


def test_small_ucs_equals_the_cli(cli):
    py = sanding.lab.ucs(small=True, strain_cap_pct=1.0, threads=2)
    out = subprocess.run(
        [str(cli), "lab", "ucs", "--small", "--strain-cap-pct", "1", "--json"],
        check=True, capture_output=True, text=True,
    )
    assert py == json.loads(out.stdout)
    assert py["balls"] > 100 and py["peak_stress_mpa"] > 0


def test_small_triaxial_equals_the_cli(cli):
    py = sanding.lab.triaxial(2.0, small=True, strain_cap_pct=0.5, seed=2, threads=2)
    out = subprocess.run(
        [str(cli), "lab", "triaxial", "--confining", "2", "--small", "--strain-cap-pct", "0.5",
         "--seed", "2", "--json"],
        check=True, capture_output=True, text=True,
    )
    assert py == json.loads(out.stdout)
    assert py["confining_mpa"] == 2.0
