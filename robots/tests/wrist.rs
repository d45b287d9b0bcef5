//! The wrist force/torque sensor against analytic cases: a known mass held still, and a
//! push on a spring-mounted plate whose deflection gives the force independently of the
//! contact impulses the sensor reads.

#![allow(clippy::unwrap_used)] // Tests unwrap: a failure is the assertion.

use dpl_robots::IkSolver;
use dpl_robots::panda::{self, Panda, PandaConfig};
use dpl_sim::rapier3d::prelude::*;
use dpl_sim::{World, WorldBuilder};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

const G: f64 = 9.81;

fn spawn(width: f64) -> (World, Panda) {
    let mut world = WorldBuilder::new().build().unwrap();
    let model = panda::model().unwrap();
    let panda = Panda::spawn(
        &mut world,
        &model,
        &PandaConfig::default(),
        &panda::READY,
        width,
    )
    .unwrap();
    (world, panda)
}

/// Steps `seconds`, then returns the sensor's wrench in the world frame (force, torque
/// about the sensor origin) averaged over the next `average` seconds, and that origin.
fn settle_and_read(
    world: &mut World,
    panda: &mut Panda,
    seconds: f64,
    average: f64,
) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
    for _ in 0..(seconds / world.dt()).round() as usize {
        world.step_with(panda);
    }
    let (mut f, mut t, mut n) = (Vector3::zeros(), Vector3::zeros(), 0.0);
    for _ in 0..(average / world.dt()).round() as usize {
        if world.step_with(panda).sensor {
            let w = panda.sensors().unwrap().wrench;
            let r = panda.sensor_pose().rotation;
            f += r * Vector3::new(w[0], w[1], w[2]);
            t += r * Vector3::new(w[3], w[4], w[5]);
            n += 1.0;
        }
    }
    (f / n, t / n, panda.sensor_pose().translation.vector)
}

/// With nothing touching the hand the sensor reads zero (its own weight is not in it).
#[test]
fn free_hand_reads_nothing() {
    let (mut world, mut panda) = spawn(0.04);
    let (f, t, _) = settle_and_read(&mut world, &mut panda, 0.3, 0.2);
    assert!(f.norm() < 1e-9 && t.norm() < 1e-9, "{f:?} {t:?}");
}

/// A 0.3 kg box held still between the closed fingers, tool down: the hand holds it up
/// with m·g, so the sensor reads (0, 0, +m·g) in the world (−m·g along the tool axis), and
/// no torque worth the name about the wrist (the box hangs on the tool axis).
#[test]
fn a_held_mass_weighs_m_g() {
    let mass = 0.3;
    let (mut world, mut panda) = spawn(0.05);
    let tcp = panda.tcp_pose().translation.vector;
    dpl_sim::scene::BoxBuilder::cube(0.04, mass)
        .position([tcp.x, tcp.y, tcp.z + 0.012])
        .build(&mut world);
    panda.command_gripper(0.0).unwrap();
    let (f, t, _) = settle_and_read(&mut world, &mut panda, 1.5, 0.5);
    let expected = Vector3::new(0.0, 0.0, mass * G);
    assert!(
        (f - expected).norm() < 0.03 * mass * G,
        "force {f:?}, expected {expected:?}"
    );
    assert!(t.norm() < mass * G * 0.003, "torque {t:?}");
    let w = panda.sensors().unwrap().wrench;
    assert!(
        (w[2] + mass * G).abs() < 0.05 * mass * G,
        "fz along the tool axis: {w:?}"
    );
}

/// A frictionless plate on a vertical spring of stiffness K under the fingertips.
struct Plate {
    body: RigidBodyHandle,
}

const K: f64 = 20_000.0;

impl Plate {
    fn new(world: &mut World, xy: [f64; 2], top: f64) -> Plate {
        let physics = world.physics_mut();
        let half = 0.01;
        let anchor = physics
            .bodies
            .insert(RigidBodyBuilder::fixed().translation(Vector::new(
                xy[0] as Real,
                xy[1] as Real,
                (top - half) as Real,
            )));
        let body = physics.bodies.insert(
            RigidBodyBuilder::dynamic()
                .translation(Vector::new(
                    xy[0] as Real,
                    xy[1] as Real,
                    (top - half) as Real,
                ))
                .can_sleep(false),
        );
        physics.colliders.insert_with_parent(
            ColliderBuilder::cuboid(0.08, 0.08, half as Real)
                .mass(0.2)
                .friction(0.0)
                .friction_combine_rule(CoefficientCombineRule::Min),
            body,
            &mut physics.bodies,
        );
        let joint = PrismaticJointBuilder::new(Vector::Z)
            .motor_model(MotorModel::ForceBased)
            .motor_position(0.0, K as Real, 300.0);
        physics.impulse_joints.insert(anchor, body, joint, true);
        Plate { body }
    }

    fn z(&self, world: &World) -> f64 {
        f64::from(world.physics().bodies[self.body].translation().z)
    }
}

/// What a push measured: the spring's force change (N), the sensed world force and torque
/// about the sensor origin, that origin, and the finger pads' corners.
struct Push {
    spring: f64,
    f: Vector3<f64>,
    t: Vector3<f64>,
    origin: Vector3<f64>,
    corners: Vec<Vector3<f64>>,
}

