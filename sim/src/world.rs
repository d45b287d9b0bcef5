use crate::{Clock, ClockConfig, SimError, Tick, Visuals};
use rapier3d::prelude::*;

/// Rapier settings of the testbed.
///
/// The defaults are the ones measured to hold a friction grasp of a 0.1–1 kg cube and to
/// pull a drawer (Rapier's own defaults let a grasped cube slip out):
/// contact recycling off, 480 Hz contact softness, friction solved in the bias pass as
/// well, 4 solver iterations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhysicsSettings {
    /// Gravity along world z in m/s² (z is up; default −9.81).
    pub gravity_z: f64,
    /// Solver iterations per step (default 4; 2 is marginal for grasps).
    pub solver_iterations: usize,
    /// Natural frequency of the contact softness in Hz (default 480).
    pub contact_natural_frequency: f64,
    /// Damping ratio of the contact softness (default 10).
    pub contact_damping_ratio: f64,
    /// Keep stale contact points between steps (default `false`: required for grasps).
    pub contact_recycling: bool,
    /// Solve friction in the bias pass too (default `true`: stops a grasped object creeping).
    pub friction_in_bias_pass: bool,
}

impl Default for PhysicsSettings {
    fn default() -> Self {
        Self {
            gravity_z: -9.81,
            solver_iterations: 4,
            contact_natural_frequency: 480.0,
            contact_damping_ratio: 10.0,
            contact_recycling: false,
            friction_in_bias_pass: true,
        }
    }
}

impl PhysicsSettings {
    fn validate(&self) -> Result<(), SimError> {
        let check = |name, value: f64, ok: bool, reason| {
            if ok && value.is_finite() {
                Ok(())
            } else {
                Err(SimError::InvalidSetting {
                    name,
                    value,
                    reason,
                })
            }
        };
        check(
            "solver_iterations",
            self.solver_iterations as f64,
            (1..=64).contains(&self.solver_iterations),
            "must be between 1 and 64",
        )?;
        check(
            "contact_natural_frequency",
            self.contact_natural_frequency,
            self.contact_natural_frequency > 0.0,
            "must be > 0 Hz",
        )?;
        check(
            "contact_damping_ratio",
            self.contact_damping_ratio,
            self.contact_damping_ratio >= 0.0,
            "must be >= 0",
        )?;
        check("gravity_z", self.gravity_z, true, "must be finite")
    }

    fn integration_parameters(&self, dt: f64) -> IntegrationParameters {
        let softness = SpringCoefficients::new(
            self.contact_natural_frequency as Real,
            self.contact_damping_ratio as Real,
        );
        IntegrationParameters {
            dt: dt as Real,
            num_solver_iterations: self.solver_iterations,
            contact_softness: softness,
            contact_recycling: self.contact_recycling,
            friction_in_bias_pass: self.friction_in_bias_pass,
            ..IntegrationParameters::default()
        }
    }
}

/// Something that acts on the world around each physics step (a joint servo, a sensor).
///
/// [`World::step_with`] calls [`Controller::pre_step`] before and [`Controller::post_step`]
/// after the Rapier step, with the clock's [`Tick`] so sensing can follow the sensor rate.
pub trait Controller {
    /// Called before the physics step: set motor targets, apply forces.
    fn pre_step(&mut self, physics: &mut PhysicsWorld, dt: f64);
    /// Called after the physics step with the tick it ended on.
    fn post_step(&mut self, physics: &PhysicsWorld, dt: f64, tick: Tick);
}

/// Builder of a [`World`].
#[derive(Debug, Clone, Default)]
pub struct WorldBuilder {
    clock: ClockConfig,
    physics: PhysicsSettings,
    seed: u64,
}

impl WorldBuilder {
    /// Defaults: 2 ms physics, 50 Hz sensors, 10 Hz control, grasp-capable settings, seed 0.
    pub fn new() -> Self {
        Self::default()
    }

    /// Sets the clock rates.
    pub fn clock(mut self, clock: ClockConfig) -> Self {
        self.clock = clock;
        self
    }

