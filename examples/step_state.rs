//! Steps a saved engine state with the Rust engine alone: the reference the Python
//! package's `Simulation.step` is compared with (python/tests/test_engine.py, and
//! python/bench/step_overhead.py for speed). Prints the stepping's wall time in seconds.
//!
//!     cargo run --release --example step_state -- IN.state STEPS OUT.state
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let [_, input, steps, output] = args.as_slice() else {
        return Err("usage: step_state IN.state STEPS OUT.state".into());
    };
    let mut sim = sanding::dem::Simulation::load(Path::new(input))?;
    let t0 = std::time::Instant::now();
    sim.run(steps.parse()?)?;
    println!("{}", t0.elapsed().as_secs_f64());
    sim.save(Path::new(output))?;
    Ok(())
}
