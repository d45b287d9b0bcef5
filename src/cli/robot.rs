//! `dpl robot info|fk|gravity`.

use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use dpl_robots::hold::HoldResult;
use dpl_robots::{PackagePath, UrdfModel, panda};
use dpl_testbed::robot::{self, FramePose, RobotInfo};
use std::path::PathBuf;

/// Which robot to load.
#[derive(Debug, Args)]
pub struct RobotSource {
    /// URDF file to load (default: the embedded Franka Panda).
    #[arg(long, value_name = "PATH")]
    urdf: Option<PathBuf>,
    /// Directory searched for `package://NAME/...` meshes (repeatable; searched before
    /// the entries of ROS_PACKAGE_PATH).
    #[arg(long = "package-path", value_name = "DIR")]
    package_path: Vec<PathBuf>,
}

impl RobotSource {
    fn load(&self) -> anyhow::Result<UrdfModel> {
        match &self.urdf {
            Some(path) => Ok(UrdfModel::from_file(
                path,
                &PackagePath::with_env(self.package_path.clone()),
            )?),
            None => Ok(panda::model().context("loading the embedded Panda")?),
        }
    }
}

#[derive(Debug, Subcommand)]
pub enum RobotCommand {
    /// List links (mass, colliders), joints (type, limits) and the default tool frame.
    Info {
        #[command(flatten)]
        source: RobotSource,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Pose of a frame in the base frame at joint positions q.
    Fk {
        #[command(flatten)]
        source: RobotSource,
        /// Joint positions of the chain to the frame, comma-separated (rad or m), e.g.
        /// 0,-0.785,0,-2.356,0,1.571,0.785.
        #[arg(long, value_name = "Q1,...", allow_hyphen_values = true)]
        q: String,
        /// Frame (link name; `tcp` means the default tool frame).
        #[arg(long, value_name = "NAME")]
        frame: Option<String>,
        /// Print JSON: {"frame", "xyz", "quat_wxyz", "rotation"}.
        #[arg(long)]
        json: bool,
    },
    /// Simulate holding q until still and print the measured joint torques.
    Gravity {
        #[command(flatten)]
        source: RobotSource,
        /// Joint positions of the chain to the tool frame, comma-separated.
        #[arg(long, value_name = "Q1,...", allow_hyphen_values = true)]
        q: String,
        /// Print JSON: {"q", "torques", "joint_error"}.
        #[arg(long)]
        json: bool,
    },
}

/// Parses `--q`: comma-separated finite numbers.
pub fn parse_q(text: &str) -> anyhow::Result<Vec<f64>> {
    let values: Vec<&str> = text.split(',').map(str::trim).collect();
    if values.iter().all(|v| v.is_empty()) {
        bail!(
            "--q is empty: give comma-separated joint positions, e.g. --q 0,-0.785,0,-2.356,0,1.571,0.785"
        );
    }
    values
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let x: f64 = v
                .parse()
                .map_err(|_| anyhow::anyhow!("--q value {} (`{v}`) is not a number", i + 1))?;
            if !x.is_finite() {
                bail!("--q value {} (`{v}`) is not finite", i + 1);
            }
            Ok(x)
        })
        .collect()
}

fn print_info(info: &RobotInfo) {
    println!("robot `{}` from {}", info.name, info.source);
    println!(
        "{} links, {} joints ({} movable), total mass {:.3} kg, tool frame `{}`",
        info.links.len(),
        info.joints.len(),
        info.dof,
        info.total_mass,
        info.tool_frame
    );
    println!(
        "\n{:<24} {:>9} {:>9} {:>7}",
        "link", "mass kg", "colliders", "visuals"
    );
    for l in &info.links {
        println!(
            "{:<24} {:>9.4} {:>9} {:>7}",
            l.name, l.mass, l.colliders, l.visuals
        );
    }
    println!(
        "\n{:<22} {:<10} {:<18} {:<18} {:>9} {:>9} {:>7} {:>7}",
        "joint", "type", "parent", "child", "lower", "upper", "effort", "vel"
    );
    let fmt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.4}"));
    for j in &info.joints {
        println!(
            "{:<22} {:<10} {:<18} {:<18} {:>9} {:>9} {:>7.1} {:>7.3}",
            j.name,
            j.kind,
            j.parent,
            j.child,
            fmt(j.lower),
            fmt(j.upper),
            j.effort,
            j.velocity
        );
    }
}

/// Runs a `dpl robot` command.
pub fn run(command: RobotCommand) -> anyhow::Result<()> {
    match command {
        RobotCommand::Info { source, json } => {
            let info = robot::info(&source.load()?)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&info)?);
            } else {
                print_info(&info);
            }
        }
        RobotCommand::Fk {
            source,
            q,
            frame,
            json,
        } => {
            let q = parse_q(&q)?;
            let pose = robot::forward_kinematics(&source.load()?, frame.as_deref(), &q)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&pose)?);
            } else {
                print_pose(&pose);
            }
        }
        RobotCommand::Gravity { source, q, json } => {
            let q = parse_q(&q)?;
            let hold = robot::gravity(&source.load()?, &q)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&hold)?);
            } else {
                print_hold(&hold);
            }
            if !hold.settled {
                bail!("the robot did not come to rest within the time limit");
            }
        }
    }
    Ok(())
}

fn print_pose(p: &FramePose) {
    let [x, y, z] = p.xyz;
    let [w, i, j, k] = p.quat_wxyz;
    println!("frame      {}", p.frame);
    println!("xyz (m)    {x:.6} {y:.6} {z:.6}");
    println!("quat wxyz  {w:.6} {i:.6} {j:.6} {k:.6}");
    for (n, row) in p.rotation.iter().enumerate() {
        let label = if n == 0 { "rotation" } else { "" };
        println!(
            "{label:<10} {:>9.6} {:>9.6} {:>9.6}",
            row[0], row[1], row[2]
        );
    }
}

fn print_hold(h: &HoldResult) {
    println!(
        "{} after {:.2} s simulated",
        if h.settled {
            "settled"
        } else {
            "NOT settled (time limit)"
        },
        h.settle_time
    );
    println!(
        "{:<22} {:>10} {:>12} {:>12}",
        "joint", "q", "torque N·m", "error rad"
    );
    for i in 0..h.joints.len() {
        println!(
            "{:<22} {:>10.4} {:>12.4} {:>12.6}",
            h.joints[i], h.q[i], h.torques[i], h.joint_error[i]
        );
    }
}
