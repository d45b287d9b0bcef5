//! The `dpl` command line as a user runs it: outputs, JSON shapes, and clear errors with a
//! non-zero exit code on bad input.

#![allow(clippy::unwrap_used)] // Tests unwrap: a failure is the assertion.

use std::path::{Path, PathBuf};

const READY: &str =
    "0,-0.7853981633974483,0,-2.356194490192345,0,1.5707963267948966,0.7853981633974483";

mod common;
use common::{fails, ok};
use std::process::Command;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

fn toy_arm() -> String {
    fixtures()
        .join("ws/src/toy_arm_description/urdf/toy_arm.urdf")
        .display()
        .to_string()
}

#[test]
fn help_is_available_everywhere() {
    for args in [
        vec!["--help"],
        vec!["robot", "--help"],
        vec!["robot", "info", "--help"],
        vec!["robot", "fk", "--help"],
        vec!["robot", "gravity", "--help"],
        vec!["bench", "physics", "--help"],
    ] {
        let out = ok(&args);
        assert!(out.contains("Usage"), "{args:?}: {out}");
    }
}

#[test]
fn robot_info_lists_the_panda() {
    let out = ok(&["robot", "info"]);
    for n in [
        "panda_joint1",
        "panda_joint7",
        "panda_finger_joint1",
        "panda_tcp",
        "87.0",
    ] {
        assert!(out.contains(n), "missing {n}:\n{out}");
    }
    let json: serde_json::Value = serde_json::from_str(&ok(&["robot", "info", "--json"])).unwrap();
    assert_eq!(json["dof"], 9);
    assert_eq!(json["tool_frame"], "panda_tcp");
    let mass = json["total_mass"].as_f64().unwrap();
    assert!((mass - 19.72).abs() < 0.01, "{mass}");
}

/// `dpl` leaves with `_exit` after flushing (`cli::exit`: a normal exit ran Mesa's and
/// LLVM's teardown under their still-running threads and sometimes died with status 134):
/// the exit status is still the command's, 0 or 1, and what it printed arrives whole.
#[test]
fn the_exit_keeps_the_status_and_the_output() {
    let good = common::dpl(&["robot", "info", "--json"]);
    assert_eq!(good.status.code(), Some(0));
    let text = String::from_utf8(good.stdout).unwrap();
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(json["dof"], 9);
    let bad = common::dpl(&["robot", "info", "--urdf", "/no/such.urdf"]);
    assert_eq!(bad.status.code(), Some(1));
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.starts_with("error: ") && err.ends_with('\n'), "{err}");
}

