//! Steps a saved engine state with the Rust engine alone: the reference the Python
//! package's `Simulation.step` is compared with (python/tests/test_engine.py).
//!
//!     cargo run --release --example step_state -- IN.state STEPS OUT.state
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let [_, input, steps, output] = args.as_slice() else {
        return Err("usage: step_state IN.state STEPS OUT.state".into());
    };
    let mut sim = sanding::dem::Simulation::load(Path::new(input))?;
    sim.run(steps.parse()?)?;
    sim.save(Path::new(output))?;
    Ok(())
}
