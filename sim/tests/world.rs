//! The fixed-step clock and the world wrapper.

#![allow(clippy::unwrap_used)] // Tests unwrap: a failure is the assertion.

use dpl_sim::scene::{BoxBuilder, TableBuilder};
use dpl_sim::{Clock, ClockConfig, PhysicsSettings, SimError, WorldBuilder};

#[test]
fn default_clock_derives_sensor_and_control_instants_from_the_step() {
    let mut clock = Clock::new(ClockConfig::default()).unwrap();
    assert_eq!(
        (clock.steps_per_sensor(), clock.steps_per_control()),
        (10, 50)
    );
    assert_eq!(clock.sensors_per_control(), 5);
    let ticks: Vec<_> = (0..500).map(|_| clock.advance()).collect();
    assert_eq!(
        ticks.iter().filter(|t| t.sensor).count(),
        50,
        "50 Hz over 1 s"
    );
    assert_eq!(
        ticks.iter().filter(|t| t.control).count(),
        10,
        "10 Hz over 1 s"
    );
    assert!(
        ticks.iter().all(|t| !t.control || t.sensor),
        "control instants are sensor instants"
    );
    assert_eq!(clock.time(), 1.0);
}

#[test]
fn other_steps_that_divide_the_rates_are_accepted() {
    for dt in [0.001, 0.002, 0.004, 0.005] {
        let c = Clock::new(ClockConfig {
            dt,
            ..ClockConfig::default()
        })
        .unwrap();
        assert_eq!(c.steps_per_sensor() as f64 * dt, 0.02);
    }
}

#[test]
fn invalid_clocks_are_rejected_with_reasons() {
    let bad = |dt, sensor_hz, control_hz| {
        Clock::new(ClockConfig {
            dt,
            sensor_hz,
            control_hz,
        })
        .unwrap_err()
    };
    assert!(
        matches!(bad(0.01, 50.0, 10.0), SimError::InvalidStep { .. }),
        "dt above 5 ms"
    );
    assert!(matches!(bad(0.0, 50.0, 10.0), SimError::InvalidStep { .. }));
    assert!(matches!(
        bad(f64::NAN, 50.0, 10.0),
        SimError::InvalidStep { .. }
    ));
    assert!(matches!(
        bad(0.003, 50.0, 10.0),
        SimError::NotAMultiple { what: "sensor", .. }
    ));
    assert!(matches!(
        bad(0.002, 50.0, 0.0),
        SimError::InvalidRate {
            what: "control",
            ..
        }
    ));
    assert!(matches!(
        bad(0.002, 50.0, 20.0 / 3.0),
        SimError::NotAMultiple { .. } | SimError::ControlNotOnSensorGrid { .. }
    ));
    let e = bad(0.002, 50.0, 20.0);
    assert!(matches!(e, SimError::ControlNotOnSensorGrid { .. }), "{e}");
    assert!(
        bad(0.003, 50.0, 10.0)
            .to_string()
            .contains("not an integer multiple")
    );
}

#[test]
fn invalid_physics_settings_are_rejected() {
    let err = WorldBuilder::new()
        .physics(PhysicsSettings {
            solver_iterations: 0,
            ..PhysicsSettings::default()
        })
        .build()
        .unwrap_err();
    assert!(err.to_string().contains("solver_iterations"), "{err}");
}

#[test]
fn a_cube_settles_on_the_table_deterministically() {
    let run = || {
        let mut world = WorldBuilder::new().seed(3).build().unwrap();
        let table = TableBuilder::new().build(&mut world);
        let (cube, _) = BoxBuilder::cube(0.05, 0.1)
            .position([0.4, 0.0, 0.1])
            .build(&mut world);
        for _ in 0..1000 {
            world.step();
        }
        assert!(world.find_blow_up(100.0).is_none());
        let p = world.physics().bodies[cube].translation();
        assert!(
            (p.z as f64 - (table.top_z + 0.025)).abs() < 2e-3,
            "cube rests on the table: {p:?}"
        );
        [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()]
    };
    assert_eq!(run(), run());
}

#[test]
fn blow_up_detection_flags_runaway_bodies() {
    let mut world = WorldBuilder::new().build().unwrap();
    let (cube, _) = BoxBuilder::cube(0.05, 0.1).build(&mut world);
    assert_eq!(world.find_blow_up(100.0), None);
    world.physics_mut().bodies[cube]
        .set_linvel(dpl_sim::rapier3d::math::Vector::new(1e4, 0.0, 0.0), true);
    assert_eq!(world.find_blow_up(100.0), Some(cube));
}
