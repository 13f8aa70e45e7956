"""Reference solutions: Risnes et al. (1982) and Kirsch, in the command line's units.

Each function returns the record of ``sanding analytical NAME --json`` as a dict, with the
profiles (``profile``, ``depth``, ``map``) as numpy arrays: the numbers are the command
line's, bit for bit.
"""

from __future__ import annotations

import json
from typing import Any, Dict, Optional

import numpy as np

from . import _sanding

__all__ = ["risnes", "kirsch"]


def _arrays(record: Dict[str, Any], *groups: str) -> Dict[str, Any]:
    for g in groups:
        cols = record[g]
        for k, v in cols.items():
            if v and isinstance(v[0], bool):
                cols[k] = np.array(v, dtype=bool)
            else:
                # null (a non-finite value in JSON) becomes NaN.
                cols[k] = np.array([np.nan if x is None else x for x in v], dtype=np.float64)
    return record


def risnes(
    sigma: float = 60.0,
    outer_stress: str = "effective",
    p0: float = 0.0,
    pi: float = 0.0,
    cohesion: float = 4.3,
    friction_angle: float = 46.5,
    nu: float = 0.2,
    beta: float = 1.0,
    ri: float = 8.0,
    ro: float = 80.0,
    height: float = 15.0,
    mu: float = 1.0,
    k_plastic: float = 0.6,
    k_elastic: float = 0.6,
    points: int = 25,
) -> Dict[str, Any]:
    """Risnes, Bratli & Horsrud (1982): a thick-walled cylinder with radial flow and a
    Mohr–Coulomb plastic zone.

    Stresses in MPa (compression positive; ``outer_stress`` says whether ``sigma`` is
    "effective" or "total"), radii and height in mm, friction angle in degrees, viscosity
    in cP, permeabilities in Darcy. Defaults: the paper's Table 1 at 60 MPa, dry.
    Returns the record with ``profile`` = {r_mm, sigma_r_mpa, sigma_theta_mpa, p_mpa}
    as arrays; bad input raises AnalyticalError naming the argument.
    """
    text = _sanding.risnes_json(
        sigma, outer_stress, p0, pi, cohesion, friction_angle, nu, beta, ri, ro,
        height, mu, k_plastic, k_elastic, points,
    )
    return _arrays(json.loads(text), "profile")


def kirsch(
    sigma_H: float = 60.0,
    sigma_h: float = 30.0,
    pw: float = 0.0,
    ri: float = 8.0,
    cohesion: float = 4.3,
    friction_angle: float = 46.5,
    r_max: Optional[float] = None,
    r_points: int = 21,
    theta_step: float = 15.0,
) -> Dict[str, Any]:
    """Kirsch's elastic stresses around the hole under sigma_H != sigma_h (effective, MPa),
    with the Mohr–Coulomb over-stress map.

    ``r_max`` (mm, default 3 ri) and ``r_points`` sample the radii evenly from ``ri``;
    ``theta_step`` (deg) the azimuths from the sigma_H direction. Returns the record with
    ``depth`` and ``map`` as arrays (``map.failed`` is boolean; an unbounded depth is NaN).
    """
    text = _sanding.kirsch_json(
        sigma_H, sigma_h, pw, ri, cohesion, friction_angle, r_max, r_points, theta_step
    )
    return _arrays(json.loads(text), "depth", "map")
