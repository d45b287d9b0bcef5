use thiserror::Error;

/// Errors of the simulation layer.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SimError {
    /// The physics step is not a positive finite number or is above the allowed maximum.
    #[error("physics step dt = {dt} s is invalid: it must be finite, > 0 and <= {max} s")]
    InvalidStep {
        /// The requested step in seconds.
        dt: f64,
        /// The largest step allowed.
        max: f64,
    },
    /// A rate is not a positive finite number.
    #[error("{what} rate {hz} Hz is invalid: it must be finite and > 0")]
    InvalidRate {
        /// Which rate (sensor, control).
        what: &'static str,
        /// The requested rate.
        hz: f64,
    },
    /// A rate's period is not an integer number of physics steps.
    #[error(
        "{what} period 1/{hz} s is not an integer multiple of the physics step {dt} s \
         (it would be {ratio:.4} steps); pick rates and a step that divide evenly"
    )]
    NotAMultiple {
        /// Which rate.
        what: &'static str,
        /// The rate in Hz.
        hz: f64,
        /// The physics step.
        dt: f64,
        /// period / dt.
        ratio: f64,
    },
    /// The control period is not an integer multiple of the sensor period.
    #[error(
        "control period ({control_steps} steps) is not a multiple of the sensor period \
         ({sensor_steps} steps): every control instant must also be a sensor instant"
    )]
    ControlNotOnSensorGrid {
        /// Physics steps per sensor sample.
        sensor_steps: u64,
        /// Physics steps per control update.
        control_steps: u64,
    },
    /// A physics setting is out of its valid range.
    #[error("physics setting `{name}` = {value} is invalid: {reason}")]
    InvalidSetting {
        /// Setting name.
        name: &'static str,
        /// The value given.
        value: f64,
        /// Why it is rejected.
        reason: &'static str,
    },
}
