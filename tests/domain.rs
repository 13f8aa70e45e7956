//! The engine split over ranks (`sanding::domain`) gives bitwise the state of one process:
//! ranks run as threads ([`ThreadComm`]), so these tests need no MPI. The same checks run
//! under `mpirun` in `.ci/mpi-check`.

use std::rc::Rc;

use sanding::bench::{prepare, BenchModel};
use sanding::dem::{BondMaterial, Servo, Simulation};
use sanding::domain::comm::Comm;
use sanding::domain::Domain;

#[path = "support/thread_ranks.rs"]
mod thread_ranks;

/// A small bonded packing in a box whose six walls are under servo control.
fn specimen(bonded: bool) -> Simulation {
    let mut sim = prepare(None, None, 1500, BenchModel::Table2, 7).unwrap();
    if bonded {
        sim.bond_random_contacts(0.5, (1e-3, 1.0), 1e-9, &BondMaterial::default())
            .unwrap();
        let crit = sim.critical_timestep() * sim.params().timestep_safety;
        if crit < sim.dt() {
            sim.set_timestep(crit).unwrap();
        }
    }
    for w in sim.walls_mut() {
        w.servo = Some(Servo::new(2e6));
    }
    sim
}

/// Runs `f` on `ranks` thread-ranks, each with its own `Comm`; returns rank 0's result.
fn on_ranks<T: Send + 'static>(
    ranks: usize,
    f: impl Fn(Rc<dyn Comm>) -> Option<T> + Send + Sync + Clone + 'static,
) -> T {
    thread_ranks::each_rank(ranks, f)
        .into_iter()
        .next()
        .flatten()
        .expect("rank 0 returns the result")
}

const STEPS: u64 = 300;

#[test]
fn any_number_of_ranks_steps_bitwise_as_one_process() {
    for bonded in [false, true] {
        let base = specimen(bonded);
        let mut alone = base.clone();
        alone.run(STEPS).unwrap();
        let want = alone.state_hash();
        assert!(
            alone.rebuilds() > 1,
            "the run must cross neighbour rebuilds"
        );
        assert_eq!(
            !alone.breaks().is_empty(),
            bonded,
            "bonds must break in the bonded run"
        );
        assert!(
            alone.walls().iter().all(|w| w.contacts > 0),
            "every servo wall must be loaded"
        );
        for ranks in 1..=4 {
            let b = base.clone();
            let (full, ghosts, contacts, bonds, ratio) = on_ranks(ranks, move |comm| {
                let mut d = Domain::distribute(b.clone(), comm).unwrap();
                d.run(STEPS).unwrap();
                let (ghosts, contacts, bonds) =
                    (d.ghost_count(), d.contact_count(), d.intact_bond_count());
                let ratio = d.equilibrium_ratio();
                d.gather().map(|s| (s, ghosts, contacts, bonds, ratio))
            });
            assert_eq!(full.state_hash(), want, "bonded {bonded}, {ranks} ranks");
            // The ratio compaction stops on, from each rank's exact sums: bit for bit.
            let one = alone.equilibrium_ratio();
            assert!(one.mean > 0.0 && one.mean.is_finite(), "{one:?}");
            assert_eq!(
                ratio.mean.to_bits(),
                one.mean.to_bits(),
                "{ranks} ranks: mean ratio"
            );
            assert_eq!(
                ratio.max.to_bits(),
                one.max.to_bits(),
                "{ranks} ranks: max ratio"
            );
            assert_eq!(
                full.breaks(),
                alone.breaks(),
                "{ranks} ranks: the break log"
            );
            assert_eq!(
                full.broken(),
                alone.broken(),
                "{ranks} ranks: broken counts"
            );
            assert_eq!(contacts, alone.contact_count(), "{ranks} ranks: contacts");
            assert_eq!(bonds, alone.intact_bond_count(), "{ranks} ranks: bonds");
            assert_eq!(ghosts > 0, ranks > 1, "{ranks} ranks: {ghosts} ghosts");
        }
    }
}

