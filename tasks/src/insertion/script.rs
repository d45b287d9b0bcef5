//! The insertion demonstrator. The teacher believes the hole is 2–8 mm from where it is
//! (in a random direction: a hole's position judged from across the table) and plans an
//! approach above it ([`plan`]). Within 3 mm the peg's end lands on the chamfer, which
//! pushes it towards the axis; farther, it rests on the jig's flat top. Played open loop ([`Plan::blind`]) the plan pushes straight down
//! there; felt ([`Guided`]), it descends until the wrist senses contact, then keeps a
//! constant push while the hand yields to the chamfer's side force and spirals about the
//! believed axis until the peg drops in, and pushes it home.

use super::{GRIP_ABOVE_TCP, JIG_HEIGHT, PEG_LENGTH};
use crate::TaskError;
use crate::demonstrator::Demonstrator;
use crate::grasp::down_pose;
use crate::script::{Script, Segment, Trajectory};
use crate::task::TaskScene;
use dpl_robots::panda::{self, PandaSensors};
use dpl_robots::{Chain, IkSolver, KinematicTree};
use nalgebra::{Vector2, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Axial force at which the teacher takes it that the peg touches (N).
const CONTACT_FORCE: f64 = 1.0;
/// Descent below the first contact after which the peg is in the hole (m): more than the
/// chamfer's depth.
const DROP: f64 = 0.005;
/// Lateral yield per sensor sample and newton of side force (m/N).
const YIELD: f64 = 5e-5;
/// Largest lateral yield and spiral radius (m).
const REACH: f64 = 0.012;
/// Side force, as a share of the push, above which the peg is taken to bear on the
/// chamfer or the hole's edge rather than to slide on the jig's flat top.
const SIDE_SHARE: f64 = 0.5;
/// Dip below the first contact at which the spiral stops (m).
const DIP: f64 = 0.001;
/// How long the teacher holds still once the peg is home (s).
const HOLD: f64 = 0.3;
/// The task name in errors.
const TASK: &str = "insertion";

/// What the teacher believes and how it moves, drawn once per demonstration.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Plan {
    /// Where the teacher believes the hole's axis meets the jig's top.
    belief: Vector3<f64>,
    /// The approach: above the believed hole, the peg's end 1 cm over the top, and a pause.
    approach: Vec<Segment>,
    /// Descent speed before contact (m/s).
    descend: f64,
    /// Axial push kept while searching and inserting (N).
    push: f64,
    /// Spiral pitch (m per turn) and speed along it (m/s).
    spiral: (f64, f64),
    /// Insertion depth past the first contact the teacher pushes to (m).
    depth: f64,
}

/// The tool centre point's height above the peg's lower end as the teacher takes it (m).
const TIP: f64 = PEG_LENGTH - GRIP_ABOVE_TCP;
/// Height of the peg's end over the jig's top at the end of the approach (m).
const ABOVE: f64 = 0.01;

/// Draws the plan of a demonstration from `rng`.
pub(super) fn plan(scene: &TaskScene, rng: &mut ChaCha8Rng) -> Plan {
    let hole = scene.props.frame.translation.vector;
    let error = rng.random_range(2e-3..=8e-3);
    let direction = rng.random_range(0.0..std::f64::consts::TAU);
    let belief = Vector3::new(
        hole.x + error * direction.cos(),
        hole.y + error * direction.sin(),
        hole.z + JIG_HEIGHT,
    );
    let mut dur = |base: f64| base * rng.random_range(0.8..=1.2);
    let approach = vec![
        Segment::Path {
            name: "approach".into(),
            poses: vec![down_pose(belief + Vector3::new(0.0, 0.0, TIP + ABOVE), 0.0)],
            duration: dur(2.0),
        },
        Segment::Pause { duration: dur(0.3) },
    ];
    Plan {
        belief,
        approach,
        descend: rng.random_range(0.008..=0.012),
        push: rng.random_range(1.5..=2.5),
        spiral: (
            rng.random_range(4e-3..=5e-3),
            rng.random_range(16e-3..=20e-3),
        ),
        depth: rng.random_range(0.028..=0.032),
    }
}

