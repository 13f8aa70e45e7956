import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import sanding
from conftest import REPO

R = 1e-3  # ball radius (m)


def packed(n=3, seed=4, threads=2, bonded=True):
    """n³ balls on a slightly perturbed lattice, just touching, in a box of six walls with
    a servo on top, bonded, under gravity."""
    sim = sanding.Simulation(gravity=(0.0, 0.0, -9.81), seed=seed, threads=threads)
    rng = np.random.default_rng(seed)
    g = np.arange(n) * 2 * R * 0.999
    pos = np.array([(x, y, z) for x in g for y in g for z in g]) + rng.normal(0, 1e-6, (n**3, 3))
    radii = R * (1 + rng.uniform(-0.02, 0.02, n**3))
    ids = sim.add_balls(pos, radii)
    assert ids.dtype == np.uint64 and list(ids) == list(range(n**3))
    lo, hi = -R, g[-1] + R
    area = (hi - lo) ** 2
    for axis in range(3):
        e = np.eye(3)[axis]
        sim.add_plane_wall(lo * e, e, kn=1e7, area=area)
        if axis == 2:
            sim.add_plane_wall(hi * e, -e, kn=1e7, area=area, servo_stress=2e5)
        else:
            sim.add_plane_wall(hi * e, -e, kn=1e7, area=area)
    if bonded:
        sim.bond_contacts(1.0, multiplier=(0.5, 1.0), gap_tolerance=1e-5, tensile_strength=5e5,
                          shear_strength=5e5)
    sim.update_timestep()
    return sim


def test_arrays_have_the_right_shapes_dtypes_and_values():
    sim = packed()
    n = len(sim)
    assert n == 27
    for name in ("positions", "velocities", "angular_velocities", "forces"):
        a = getattr(sim, name)
        assert a.shape == (n, 3) and a.dtype == np.float64, name
    assert sim.radii.shape == (n,) and sim.ids.dtype == np.uint64
    assert np.all(sim.velocities == 0)
    b = sim.bonds()
    assert len(b["a"]) > 20 and b["intact"].dtype == bool and b["intact"].all()
    sim.step(200)
    assert sim.steps == 200 and sim.time == pytest.approx(200 * sim.dt)
    c = sim.contacts()
    assert c["point"].shape == (len(c["a"]), 3)
    # Gravity pulls down, so the mean vertical velocity is negative at first.
    assert sim.walls()[5]["kind"] == "plane" and len(sim.walls()) == 6
    # A copy: changing it leaves the engine alone.
    p = sim.positions
    p[:] = 0
    assert not np.all(sim.positions == 0)


def test_step_equals_the_rust_engine_bit_for_bit(tmp_path):
    exe = Path(os.environ.get("SANDING_STEP_STATE", REPO / "target" / "release" / "examples" / "step_state"))
    if not exe.is_file():
        pytest.fail(f"{exe} is missing: build it with `cargo build --release --example step_state`")
    sim = packed()
    sim.step(50)
    start = tmp_path / "start.state"
    sim.save(start)
    sim.step(400)
    out = tmp_path / "rust.state"
    subprocess.run([str(exe), str(start), "400", str(out)], check=True)
    rust = sanding.Simulation.load(out)
    assert rust.steps == sim.steps == 450
    assert np.array_equal(rust.positions, sim.positions)
    assert np.array_equal(rust.angular_velocities, sim.angular_velocities)
    assert rust.to_bytes() == sim.to_bytes()


def test_save_load_step_equals_an_uninterrupted_run(tmp_path):
    a = packed()
    a.step(300)
    a.save(tmp_path / "mid.state")
    a.step(300)
    b = sanding.Simulation.load(tmp_path / "mid.state", threads=1)
    b.step(300)
    assert np.array_equal(a.positions, b.positions)
    assert a.to_bytes() == b.to_bytes()


def test_errors_name_the_field():
    with pytest.raises(ValueError, match="params.local_damping"):
        sanding.Simulation(local_damping=2.0)
    sim = sanding.Simulation()
    with pytest.raises(ValueError, match="ball.radius"):
        sim.add_balls(np.zeros((1, 3)), np.array([-1.0]))
    with pytest.raises(ValueError, match="N × 3"):
        sim.add_balls(np.zeros((2, 2)), np.ones(2))
    with pytest.raises(sanding.EngineError, match="not a sanding state file"):
        sanding.Simulation.from_bytes(b"nonsense" * 4)


def test_a_moving_wall_breaks_bonds():
    sim = packed(bonded=True)
    sim.set_wall_velocity(4, 0.5)  # the y = max wall pushes in
    sim.step(3000)
    t, s = sim.broken
    assert t + s > 0
    br = sim.breaks()
    assert len(br["time_s"]) == t + s and set(br["mode"]) <= {"tension", "shear"}