#[test]
fn a_state_saved_on_three_ranks_loads_on_two_and_goes_on_as_one_run() {
    let base = specimen(true);
    let mut alone = base.clone();
    alone.run(2 * STEPS).unwrap();
    let dir = std::env::temp_dir().join(format!("sanding-domain-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("state.bin");
    let (b, p) = (base.clone(), path.clone());
    on_ranks(3, move |comm| {
        let mut d = Domain::distribute(b.clone(), comm).unwrap();
        d.run(STEPS).unwrap();
        d.save(&p).unwrap();
        (d.rank() == 0).then_some(())
    });
    let p = path.clone();
    let two = on_ranks(2, move |comm| {
        let mut d = Domain::load(&p, comm).unwrap();
        d.run(STEPS).unwrap();
        d.gather()
    });
    assert_eq!(two.state_hash(), alone.state_hash());
    assert!(
        !alone.breaks().is_empty(),
        "bonds must break for the log to be checked"
    );
    assert_eq!(two.breaks(), alone.breaks());
    assert_eq!(two.broken(), alone.broken());
    // The file is an ordinary state: one process goes on from it alike.
    let mut one = Simulation::load(&path).unwrap();
    one.run(STEPS).unwrap();
    assert_eq!(one.state_hash(), alone.state_hash());
    assert_eq!(one.breaks(), alone.breaks());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn an_error_on_one_rank_stops_every_rank_with_its_message() {
    let mut base = specimen(false);
    // One ball far too fast: its owner finds the run unstable at the first step.
    let id = base.particles.id()[0];
    base.particles.vel_mut()[0] = glam::DVec3::new(1e6, 0.0, 0.0);
    let msgs = on_ranks(3, move |comm| {
        let rank = comm.rank();
        let mut d = Domain::distribute(base.clone(), comm.clone()).unwrap();
        let e = d.run(10).expect_err("every rank fails");
        // Gather every rank's message on rank 0.
        let all = comm.all_to_all(&vec![e.to_string().into_bytes(); comm.size()]);
        (rank == 0).then(|| {
            all.into_iter()
                .map(|m| String::from_utf8(m).unwrap())
                .collect::<Vec<_>>()
        })
    });
    let unstable = format!("ball id {id} ");
    assert!(msgs.iter().all(|m| m.contains(&unstable)), "{msgs:?}");
    assert_eq!(
        msgs.iter()
            .filter(|m| m.starts_with("on another rank"))
            .count(),
        2
    );
}

#[test]
fn deleting_balls_by_id_on_ranks_equals_one_process() {
    let base = specimen(true);
    let doomed = |s: &Simulation| -> Vec<u64> {
        s.particles
            .id()
            .iter()
            .copied()
            .filter(|id| id % 13 == 5)
            .collect()
    };
    let mut alone = base.clone();
    alone.run(STEPS / 2).unwrap();
    let ids = doomed(&alone);
    let mask: Vec<bool> = alone
        .particles
        .id()
        .iter()
        .map(|id| ids.contains(id))
        .collect();
    let mass = alone.delete_balls(&mask).unwrap();
    alone.run(STEPS / 2).unwrap();
    assert!(alone
        .breaks()
        .iter()
        .any(|e| e.mode == sanding::dem::BreakMode::Removal));
    for ranks in [2, 3] {
        let (b, ids) = (base.clone(), ids.clone());
        let (full, got) = on_ranks(ranks, move |comm| {
            let mut d = Domain::distribute(b.clone(), comm).unwrap();
            d.run(STEPS / 2).unwrap();
            let m = d.delete_ids(&ids).unwrap();
            d.run(STEPS / 2).unwrap();
            d.gather().map(|s| (s, m))
        });
        assert_eq!(got.to_bits(), mass.to_bits(), "{ranks} ranks: removed mass");
        assert_eq!(full.state_hash(), alone.state_hash(), "{ranks} ranks");
        assert_eq!(full.breaks(), alone.breaks(), "{ranks} ranks: break log");
        assert_eq!(
            full.broken(),
            alone.broken(),
            "{ranks} ranks: broken counts"
        );
    }
}

/// A gas of balls flying across the ranks' regions in a walled box, undamped: neighbours
/// change all the time, so every ghost must be renewed at every rebuild.
fn gas() -> Simulation {
    use glam::DVec3;
    let prm = sanding::dem::DemParams {
        local_damping: 0.0,
        ..Default::default()
    };
    let mut sim = Simulation::new(prm, 1).unwrap();
    let mat = sanding::dem::BallMaterial::default();
    let (n, h) = (12, 3e-3);
    for k in 0..n * n * n {
        let c = DVec3::new((k % n) as f64, ((k / n) % n) as f64, (k / (n * n)) as f64);
        let r = 0.8e-3 + 0.4e-3 * ((k * 7) % 11) as f64 / 10.0;
        sim.add_ball(c * h + h, r, &mat).unwrap();
        let a = k as f64 * 2.399963;
        sim.particles.vel_mut()[k] = DVec3::new(a.cos(), a.sin(), (0.7 * a).cos()) * 20.0;
    }
    let lo = DVec3::ZERO;
    let hi = DVec3::splat((n + 1) as f64 * h);
    for w in sanding::dem::box_walls(lo, hi, 1e8).unwrap() {
        sim.add_wall(w);
    }
    sim.update_timestep();
    sim
}

/// The time step recomputed over the ranks after every step (as the flow coupling does at
/// each iteration, whenever a rebuild is due) gives the time steps and the state of one
/// process doing the same: the lists it needs come from a redistribution, so the ghosts
/// stay complete.
#[test]
fn the_time_step_over_ranks_is_that_of_one_process() {
    let base = gas();
    let mut alone = base.clone();
    let mut dts = Vec::new();
    for _ in 0..3000 {
        alone.step().unwrap();
        dts.push(alone.update_timestep());
    }
    let want = alone.state_hash();
    // Balls travel many diameters, across the ranks' regions.
    let travel = (base.particles.pos().iter())
        .zip(alone.particles.pos())
        .map(|(a, b)| (*a - *b).length())
        .fold(0.0, f64::max);
    assert!(travel > 10.0 * 1.6e-3, "largest travel {travel} m");
    for ranks in [2, 3] {
        let b = base.clone();
        let (full, got) = on_ranks(ranks, move |comm| {
            let mut d = Domain::distribute(b.clone(), comm).unwrap();
            let mut dts = Vec::new();
            for _ in 0..3000 {
                d.step().unwrap();
                dts.push(d.update_timestep());
            }
            d.gather().map(|s| (s, dts))
        });
        let first = got.iter().zip(&dts).position(|(a, b)| a != b);
        assert_eq!(
            first, None,
            "{ranks} ranks: the time step differs from that step on"
        );
        assert_eq!(full.state_hash(), want, "{ranks} ranks: state");
    }
}

/// The specimen stages on ranks ([`sanding::specimen::ranks`]): generation with its pilot
/// search for the friction, seating, bonding, compaction by servo walls and drilling on 2
/// ranks give one process's specimen, state and stage log (steps, porosity, coordination,
/// ratios, wall stresses) alike. (tests/run_ranks.rs prepares on 3 ranks too.)
#[test]
fn a_specimen_prepared_on_ranks_is_one_process_s() {
    use sanding::scenario::Scenario;
    use sanding::specimen::{self, Specimen};
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios/tiny.toml");
    let mut scn = Scenario::from_toml(&std::fs::read_to_string(p).unwrap()).unwrap();
    scn.specimen.generation_friction = None;
    let mut g = scn.generation();
    // Wide, so that the search ends after its first two pilots; a frictionless packing
    // creeps, so its seating is cut short (the comparison holds at any step).
    g.porosity_tolerance = 0.05;
    g.criterion.max_steps = 3000;
    // A round of floater elimination, which cycles on the ranks too.
    g.floaters = Some(specimen::FloaterElimination {
        max_rounds: 1,
        ..Default::default()
    });
    let prepare = move |comm: &Rc<dyn Comm>| -> Specimen {
        let mut spec = specimen::generate_on(&g, comm).unwrap();
        specimen::bond(&mut spec, &scn.bonding()).unwrap();
        let l = &scn.loading;
        specimen::load_on(
            &mut spec,
            &scn.loading(),
            l.servo_speed_m_s,
            &scn.criterion(),
            comm,
        )
        .unwrap();
        specimen::drill_on(&mut spec, &scn.drilling(), comm).unwrap();
        spec
    };
    let alone: Rc<dyn Comm> = Rc::new(sanding::domain::comm::Alone);
    let one = prepare(&alone);
    let log = |s: &Specimen| -> Vec<(String, u64, String)> {
        s.log
            .iter()
            .map(|r| (r.stage.clone(), r.steps, r.detail.clone()))
            .collect()
    };
    // What the comparison covers: pilots ran, floaters grew, bonds were made and the hole
    // was drilled.
    let want = log(&one);
    assert!(want[0].2.contains("pilots"), "{want:?}");
    assert!(want.iter().any(|r| r.0 == "bonding") && want.iter().any(|r| r.0 == "drilling"));
    assert!(
        want.iter().any(|r| r.0 == "floaters" && r.1 > 0),
        "{want:?}"
    );
    let split = on_ranks(2, move |comm| {
        let s = prepare(&comm);
        (comm.rank() == 0).then(|| (s.sim.state_hash(), log(&s)))
    });
    assert_eq!(split.0, one.sim.state_hash(), "the prepared state");
    // The pilot search's seconds aside ("…, 12.3 s)"), the log is the same.
    let strip = |v: Vec<(String, u64, String)>| -> Vec<(String, u64, String)> {
        v.into_iter()
            .map(|(stage, steps, d)| match d.rfind(", ") {
                Some(k) if d.ends_with(" s)") => (stage, steps, d[..k].to_string()),
                _ => (stage, steps, d),
            })
            .collect()
    };
    assert_eq!(strip(split.1), strip(want), "the stage log");
}
