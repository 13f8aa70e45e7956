//! The VTK files open in a reader we did not write: small balls, bonds, breaks and
//! grid files are written, then `tests/check_vtk.py` reads them with meshio and compares
//! point counts, array names and values with what was written.
//!
//! Needs `python3` with `meshio` and `numpy` (`.ci/run` installs them). Without them the check
//! is skipped with a printed notice, except in CI (`CI` set), where it fails.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use glam::DVec3;
use serde_json::{json, Map, Value};

use sanding::dem::bond::BreakMode;
use sanding::flow::{FlowParams, Grid, RadialSpacing};
use sanding::output::vtk::{self, Encoding, PolyFormat, Pvd, VtkSeries};
use sanding::output::{BallsFrame, BondsFrame, BreakPoint, GridFrame};

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sanding-vtk-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn balls() -> BallsFrame {
    let n = 7;
    BallsFrame {
        id: (0..n).map(|i| 100 + 3 * i as u64).collect(),
        pos: (0..n)
            .map(|i| {
                DVec3::new(
                    0.001 * i as f64,
                    -0.0025 * i as f64,
                    0.0075 + 1e-4 * i as f64,
                )
            })
            .collect(),
        radius: (0..n).map(|i| 1.3e-4 + 1e-6 * i as f64).collect(),
        vel: (0..n)
            .map(|i| DVec3::new(0.1 * i as f64, -1.0 / 3.0, 1e-9 * i as f64))
            .collect(),
        bond_count: (0..n).map(|i| (i % 4) as u32).collect(),
        produced: (0..n).map(|i| i % 3 == 0).collect(),
    }
}

fn breaks() -> Vec<BreakPoint> {
    (0..5)
        .map(|i| BreakPoint {
            time: 0.01 * i as f64 + 1.0 / 7.0,
            pos: DVec3::new(0.009 * (i as f64).cos(), 0.009 * (i as f64).sin(), 0.003),
            mode: if i % 2 == 0 {
                BreakMode::Tension
            } else {
                BreakMode::Shear
            },
        })
        .collect()
}

fn points(p: &[DVec3]) -> Value {
    json!(p.iter().flat_map(|v| v.to_array()).collect::<Vec<f64>>())
}

fn spec(
    p: &[DVec3],
    cell_type: u8,
    conn: Vec<usize>,
    n_cells: usize,
    point_data: Map<String, Value>,
    cell_data: Map<String, Value>,
) -> Value {
    json!({
        "n_points": p.len(),
        "points": points(p),
        "cell_type": cell_type,
        "n_cells": n_cells,
        "connectivity": conn,
        "point_data": point_data,
        "cell_data": cell_data,
    })
}

fn balls_spec(b: &BallsFrame) -> Value {
    let mut pd = Map::new();
    pd.insert("radius".into(), json!(b.radius));
    pd.insert(
        "velocity".into(),
        json!(b
            .vel
            .iter()
            .flat_map(|v| v.to_array())
            .collect::<Vec<f64>>()),
    );
    pd.insert("intact_bonds".into(), json!(b.bond_count));
    pd.insert(
        "produced".into(),
        json!(b.produced.iter().map(|&p| p as u8).collect::<Vec<u8>>()),
    );
    pd.insert("id".into(), json!(b.id));
    spec(&b.pos, 1, (0..b.len()).collect(), b.len(), pd, Map::new())
}

fn bonds_spec(b: &BallsFrame, bonds: &BondsFrame) -> Value {
    let mut pd = Map::new();
    pd.insert("radius".into(), json!(b.radius));
    pd.insert("id".into(), json!(b.id));
    let conn = bonds.pairs.iter().flatten().map(|&i| i as usize).collect();
    spec(&b.pos, 3, conn, bonds.pairs.len(), pd, Map::new())
}

fn breaks_spec(br: &[BreakPoint]) -> Value {
    let mut pd = Map::new();
    pd.insert(
        "mode".into(),
        json!(br
            .iter()
            .map(|b| match b.mode {
                BreakMode::Tension => 0,
                BreakMode::Shear => 1,
                BreakMode::Removal => 2,
            })
            .collect::<Vec<u8>>()),
    );
    pd.insert(
        "time".into(),
        json!(br.iter().map(|b| b.time).collect::<Vec<f64>>()),
    );
    let pos: Vec<DVec3> = br.iter().map(|b| b.pos).collect();
    spec(&pos, 1, (0..br.len()).collect(), br.len(), pd, Map::new())
}

