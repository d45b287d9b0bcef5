//! `dpl robot info|fk|gravity`.

use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use dpl_robots::hold::{HoldOptions, hold_pose};
use dpl_robots::{JointKind, KinematicTree, PackagePath, UrdfModel, panda};
use serde::Serialize;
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

fn resolve_frame(tree: &KinematicTree, frame: Option<&str>) -> String {
    match frame {
        None => tree.default_tip().to_string(),
        Some("tcp") if tree.link_index("tcp").is_none() => tree.default_tip().to_string(),
        Some(f) => f.to_string(),
    }
}

#[derive(Debug, Serialize)]
struct FkJson<'a> {
    frame: &'a str,
    xyz: [f64; 3],
    quat_wxyz: [f64; 4],
    rotation: &'a [[f64; 3]],
}

#[derive(Debug, Serialize)]
struct GravityJson<'a> {
    q: &'a [f64],
    torques: &'a [f64],
    joint_error: &'a [f64],
    joints: &'a [String],
    settled: bool,
    settle_time: f64,
}

#[derive(Debug, Serialize)]
struct LinkInfo {
    name: String,
    mass: f64,
    colliders: usize,
    visuals: usize,
}

#[derive(Debug, Serialize)]
struct JointInfo {
    name: String,
    #[serde(rename = "type")]
    kind: String,
    parent: String,
    child: String,
    lower: Option<f64>,
    upper: Option<f64>,
    effort: f64,
    velocity: f64,
}

#[derive(Debug, Serialize)]
struct RobotInfo {
    name: String,
    source: String,
    total_mass: f64,
    dof: usize,
    tool_frame: String,
    links: Vec<LinkInfo>,
    joints: Vec<JointInfo>,
}

fn info(model: &UrdfModel) -> anyhow::Result<RobotInfo> {
    let tree = model.tree();
    // Insert into a world: this loads every mesh and fails on one that does not parse.
    let mut world = dpl_sim::WorldBuilder::new().build()?;
    let handle = model.insert(&mut world, &dpl_robots::InsertOptions::default())?;
    Ok(RobotInfo {
        name: tree.name.clone(),
        source: model.source().display().to_string(),
        total_mass: tree.total_mass(),
        dof: tree.movable_joints().len(),
        tool_frame: tree.default_tip().to_string(),
        links: tree
            .links
            .iter()
            .zip(&handle.links)
            .map(|(l, h)| LinkInfo {
                name: l.name.clone(),
                mass: l.inertial.map_or(0.0, |i| i.mass),
                colliders: h.colliders.len(),
                visuals: l.visuals,
            })
            .collect(),
        joints: tree
            .joints
            .iter()
            .map(|j| {
                let limited = matches!(j.kind, JointKind::Revolute | JointKind::Prismatic);
                JointInfo {
                    name: j.name.clone(),
                    kind: j.kind.name().to_string(),
                    parent: tree.links[j.parent].name.clone(),
                    child: tree.links[j.child].name.clone(),
                    lower: limited.then_some(j.limits.lower),
                    upper: limited.then_some(j.limits.upper),
                    effort: j.limits.effort,
                    velocity: j.limits.velocity,
                }
            })
            .collect(),
    })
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
            let model = source.load()?;
            let info = info(&model)?;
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
            let model = source.load()?;
            let tree = model.tree();
            let frame = resolve_frame(tree, frame.as_deref());
            let chain = tree.chain_to(&frame)?;
            tree.check_chain_q(&chain, &q)?;
            let pose = tree.chain_fk(&chain, &q);
            let t = pose.translation.vector;
            let r = pose.rotation;
            let m = r.to_rotation_matrix().into_inner();
            let rows: Vec<[f64; 3]> = (0..3).map(|i| [m[(i, 0)], m[(i, 1)], m[(i, 2)]]).collect();
            if json {
                let out = FkJson {
                    frame: &frame,
                    xyz: [t.x, t.y, t.z],
                    quat_wxyz: [r.w, r.i, r.j, r.k],
                    rotation: &rows,
                };
                println!("{}", serde_json::to_string_pretty(&out)?);
            } else {
                println!("frame      {frame}");
                println!("xyz (m)    {:.6} {:.6} {:.6}", t.x, t.y, t.z);
                println!("quat wxyz  {:.6} {:.6} {:.6} {:.6}", r.w, r.i, r.j, r.k);
                for (i, row) in rows.iter().enumerate() {
                    let label = if i == 0 { "rotation" } else { "" };
                    println!(
                        "{label:<10} {:>9.6} {:>9.6} {:>9.6}",
                        row[0], row[1], row[2]
                    );
                }
            }
        }
        RobotCommand::Gravity { source, q, json } => {
            let q = parse_q(&q)?;
            let model = source.load()?;
            let tree = model.tree();
            let chain = tree.chain_to(tree.default_tip())?;
            let result = hold_pose(&model, &chain, &q, &HoldOptions::default())?;
            if json {
                let out = GravityJson {
                    q: &result.q,
                    torques: &result.torques,
                    joint_error: &result.joint_error,
                    joints: &result.joints,
                    settled: result.settled,
                    settle_time: result.settle_time,
                };
                println!("{}", serde_json::to_string_pretty(&out)?);
            } else {
                println!(
                    "{} after {:.2} s simulated",
                    if result.settled {
                        "settled"
                    } else {
                        "NOT settled (time limit)"
                    },
                    result.settle_time
                );
                println!(
                    "{:<22} {:>10} {:>12} {:>12}",
                    "joint", "q", "torque N·m", "error rad"
                );
                for i in 0..result.joints.len() {
                    println!(
                        "{:<22} {:>10.4} {:>12.4} {:>12.6}",
                        result.joints[i], result.q[i], result.torques[i], result.joint_error[i]
                    );
                }
            }
            if !result.settled {
                bail!("the robot did not come to rest within the time limit");
            }
        }
    }
    Ok(())
}
