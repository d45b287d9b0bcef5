//! `dpl bench physics`: physics steps per second of the Panda over a cube on the table, and
//! with `--breakdown` where a step goes — the servo before it and the sensing after it, and
//! inside Rapier's step the broad phase, narrow phase, island construction, solver (the
//! multibody's dynamics are assembled and integrated there) and CCD, from Rapier's own
//! counters — with the collider pairs the narrow phase holds, by kind.

use crate::Error;
use dpl_robots::panda::{self, Panda};
use dpl_sim::rapier3d::prelude::{
    Collider, ColliderHandle, Group, InteractionGroups, InteractionTestMode, RigidBodyActivation,
    RigidBodyHandle,
};
use dpl_sim::{Controller, World};
use serde::Serialize;
use std::collections::HashSet;
use std::time::{Duration, Instant};

/// `dpl bench physics`.
#[derive(Debug, Clone, Serialize)]
pub struct PhysicsBench {
    /// Physics steps per wall second, one thread.
    pub steps_per_second: f64,
    /// The step (s).
    pub dt: f64,
    /// Steps timed.
    pub steps: usize,
    /// Rapier solver iterations per step (the testbed's setting: 4).
    pub solver_iterations: usize,
    /// The levers applied to the benchmark's scene (none: the testbed's settings).
    pub levers: Levers,
    /// Where a step goes (`--breakdown`), measured in a second run of the same steps with
    /// Rapier's counters on.
    pub breakdown: Option<PhysicsBreakdown>,
}

/// One part of a step: its mean time.
#[derive(Debug, Clone, Serialize)]
pub struct PhysicsPart {
    /// What it is; an indented name is part of the row above it.
    pub part: String,
    /// Mean per step (µs).
    pub microseconds: f64,
    /// Share of the whole step.
    pub share: f64,
}

/// Collider pairs the narrow phase holds (their bounding boxes overlap), mean per step,
/// and those of them with contact points.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct PairCounts {
    /// Two links of the robot (joined neighbours included).
    pub robot_robot: f64,
    /// A link and anything else (table, cube).
    pub robot_other: f64,
    /// Two colliders that are not the robot's.
    pub other_other: f64,
    /// Of all of them, pairs with at least one contact point.
    pub touching: f64,
    /// Constraints the solver built (contact groups and joints).
    pub constraints: f64,
}

/// `dpl bench physics --breakdown`.
#[derive(Debug, Clone, Serialize)]
pub struct PhysicsBreakdown {
    /// The whole step and its parts.
    pub parts: Vec<PhysicsPart>,
    /// The narrow phase's pairs.
    pub pairs: PairCounts,
}

/// Changes to the benchmark's scene that measure what a physics lever is worth (neither is
/// the testbed's setting: its grasps and props are validated without them).
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Levers {
    /// Collision groups that drop every pair of two robot colliders (the robot still meets
    /// the table and the props).
    pub drop_self_pairs: bool,
    /// Props may sleep (Rapier's default thresholds) instead of staying awake.
    pub sleeping_props: bool,
}

/// The benchmark's scene and the joint-space sinusoid its Panda tracks.
struct Scene {
    world: World,
    robot: Panda,
    robot_bodies: HashSet<RigidBodyHandle>,
}

impl Scene {
    /// The scene after 200 warm-up steps: contacts and caches at their steady state.
    fn warmed_up(
        dt: f64,
        solver_iterations: usize,
        levers: Levers,
        counters: bool,
    ) -> Result<Self, Error> {
        let mut scene = Self::new(dt, solver_iterations)?;
        scene.apply(levers);
        if counters {
            let pipeline = &mut scene.world.physics_mut().physics_pipeline;
            pipeline.counters.enable();
        }
        for _ in 0..200 {
            scene.step()?;
        }
        Ok(scene)
    }

    fn new(dt: f64, solver_iterations: usize) -> Result<Self, Error> {
        let physics = dpl_sim::PhysicsSettings {
            solver_iterations,
            ..Default::default()
        };
        let (world, robot) = panda::benchmark_scene_with(dt, physics)?;
        let robot_bodies = robot.robot().links.iter().filter_map(|l| l.body).collect();
        Ok(Self {
            world,
            robot,
            robot_bodies,
        })
    }

    /// Applies `levers` to the scene.
    fn apply(&mut self, levers: Levers) {
        let robot = &self.robot_bodies;
        let physics = self.world.physics_mut();
        if levers.drop_self_pairs {
            let own = Group::GROUP_32;
            let groups = InteractionGroups::new(own, !own, InteractionTestMode::And);
            for &b in robot {
                for &c in physics.bodies[b].colliders() {
                    if let Some(collider) = physics.colliders.get_mut(c) {
                        collider.set_collision_groups(groups);
                    }
                }
            }
        }
        if levers.sleeping_props {
            for (handle, body) in physics.bodies.iter_mut() {
                if body.is_dynamic() && !robot.contains(&handle) {
                    *body.activation_mut() = RigidBodyActivation::active();
                }
            }
        }
    }

    /// Commands the sinusoid's next point; the servo acts in the step.
    fn command(&mut self) -> Result<(), Error> {
        let t = self.world.time();
        let mut q = panda::READY;
        q[0] += 0.3 * (t * 1.5).sin();
        q[1] += 0.15 * (t * 2.0).sin();
        q[3] += 0.15 * (t * 2.0).cos() - 0.15;
        self.robot.command_joints(&q)?;
        Ok(())
    }