/// A small grid (3 × 4 × 2, uniform radii) with distinct values in every block; expected
/// points and hexahedra come from `flow::Grid`'s own indexing, not the writer's.
fn grid() -> (GridFrame, Value) {
    let params = FlowParams {
        nr: 3,
        ntheta: 4,
        nz: 2,
        center: [0.002, -0.001],
        spacing: RadialSpacing::Uniform,
        ..FlowParams::default()
    };
    let g = Grid::new(&params).unwrap();
    let node_p: Vec<f64> = (0..g.n_nodes()).map(|n| 1e5 * n as f64 + 0.5).collect();
    let count: Vec<u32> = (0..g.n_blocks()).map(|b| 6 + b as u32).collect();
    let mut frame = GridFrame::from_grid(&g, &node_p, &count).unwrap();
    for b in 0..g.n_blocks() {
        frame.permeability_darcy[b] = 0.5 + 0.01 * b as f64;
        frame.porosity[b] = 0.36 + 0.001 * b as f64;
    }
    let pts: Vec<DVec3> = (0..g.n_nodes()).map(|n| g.node_position(n)).collect();
    let mut conn = Vec::new();
    let mut mean_p = Vec::new();
    for b in 0..g.n_blocks() {
        let [i, j, k] = g.block_ijk(b);
        let corners = [
            (i, j, k),
            (i + 1, j, k),
            (i + 1, j + 1, k),
            (i, j + 1, k),
            (i, j, k + 1),
            (i + 1, j, k + 1),
            (i + 1, j + 1, k + 1),
            (i, j + 1, k + 1),
        ];
        let nodes: Vec<usize> = corners
            .iter()
            .map(|&(a, b, c)| g.node_index(a, b, c))
            .collect();
        mean_p.push(nodes.iter().map(|&n| node_p[n]).sum::<f64>() / 8.0 / 1e6);
        conn.extend(nodes);
    }
    let mut cd = Map::new();
    cd.insert("pressure_mpa".into(), json!(mean_p));
    cd.insert("permeability_darcy".into(), json!(frame.permeability_darcy));
    cd.insert("porosity".into(), json!(frame.porosity));
    cd.insert("count".into(), json!(count));
    let ijk: Vec<[usize; 3]> = (0..g.n_blocks()).map(|b| g.block_ijk(b)).collect();
    for (n, name) in ["i", "j", "k"].iter().enumerate() {
        cd.insert(
            name.to_string(),
            json!(ijk.iter().map(|v| v[n]).collect::<Vec<usize>>()),
        );
    }
    let mut pd = Map::new();
    pd.insert(
        "pressure_mpa".into(),
        json!(node_p.iter().map(|p| p / 1e6).collect::<Vec<f64>>()),
    );
    let s = spec(&pts, 12, conn, g.n_blocks(), pd, cd);
    // The writer's own block means must agree with the independent ones (to rounding).
    for (a, b) in frame
        .pressure_mpa
        .iter()
        .zip(s["cell_data"]["pressure_mpa"].as_array().unwrap())
    {
        assert!((a - b.as_f64().unwrap()).abs() <= 1e-12 * a.abs().max(1.0));
    }
    (frame, s)
}