impl Plan {
    /// The plan without feeling: approach, then straight down to the insertion depth at
    /// the believed axis, and hold.
    pub(super) fn blind(&self) -> Script {
        let home = self.belief + Vector3::new(0.0, 0.0, TIP - self.depth);
        let mut segments = self.approach.clone();
        segments.extend([
            Segment::Path {
                name: "insert".into(),
                poses: vec![down_pose(home, 0.0)],
                duration: (ABOVE + self.depth) / self.descend,
            },
            Segment::Pause { duration: 0.5 },
        ]);
        Script {
            q0: panda::READY,
            width0: 0.0,
            segments,
        }
    }
}

/// Where a guided insertion is.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// Going down at the plan's speed until contact.
    Descend,
    /// In contact at height `contact` (TCP z, m): pushing, yielding and spiralling.
    Search { contact: f64 },
    /// In the hole: pushing home.
    Insert { contact: f64 },
    /// Home: holding still.
    Hold,
}

/// The plan finished by feel (see the module).
#[derive(Debug, Clone)]
pub(super) struct Guided {
    plan: Plan,
    approach: Trajectory,
    tree: KinematicTree,
    chain: Chain,
    solver: IkSolver,
    q: [f64; 7],
    target: Vector3<f64>,
    phase: Phase,
    last_sample: f64,
    sample_dt: f64,
    spiral_angle: f64,
    yielded: Vector2<f64>,
    sag: Option<Vector2<f64>>,
    dipped: bool,
    finished: Option<f64>,
}

impl Guided {
    /// The guided demonstrator of a built scene, its plan drawn from `rng`.
    pub(super) fn new(scene: &TaskScene, rng: &mut ChaCha8Rng) -> Result<Self, TaskError> {
        let plan = plan(scene, rng);
        let tree = scene.panda.tree().clone();
        let unreachable = |via: &str| {
            let via = via.to_string();
            move |source| TaskError::Unreachable {
                task: TASK,
                via,
                source,
            }
        };
        let chain = tree
            .chain_to(panda::TCP_FRAME)
            .map_err(unreachable("tcp chain"))?;
        let sample_dt = scene.world.dt() * scene.world.clock().steps_per_sensor() as f64;
        let script = Script {
            q0: panda::READY,
            width0: 0.0,
            segments: plan.approach.clone(),
        };
        let approach = script.sample(TASK, &tree, &chain, sample_dt)?;
        let q = *approach.q.last().unwrap_or(&panda::READY);
        let target = plan.belief + Vector3::new(0.0, 0.0, TIP + ABOVE);
        Ok(Self {
            plan,
            approach,
            tree,
            chain,
            solver: IkSolver {
                restarts: 4,
                ..IkSolver::default()
            },
            q,
            target,
            phase: Phase::Descend,
            last_sample: f64::NEG_INFINITY,
            sample_dt,
            spiral_angle: 0.0,
            yielded: Vector2::zeros(),
            sag: None,
            dipped: false,
            finished: None,
        })
    }