    fn step(&mut self) -> Result<(), Error> {
        self.command()?;
        self.world.step_with(&mut self.robot);
        Ok(())
    }

    /// Whether a collider belongs to the robot.
    fn on_robot(&self, collider: ColliderHandle) -> bool {
        self.world
            .physics()
            .colliders
            .get(collider)
            .and_then(Collider::parent)
            .is_some_and(|b| self.robot_bodies.contains(&b))
    }
}

/// Physics steps per second of the Panda tracking a slow joint-space sinusoid above a 5 cm
/// cube on the table (grasp-capable Rapier settings), one thread, after 200 warm-up steps;
/// with `breakdown`, the same steps again with Rapier's counters on. `solver_iterations`
/// other than 4 and the `levers` measure what a setting costs or saves; the tasks' grasps
/// are only validated at 4 and without levers.
pub fn physics(
    dt: f64,
    steps: usize,
    solver_iterations: usize,
    levers: Levers,
    breakdown: bool,
) -> Result<PhysicsBench, Error> {
    if steps == 0 {
        return Err(Error::Run("--steps must be > 0".into()));
    }
    let mut scene = Scene::warmed_up(dt, solver_iterations, levers, false)?;
    let start = Instant::now();
    for _ in 0..steps {
        scene.step()?;
    }
    let steps_per_second = steps as f64 / start.elapsed().as_secs_f64();
    Ok(PhysicsBench {
        steps_per_second,
        dt,
        steps,
        solver_iterations,
        levers,
        breakdown: breakdown
            .then(|| break_down(dt, steps, solver_iterations, levers))
            .transpose()?,
    })
}

/// Sums of the parts' times over the timed steps, in the order of [`PART_NAMES`].
type Sums = [Duration; PART_NAMES.len()];

const PART_NAMES: [&str; 12] = [
    "whole step",
    "servo (before the Rapier step)",
    "Rapier step",
    "  user changes",
    "  collision detection",
    "    broad phase",
    "    narrow phase",
    "  island construction",
    "  solver",
    "    velocity assembly (multibody dynamics included)",
    "    velocity resolution (iterations, integration, writeback)",
    "sensing (after the Rapier step)",
];

/// The breakdown: `steps` steps of a fresh scene (same warm-up) with Rapier's counters on.
fn break_down(
    dt: f64,
    steps: usize,
    iterations: usize,
    levers: Levers,
) -> Result<PhysicsBreakdown, Error> {
    let mut scene = Scene::warmed_up(dt, iterations, levers, true)?;
    let mut sums: Sums = Default::default();
    let mut pairs = PairCounts::default();
    for _ in 0..steps {
        timed_step(&mut scene, &mut sums)?;
        count_pairs(&scene, &mut pairs);
    }
    let n = steps as f64;
    let whole = sums[0].as_secs_f64().max(f64::MIN_POSITIVE);
    let parts = PART_NAMES
        .iter()
        .zip(sums)
        .map(|(name, d)| PhysicsPart {
            part: (*name).to_string(),
            microseconds: 1e6 * d.as_secs_f64() / n,
            share: d.as_secs_f64() / whole,
        })
        .collect();
    for v in [
        &mut pairs.robot_robot,
        &mut pairs.robot_other,
        &mut pairs.other_other,
        &mut pairs.touching,
        &mut pairs.constraints,
    ] {
        *v /= n;
    }
    Ok(PhysicsBreakdown { parts, pairs })
}

/// One step as [`World::step_with`] makes it, each part timed.
fn timed_step(scene: &mut Scene, sums: &mut Sums) -> Result<(), Error> {
    let started = Instant::now();
    scene.command()?;
    let dt = scene.world.dt();
    scene.robot.pre_step(scene.world.physics_mut(), dt);
    let servo = Instant::now();
    let tick = scene.world.step();
    let stepped = Instant::now();
    scene.robot.post_step(scene.world.physics(), dt, tick);
    let ended = Instant::now();
    let c = &scene.world.physics().physics_pipeline.counters;
    let ms = |m: f64| Duration::from_secs_f64(m / 1e3);
    // In the order of PART_NAMES.
    let parts: Sums = [
        ended - started,
        servo - started,
        stepped - servo,
        ms(c.stages.user_changes.time_ms()),
        ms(c.stages.collision_detection_time.time_ms()),
        ms(c.cd.broad_phase_time.time_ms() + c.cd.final_broad_phase_time.time_ms()),
        ms(c.cd.narrow_phase_time.time_ms()),
        ms(c.stages.island_construction_time.time_ms()),
        ms(c.stages.solver_time.time_ms()),
        ms(c.solver.velocity_assembly_time.time_ms()),
        ms(c.solver.velocity_resolution_time.time_ms()),
        ended - stepped,
    ];
    for (sum, d) in sums.iter_mut().zip(parts) {
        *sum += d;
    }
    Ok(())
}

/// Adds the narrow phase's pairs after a step, by kind.
fn count_pairs(scene: &Scene, pairs: &mut PairCounts) {
    for pair in scene.world.physics().narrow_phase.contact_pairs() {
        let robot = [pair.collider1, pair.collider2].map(|c| scene.on_robot(c));
        match robot {
            [true, true] => pairs.robot_robot += 1.0,
            [false, false] => pairs.other_other += 1.0,
            _ => pairs.robot_other += 1.0,
        }
        if pair.has_any_active_contact() {
            pairs.touching += 1.0;
        }
    }
    let counters = &scene.world.physics().physics_pipeline.counters;
    pairs.constraints += counters.solver.nconstraints as f64;
}
