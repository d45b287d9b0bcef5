//! Criterion benchmarks of the physics step with the Panda (`cargo bench -p dpl-robots`).

use criterion::{Criterion, criterion_group, criterion_main};
use dpl_robots::panda;

fn panda_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("physics");
    for dt in [0.002, 0.005] {
        let (mut world, mut robot) = panda::benchmark_scene(dt).expect("scene");
        group.bench_function(format!("panda_table_cube_step_dt{dt}"), |b| {
            b.iter(|| {
                let t = world.time();
                let mut q = panda::READY;
                q[0] += 0.3 * (1.5 * t).sin();
                robot.command_joints(&q).expect("command");
                world.step_with(&mut robot)
            })
        });
    }
    group.finish();
}

criterion_group!(benches, panda_step);
criterion_main!(benches);