fn run_checker(files: &[PathBuf], expected: &Path) {
    if !common::python_readers("the meshio check of the VTK files") {
        return;
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/check_vtk.py");
    let out = Command::new("python3")
        .arg(&script)
        .args(files)
        .arg(expected)
        .output()
        .expect("python3 ran a moment ago");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    match out.status.code() {
        Some(0) => eprintln!("{stdout}"),
        _ => panic!("check_vtk.py found mismatches:\n{stdout}\n{stderr}"),
    }
}

#[test]
fn vtk_files_read_back_with_meshio() {
    let dir = tmp_dir("files");
    let b = balls();
    let bonds = BondsFrame {
        pairs: vec![[0, 1], [1, 2], [2, 6], [3, 5]],
    };
    let br = breaks();
    let (gf, grid_spec) = grid();
    let mut files = Map::new();
    let mut paths = Vec::new();
    let mut put = |name: &str, text: String, s: Value| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        files.insert(name.to_string(), s);
        paths.push(p);
    };
    for (enc, tag) in [(Encoding::Binary, "bin"), (Encoding::Ascii, "ascii")] {
        put(
            &format!("balls_{tag}.vtu"),
            vtk::balls_vtu(&b, enc).unwrap(),
            balls_spec(&b),
        );
        for (fmt, ext) in [(PolyFormat::Vtu, "vtu"), (PolyFormat::Vtp, "vtp")] {
            put(
                &format!("bonds_{tag}.{ext}"),
                vtk::bonds_poly(&b, &bonds, fmt, enc).unwrap(),
                bonds_spec(&b, &bonds),
            );
            put(
                &format!("breaks_{tag}.{ext}"),
                vtk::breaks_poly(&br, fmt, enc),
                breaks_spec(&br),
            );
        }
        put(
            &format!("grid_{tag}.vtu"),
            vtk::grid_vtu(&gf, enc).unwrap(),
            grid_spec.clone(),
        );
    }
    // No breaks yet: an empty file must still be valid.
    put(
        "breaks_empty.vtu",
        vtk::breaks_poly(&[], PolyFormat::Vtu, Encoding::Binary),
        breaks_spec(&[]),
    );
    let expected = dir.join("expected.json");
    std::fs::write(
        &expected,
        serde_json::to_string(&json!({ "files": files })).unwrap(),
    )
    .unwrap();
    run_checker(&paths, &expected);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn series_writes_pvd_collections_atomically() {
    let dir = tmp_dir("series");
    let b = balls();
    let br = breaks();
    let (gf, grid_spec) = grid();
    let mut s = VtkSeries::open(&dir).unwrap();
    for frame in 0..3u64 {
        let t = 0.05 * frame as f64;
        s.write_balls(frame, t, &b).unwrap();
        s.write_bonds(
            frame,
            t,
            &b,
            &BondsFrame {
                pairs: vec![[0, 1]],
            },
        )
        .unwrap();
        s.write_breaks(frame, t, &br[..frame as usize + 1]).unwrap();
        s.write_grid(frame, t, &gf).unwrap();
    }
    // Re-opening (a resumed run) keeps the frames; re-writing frame 2 replaces its entry.
    let mut s = VtkSeries::open(&dir).unwrap();
    s.write_balls(2, 0.05 * 2.0, &b).unwrap();
    s.write_balls(3, 0.05 * 3.0, &b).unwrap();
    let balls_pvd = Pvd::open(dir.join("balls.pvd")).unwrap();
    assert_eq!(balls_pvd.entries().len(), 4);
    // No temporary files are left behind.
    for e in std::fs::read_dir(&dir).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().to_string();
        assert!(!name.ends_with(".tmp"), "{name}");
    }
    let mut files = Map::new();
    let entries = |n: usize| -> Vec<(f64, String)> {
        (0..n).map(|f| (0.05 * f as f64, String::new())).collect()
    };
    for (kind, n) in [("balls", 4), ("bonds", 3), ("breaks", 3), ("grid", 3)] {
        let ext = if kind == "bonds" || kind == "breaks" {
            "vtp"
        } else {
            "vtu"
        };
        let e: Vec<Value> = entries(n)
            .into_iter()
            .enumerate()
            .map(|(f, (t, _))| json!([t, format!("{kind}_{f:06}.{ext}")]))
            .collect();
        files.insert(format!("{kind}.pvd"), json!({ "entries": e }));
    }
    files.insert("grid_000002.vtu".into(), grid_spec);
    files.insert("breaks_000002.vtp".into(), breaks_spec(&br[..3]));
    files.insert("balls_000003.vtu".into(), balls_spec(&b));
    let expected = dir.join("expected.json");
    std::fs::write(
        &expected,
        serde_json::to_string(&json!({ "files": files })).unwrap(),
    )
    .unwrap();
    run_checker(&[], &expected);
    std::fs::remove_dir_all(&dir).unwrap();
}