    /// Sets the physics step in seconds (keeps the sensor and control rates).
    pub fn dt(mut self, dt: f64) -> Self {
        self.clock.dt = dt;
        self
    }

    /// Sets the Rapier settings.
    pub fn physics(mut self, physics: PhysicsSettings) -> Self {
        self.physics = physics;
        self
    }

    /// Sets the seed that everything random in this world (sensor noise, placements made
    /// from the world) derives from.
    pub fn seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    /// Validates the settings and builds an empty world.
    pub fn build(self) -> Result<World, SimError> {
        let clock = Clock::new(self.clock)?;
        self.physics.validate()?;
        let physics = PhysicsWorld {
            gravity: Vector::new(0.0, 0.0, self.physics.gravity_z as Real),
            integration_parameters: self.physics.integration_parameters(clock.dt()),
            ..PhysicsWorld::default()
        };
        Ok(World {
            physics,
            clock,
            settings: self.physics,
            seed: self.seed,
            visuals: Visuals::default(),
        })
    }
}

/// A Rapier world stepped by a fixed-step [`Clock`].
///
/// Stepping is deterministic: the same scene built and stepped the same way gives
/// bit-identical states (single-threaded Rapier, no wall-clock input).
pub struct World {
    physics: PhysicsWorld,
    clock: Clock,
    settings: PhysicsSettings,
    seed: u64,
    visuals: Visuals,
}

impl std::fmt::Debug for World {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("World")
            .field("clock", &self.clock)
            .field("settings", &self.settings)
            .field("seed", &self.seed)
            .field("bodies", &self.physics.bodies.len())
            .field("colliders", &self.physics.colliders.len())
            .finish()
    }
}

impl World {
    /// The Rapier sets, pipeline and parameters.
    pub fn physics(&self) -> &PhysicsWorld {
        &self.physics
    }

    /// Mutable access to the Rapier world, to insert bodies, colliders and joints.
    pub fn physics_mut(&mut self) -> &mut PhysicsWorld {
        &mut self.physics
    }

    /// How colliders are drawn.
    pub fn visuals(&self) -> &Visuals {
        &self.visuals
    }

    /// Mutable access to the visual registry.
    pub fn visuals_mut(&mut self) -> &mut Visuals {
        &mut self.visuals
    }

    /// The clock.
    pub fn clock(&self) -> &Clock {
        &self.clock
    }

    /// Physics step in seconds.
    pub fn dt(&self) -> f64 {
        self.clock.dt()
    }

    /// Simulated time in seconds.
    pub fn time(&self) -> f64 {
        self.clock.time()
    }

    /// The Rapier settings in force.
    pub fn settings(&self) -> &PhysicsSettings {
        &self.settings
    }

    /// The seed the world was built with.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// One physics step without controllers.
    pub fn step(&mut self) -> Tick {
        self.physics.step();
        self.clock.advance()
    }

    /// One physics step with a controller acting before and after it.
    pub fn step_with(&mut self, controller: &mut dyn Controller) -> Tick {
        let dt = self.clock.dt();
        controller.pre_step(&mut self.physics, dt);
        self.physics.step();
        let tick = self.clock.advance();
        controller.post_step(&self.physics, dt, tick);
        tick
    }

    /// The first dynamic body whose pose or velocity is not finite or whose speed exceeds
    /// `max_speed` (m/s or rad/s): a physics blow-up. `None` when the state is sane.
    pub fn find_blow_up(&self, max_speed: f64) -> Option<RigidBodyHandle> {
        self.physics.bodies.iter().find_map(|(handle, body)| {
            if !body.is_dynamic() {
                return None;
            }
            let p = body.position();
            let lin = body.linvel();
            let ang = body.angvel();
            let finite = p.translation.is_finite()
                && p.rotation.is_finite()
                && lin.is_finite()
                && ang.is_finite();
            let runaway = lin.length() as f64 > max_speed || ang.length() as f64 > max_speed;
            (!finite || runaway).then_some(handle)
        })
    }
}
