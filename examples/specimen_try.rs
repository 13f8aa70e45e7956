use sanding::specimen::*;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let edge: f64 = args.get(1).map(|s| s.parse().unwrap()).unwrap_or(0.04);
    let mu: f64 = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(0.0);
    let por: f64 = args.get(3).map(|s| s.parse().unwrap()).unwrap_or(0.36);
    let p = GenerationParams {
        shape: ShapeParams::Box {
            x: edge,
            y: edge,
            z: 0.015,
        },
        generation_friction: if mu < 0.0 { None } else { Some(mu) },
        porosity: por,
        ..Default::default()
    };
    let t = std::time::Instant::now();
    let mut s = generate(&p).unwrap();
    println!(
        "n={} interior {:.4} porosity {:.4} coord {:.2} t={:.1}",
        s.sim.particles.len(),
        s.interior_porosity(),
        s.porosity(),
        s.mean_coordination(2),
        t.elapsed().as_secs_f64()
    );
    if args.len() > 4 {
        bond(&mut s, &BondingParams::default()).unwrap();
        load(
            &mut s,
            &Loading::Box {
                sigma: [20e6, 20e6, 20e6],
                vertical_fixed: true,
            },
            0.5,
            &EquilibriumCriterion::default(),
        )
        .unwrap();
        drill(&mut s, &DrillParams::default()).unwrap();
        println!(
            "t={:.1} porosity {:.4} broken {:?}",
            t.elapsed().as_secs_f64(),
            s.porosity(),
            s.sim.broken()
        );
    }
}