    /// One sensor sample's worth of the guided phases, then the IK of the new target.
    fn update(&mut self, scene: &TaskScene, s: &PandaSensors) -> Result<(), TaskError> {
        let dt = self.sample_dt;
        let r = scene.panda.sensor_pose().rotation;
        let force = r * Vector3::new(s.wrench[0], s.wrench[1], s.wrench[2]);
        // The hand presses down with −force.z; the surface pushes it sideways with
        // −force.xy, and the hand yields that way.
        let push = -force.z;
        let tcp = scene.panda.tcp_pose().translation.vector;
        let tcp_z = tcp.z;
        // At the first sample after the approach (the arm still), the arm's sag under
        // gravity: where the TCP is against where it was sent. Sent targets lead by it.
        let sag = *self.sag.get_or_insert_with(|| self.target.xy() - tcp.xy());
        let mut press = |v: f64| {
            let share = ((self.plan.push - push) / self.plan.push).clamp(-1.0, 1.0);
            self.target.z -= v * dt * share;
        };
        match self.phase {
            Phase::Descend => {
                self.target.z -= self.plan.descend * dt;
                if push > CONTACT_FORCE {
                    self.phase = Phase::Search { contact: tcp_z };
                }
            }
            Phase::Search { contact } => {
                press(0.005);
                // A side force well above the flat top's friction is the chamfer pushing
                // the peg towards the axis, and a dip below the first contact means its end
                // is over the chamfer (for good: the spiral stops there): then yield to
                // the force; else spiral on (not yielding to the friction, which would
                // only drag the spiral).
                let side = force.xy().norm() > SIDE_SHARE * push.max(0.0);
                self.dipped |= tcp_z < contact - DIP;
                if side || self.dipped {
                    self.yield_to(&force);
                } else {
                    self.spiral_step(dt);
                }
                if tcp_z < contact - DROP {
                    self.phase = Phase::Insert { contact };
                }
            }
            Phase::Insert { contact } => {
                press(0.015);
                self.yield_to(&force);
                if tcp_z <= contact - self.plan.depth {
                    self.phase = Phase::Hold;
                    self.finished = Some(s.time + HOLD);
                }
            }
            Phase::Hold => return Ok(()),
        }
        let xy = self.plan.belief.xy() + self.spiral_offset() + self.yielded + sag;
        self.target.x = xy.x;
        self.target.y = xy.y;
        let sol = self
            .solver
            .solve(
                &self.tree,
                &self.chain,
                &down_pose(self.target, 0.0),
                &self.q,
            )
            .map_err(|source| TaskError::Unreachable {
                task: TASK,
                via: "guided insertion".into(),
                source,
            })?;
        self.q.copy_from_slice(&sol.q);
        Ok(())
    }

    /// Advances the spiral by `dt` at the plan's speed (restarting it past [`REACH`]).
    fn spiral_step(&mut self, dt: f64) {
        self.spiral_angle += self.plan.spiral.1 * dt / self.spiral_radius().max(1e-3);
        if self.spiral_radius() > REACH {
            self.spiral_angle = 0.0;
        }
    }

    /// The spiral's radius at its angle: a pitch per turn.
    fn spiral_radius(&self) -> f64 {
        self.plan.spiral.0 * self.spiral_angle / std::f64::consts::TAU
    }

    /// Where the spiral has taken the target from the believed axis.
    fn spiral_offset(&self) -> Vector2<f64> {
        Vector2::new(self.spiral_angle.cos(), self.spiral_angle.sin()) * self.spiral_radius()
    }

    /// Yields sideways to the side force the hand feels, the target staying within
    /// [`REACH`] of the believed axis.
    fn yield_to(&mut self, force: &Vector3<f64>) {
        self.yielded -= force.xy() * YIELD;
        let spiral = self.spiral_offset();
        let total = spiral + self.yielded;
        let n = total.norm();
        if n > REACH {
            self.yielded = total * (REACH / n) - spiral;
        }
    }
}

impl Demonstrator for Guided {
    fn command(&mut self, scene: &TaskScene) -> Result<([f64; 7], f64), TaskError> {
        let t = scene.world.time();
        if t < self.approach.duration() - 1e-9 {
            return Ok((self.approach.at(t).0, 0.0));
        }
        if let Some(s) = scene.panda.sensors().copied()
            && s.time > self.last_sample + 1e-9
        {
            self.last_sample = s.time;
            self.update(scene, &s)?;
        }
        Ok((self.q, 0.0))
    }

    fn finished_at(&self) -> Option<f64> {
        self.finished
    }
}