/// Pushes the fingertips (gripper closed, tool turned `tilt` about the world x axis) 10 mm
/// into a spring plate; returns the plate's spring force change, the sensed world wrench,
/// the sensor origin and the finger boxes' corners then.
fn push(tilt: f64) -> Push {
    let (mut world, mut panda) = spawn(0.0);
    let tree = panda.tree().clone();
    let chain = tree.chain_to(panda::TCP_FRAME).unwrap();
    let start = panda.tcp_pose();
    let turned = Isometry3::from_parts(
        Translation3::from(start.translation.vector),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), tilt) * start.rotation,
    );
    let solve = |pose: &Isometry3<f64>, seed: &[f64]| {
        let sol = IkSolver::default()
            .solve(&tree, &chain, pose, seed)
            .unwrap();
        <[f64; 7]>::try_from(sol.q.as_slice()).unwrap()
    };
    let q_turned = solve(&turned, &panda::READY);
    panda.command_joints(&q_turned).unwrap();
    for _ in 0..(1.0 / world.dt()).round() as usize {
        world.step_with(&mut panda);
    }
    // The plate's top 2 mm below the lowest fingertip corner.
    let lowest = finger_corners(&world, &panda)
        .iter()
        .map(|c| c.z)
        .fold(f64::INFINITY, f64::min);
    let tcp = panda.tcp_pose().translation.vector;
    let plate = Plate::new(&mut world, [tcp.x, tcp.y], lowest - 0.002);
    let (f0, _, _) = settle_and_read(&mut world, &mut panda, 0.5, 0.1);
    assert!(f0.norm() < 1e-9, "no contact yet: {f0:?}");
    let z0 = plate.z(&world);
    let pressed = Translation3::new(0.0, 0.0, -0.010) * turned;
    panda.command_joints(&solve(&pressed, &q_turned)).unwrap();
    let (f, t, origin) = settle_and_read(&mut world, &mut panda, 1.5, 0.5);
    let spring = K * (z0 - plate.z(&world));
    Push {
        spring,
        f,
        t,
        origin,
        corners: finger_corners(&world, &panda),
    }
}

/// The world corners of the finger pads (their cuboid colliders).
fn finger_corners(world: &World, panda: &Panda) -> Vec<Vector3<f64>> {
    let mut out = Vec::new();
    for name in ["panda_leftfinger", "panda_rightfinger"] {
        for (c, _) in &panda.robot().link(name).unwrap().colliders {
            let collider = &world.physics().colliders[*c];
            let h = collider.shape().as_cuboid().unwrap().half_extents;
            for k in 0..8 {
                let s = |bit: u32, v: Real| if k & (1 << bit) == 0 { -v } else { v };
                let p = collider.position() * Vector::new(s(0, h.x), s(1, h.y), s(2, h.z));
                out.push(Vector3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z)));
            }
        }
    }
    out
}

/// Where the line of action of a vertical force `f` with torque `t` about `origin` meets
/// the horizontal: τ = (p − o) × F gives p_x = o_x − τ_y / F_z, p_y = o_y + τ_x / F_z.
fn centre_of_pressure(f: &Vector3<f64>, t: &Vector3<f64>, origin: &Vector3<f64>) -> [f64; 2] {
    [origin.x - t.y / f.z, origin.y + t.x / f.z]
}

/// The horizontal extent [min x, max x, min y, max y] of the corners within 1 mm of the
/// lowest one: the pads' edge or face that bears on the plate.
fn bearing_extent(corners: &[Vector3<f64>]) -> [f64; 4] {
    let lowest = corners.iter().map(|c| c.z).fold(f64::INFINITY, f64::min);
    let low: Vec<_> = corners.iter().filter(|c| c.z < lowest + 1e-3).collect();
    let (xs, ys): (Vec<f64>, Vec<f64>) = low.iter().map(|c| (c.x, c.y)).unzip();
    let min = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
    let max = |v: &[f64]| v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    [min(&xs), max(&xs), min(&ys), max(&ys)]
}

/// Straight down: the sensed force is the spring's (within 3 %), vertical, and on the tool
/// axis (no torque about the wrist).
#[test]
fn a_push_on_a_spring_plate_reads_the_springs_force() {
    let Push {
        spring,
        f,
        t,
        origin,
        corners,
    } = push(0.0);
    assert!(spring > 5.0, "the push must load the spring: {spring} N");
    let expected = Vector3::new(0.0, 0.0, -spring);
    assert!(
        (f - expected).norm() < 0.03 * spring,
        "sensed {f:?}, spring {spring} N"
    );
    // The torque puts the force's line of action through the pads' bearing face.
    let [x, y] = centre_of_pressure(&f, &t, &origin);
    let [x0, x1, y0, y1] = bearing_extent(&corners);
    let m = 1e-3;
    assert!(
        x > x0 - m && x < x1 + m && y > y0 - m && y < y1 + m,
        "centre of pressure ({x}, {y}) outside the pads' face x {x0}..{x1}, y {y0}..{y1}"
    );
}

/// Tool tilted 0.25 rad about x: the force is still the spring's, and the torque about the
/// wrist puts its line of action through the one pad edge that touches the plate — ~1.5 cm
/// beside the tool axis and ~1 cm beside the wrist in y — as τ = r × F requires.
#[test]
fn a_tilted_push_has_the_torque_of_its_lever_arm() {
    let Push {
        spring,
        f,
        t,
        origin,
        corners,
    } = push(0.25);
    assert!(spring > 5.0, "the push must load the spring: {spring} N");
    assert!(
        (f - Vector3::new(0.0, 0.0, -spring)).norm() < 0.03 * spring,
        "sensed {f:?}, spring {spring} N"
    );
    let [x, y] = centre_of_pressure(&f, &t, &origin);
    let [x0, x1, y0, y1] = bearing_extent(&corners);
    assert!(y1 - y0 < 1e-3, "one edge bears: y {y0}..{y1}");
    assert!(
        (origin.y - y0).abs() > 0.008,
        "the edge is beside the wrist"
    );
    let m = 1e-3;
    assert!(
        (y - y0).abs() < m && x > x0 - m && x < x1 + m,
        "centre of pressure ({x}, {y}) off the bearing edge x {x0}..{x1}, y {y0}"
    );
}
