use crate::SimError;

/// Rates of the fixed-step clock. All instants are derived from the physics step count,
/// so sensors and control never drift against the physics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClockConfig {
    /// Physics step in seconds (default 0.002 s; at most [`ClockConfig::MAX_DT`]).
    pub dt: f64,
    /// Sensor sampling rate in Hz (default 50 Hz, the paper's measurement rate).
    pub sensor_hz: f64,
    /// Control rate in Hz (default 10 Hz, the paper's model rate).
    pub control_hz: f64,
}

impl ClockConfig {
    /// The largest physics step accepted (5 ms).
    pub const MAX_DT: f64 = 0.005;
}

impl Default for ClockConfig {
    fn default() -> Self {
        Self {
            dt: 0.002,
            sensor_hz: 50.0,
            control_hz: 10.0,
        }
    }
}

/// What happened at one physics step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tick {
    /// Number of physics steps done so far (1 after the first step).
    pub step: u64,
    /// This step ends on a sensor sampling instant.
    pub sensor: bool,
    /// This step ends on a control instant (always also a sensor instant).
    pub control: bool,
}

/// A fixed-step clock: physics steps, and the sensor and control instants derived from them.
///
/// ```
/// use dpl_sim::{Clock, ClockConfig};
/// let mut clock = Clock::new(ClockConfig::default()).unwrap();
/// assert_eq!(clock.steps_per_sensor(), 10);
/// assert_eq!(clock.steps_per_control(), 50);
/// let ticks: Vec<_> = (0..50).map(|_| clock.advance()).collect();
/// assert_eq!(ticks.iter().filter(|t| t.sensor).count(), 5);
/// assert!(ticks[49].control);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Clock {
    config: ClockConfig,
    steps_per_sensor: u64,
    steps_per_control: u64,
    step: u64,
}

fn steps_per(what: &'static str, hz: f64, dt: f64) -> Result<u64, SimError> {
    if !hz.is_finite() || hz <= 0.0 {
        return Err(SimError::InvalidRate { what, hz });
    }
    let ratio = 1.0 / (hz * dt);
    let rounded = ratio.round();
    if rounded < 1.0 || (ratio - rounded).abs() > 1e-6 * ratio.max(1.0) {
        return Err(SimError::NotAMultiple {
            what,
            hz,
            dt,
            ratio,
        });
    }
    Ok(rounded as u64)
}

impl Clock {
    /// Validates the rates and creates a clock at t = 0.
    pub fn new(config: ClockConfig) -> Result<Self, SimError> {
        if !config.dt.is_finite() || config.dt <= 0.0 || config.dt > ClockConfig::MAX_DT + 1e-12 {
            return Err(SimError::InvalidStep {
                dt: config.dt,
                max: ClockConfig::MAX_DT,
            });
        }
        let steps_per_sensor = steps_per("sensor", config.sensor_hz, config.dt)?;
        let steps_per_control = steps_per("control", config.control_hz, config.dt)?;
        if !steps_per_control.is_multiple_of(steps_per_sensor) {
            return Err(SimError::ControlNotOnSensorGrid {
                sensor_steps: steps_per_sensor,
                control_steps: steps_per_control,
            });
        }
        Ok(Self {
            config,
            steps_per_sensor,
            steps_per_control,
            step: 0,
        })
    }

    /// The validated rates.
    pub fn config(&self) -> &ClockConfig {
        &self.config
    }

    /// Physics step in seconds.
    pub fn dt(&self) -> f64 {
        self.config.dt
    }

    /// Physics steps per sensor sample.
    pub fn steps_per_sensor(&self) -> u64 {
        self.steps_per_sensor
    }

    /// Physics steps per control update.
    pub fn steps_per_control(&self) -> u64 {
        self.steps_per_control
    }

    /// Sensor samples per control update.
    pub fn sensors_per_control(&self) -> u64 {
        self.steps_per_control / self.steps_per_sensor
    }

    /// Physics steps done.
    pub fn step_count(&self) -> u64 {
        self.step
    }

    /// Simulated time in seconds (step count × dt, so it never accumulates rounding error).
    pub fn time(&self) -> f64 {
        self.step as f64 * self.config.dt
    }

    /// Counts one physics step and reports which instants it ends on.
    pub fn advance(&mut self) -> Tick {
        self.step += 1;
        Tick {
            step: self.step,
            sensor: self.step.is_multiple_of(self.steps_per_sensor),
            control: self.step.is_multiple_of(self.steps_per_control),
        }
    }
}
