//! `dpl bench physics`.

use clap::Subcommand;
use dpl_robots::panda::{self, Panda, PandaConfig};
use dpl_sim::WorldBuilder;
use dpl_sim::scene::{BoxBuilder, TableBuilder};
use std::time::Instant;

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Physics steps per second, single thread: the Panda tracking a slow joint-space
    /// sinusoid above a 5 cm cube on the table (grasp-capable Rapier settings).
    Physics {
        /// Physics step in seconds.
        #[arg(long, default_value_t = 0.002)]
        dt: f64,
        /// Number of physics steps to time.
        #[arg(long, default_value_t = 5000)]
        steps: usize,
        /// Print JSON: {"steps_per_second", "dt"}.
        #[arg(long)]
        json: bool,
    },
}

/// Runs a `dpl bench` command.
pub fn run(command: BenchCommand) -> anyhow::Result<()> {
    match command {
        BenchCommand::Physics { dt, steps, json } => {
            anyhow::ensure!(steps > 0, "--steps must be > 0");
            let mut world = WorldBuilder::new().dt(dt).build()?;
            TableBuilder::new().build(&mut world);
            BoxBuilder::cube(0.05, 0.1)
                .position([0.45, 0.0, 0.025])
                .build(&mut world);
            let model = panda::model()?;
            let mut robot = Panda::spawn(
                &mut world,
                &model,
                &PandaConfig::default(),
                &panda::READY,
                0.08,
            )?;
            let command = |t: f64| -> [f64; 7] {
                let mut q = panda::READY;
                q[0] += 0.3 * (t * 1.5).sin();
                q[1] += 0.15 * (t * 2.0).sin();
                q[3] += 0.15 * (t * 2.0).cos() - 0.15;
                q
            };
            // Warm-up: contacts and caches reach their steady state.
            for _ in 0..200 {
                robot.command_joints(&command(world.time()))?;
                world.step_with(&mut robot);
            }
            let start = Instant::now();
            for _ in 0..steps {
                robot.command_joints(&command(world.time()))?;
                world.step_with(&mut robot);
            }
            let elapsed = start.elapsed().as_secs_f64();
            let sps = steps as f64 / elapsed;
            if json {
                println!(
                    "{}",
                    serde_json::json!({ "steps_per_second": sps, "dt": dt, "steps": steps })
                );
            } else {
                println!(
                    "physics: {sps:.0} steps/s ({:.1}x real time at dt = {dt} s, {steps} steps, 1 thread)",
                    sps * dt
                );
            }
        }
    }
    Ok(())
}