#[test]
fn robot_fk_json_at_the_ready_pose() {
    let json: serde_json::Value =
        serde_json::from_str(&ok(&["robot", "fk", "--q", READY, "--json"])).unwrap();
    assert_eq!(json["frame"], "panda_tcp");
    let xyz: Vec<f64> = json["xyz"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    for (a, b) in xyz.iter().zip([0.3069, 0.0, 0.4869]) {
        assert!((a - b).abs() < 1e-3, "{xyz:?}");
    }
    assert_eq!(json["quat_wxyz"].as_array().unwrap().len(), 4);
    let rot = json["rotation"].as_array().unwrap();
    assert_eq!(rot.len(), 3);
    assert!(
        (rot[2][2].as_f64().unwrap() + 1.0).abs() < 1e-6,
        "tool points down"
    );
    // `tcp` is an alias of the default tool frame; other frames by link name.
    let alias: serde_json::Value = serde_json::from_str(&ok(&[
        "robot", "fk", "--q", READY, "--frame", "tcp", "--json",
    ]))
    .unwrap();
    assert_eq!(alias["xyz"], json["xyz"]);
    let hand: serde_json::Value = serde_json::from_str(&ok(&[
        "robot",
        "fk",
        "--q",
        READY,
        "--frame",
        "panda_hand",
        "--json",
    ]))
    .unwrap();
    assert!((hand["xyz"][2].as_f64().unwrap() - 0.5903).abs() < 1e-3);
    // A frame up the chain takes fewer joint values.
    ok(&["robot", "fk", "--q", "0.1,0.2", "--frame", "panda_link2"]);
}

#[test]
fn robot_gravity_reports_measured_torques() {
    let json: serde_json::Value =
        serde_json::from_str(&ok(&["robot", "gravity", "--q", READY, "--json"])).unwrap();
    let tau: Vec<f64> = json["torques"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(tau.len(), 7);
    assert!(
        (tau[1] + 4.0).abs() < 0.2 && (tau[3] - 22.0).abs() < 0.5,
        "{tau:?}"
    );
    assert_eq!(json["q"].as_array().unwrap().len(), 7);
    let err: Vec<f64> = json["joint_error"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!(err.iter().all(|e| e.abs() < 0.01), "{err:?}");
}

#[test]
fn third_party_urdf_through_package_path_and_environment() {
    let ws = fixtures().join("ws").display().to_string();
    let urdf = toy_arm();
    let out = ok(&["robot", "info", "--urdf", &urdf, "--package-path", &ws]);
    assert!(out.contains("toy_arm") && out.contains("tool0"), "{out}");
    let out = Command::new(env!("CARGO_BIN_EXE_dpl"))
        .args(["robot", "fk", "--urdf", &urdf, "--q", "0,0", "--json"])
        .env("ROS_PACKAGE_PATH", format!("/nonexistent:{ws}"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["frame"], "tool0");
    assert!((json["xyz"][2].as_f64().unwrap() - 0.65).abs() < 1e-9);
    fails(
        &["robot", "info", "--urdf", &urdf],
        &["package `toy_arm_description` not found", "--package-path"],
    );
}

#[test]
fn bad_input_gives_clear_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| {
        let p = tmp.path().join(name);
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    };
    fails(
        &["robot", "info", "--urdf", "/no/such.urdf"],
        &["/no/such.urdf", "cannot read"],
    );
    let bad_xml = write("bad.urdf", "<robot name='x'><link name='a'>");
    fails(
        &["robot", "info", "--urdf", &bad_xml],
        &["bad.urdf", "malformed"],
    );
    let link = |geom: &str, mass: &str, limits: &str| {
        format!(
            r#"<robot name="r"><link name="a"><inertial><mass value="{mass}"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
            <collision><geometry>{geom}</geometry></collision></link><link name="b"/>
            <joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
            <limit {limits} effort="1" velocity="1"/></joint></robot>"#
        )
    };
    let missing = write(
        "missing.urdf",
        &link(
            r#"<mesh filename="gone.stl"/>"#,
            "1",
            r#"lower="-1" upper="1""#,
        ),
    );
    fails(
        &["robot", "info", "--urdf", &missing],
        &["missing.urdf", "gone.stl", "not found"],
    );
    write("part.ply", "ply");
    let ply = write(
        "ply.urdf",
        &link(
            r#"<mesh filename="part.ply"/>"#,
            "1",
            r#"lower="-1" upper="1""#,
        ),
    );
    fails(
        &["robot", "info", "--urdf", &ply],
        &["ply.urdf", "unsupported format"],
    );
    let limits = write(
        "limits.urdf",
        &link("<box size='1 1 1'/>", "1", r#"lower="2" upper="1""#),
    );
    fails(
        &["robot", "info", "--urdf", &limits],
        &["limits.urdf", "joint `j`", "lower limit 2 > upper limit 1"],
    );
    let mass = write(
        "mass.urdf",
        &link("<box size='1 1 1'/>", "-1", r#"lower="-1" upper="1""#),
    );
    fails(
        &["robot", "info", "--urdf", &mass],
        &["mass.urdf", "link `a`", "mass = -1"],
    );
    fails(
        &["robot", "fk", "--q", READY, "--frame", "nope"],
        &["unknown frame `nope`", "panda_hand"],
    );
    fails(
        &["robot", "fk", "--q", "0,0,0"],
        &["expected 7 joint values", "got 3"],
    );
    fails(
        &["robot", "fk", "--q", "0,0,a,0,0,0,0"],
        &["--q value 3", "not a number"],
    );
    fails(
        &["robot", "fk", "--q", "0,0,0,0.5,0,0,0"],
        &["panda_joint4", "outside its limits"],
    );
    fails(
        &["robot", "gravity", "--q", "0,0"],
        &["expected 7 joint values"],
    );
    fails(&["robot", "fk"], &["--q"]);
}
