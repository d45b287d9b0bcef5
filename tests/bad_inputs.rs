//! The bad-input sweep: a table of malformed inputs across URDFs, meshes, props, config
//! TOML, datasets, checkpoints and command-line arguments. Each must fail with a clear
//! message (naming what is wrong), a non-zero exit code, no panic — and leave every file
//! that existed before untouched (outputs are never overwritten by a failed command).

#![allow(clippy::unwrap_used)] // Tests unwrap: a failure is the assertion.

use std::path::Path;

mod common;
use common::{copy_dir, dpl, files, ok};

fn s(p: &Path) -> String {
    p.to_str().unwrap().to_string()
}

/// A URDF with one box link `a`, a child `b` and a joint `j`; `body` replaces parts.
fn urdf(link_a: &str, joint: &str) -> String {
    format!(r#"<robot name="r">{link_a}<link name="b"/>{joint}</robot>"#)
}

fn link(geometry: &str, mass: &str, inertia: &str) -> String {
    format!(
        r#"<link name="a"><inertial><mass value="{mass}"/><inertia {inertia}/></inertial>
        <collision><geometry>{geometry}</geometry></collision></link>"#
    )
}

const INERTIA: &str = r#"ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1""#;
const BOX: &str = "<box size='0.1 0.1 0.1'/>";

fn joint(kind: &str, extra: &str) -> String {
    format!(r#"<joint name="j" type="{kind}"><parent link="a"/><child link="b"/>{extra}</joint>"#)
}

const LIMIT: &str = r#"<limit lower="-1" upper="1" effort="1" velocity="1"/>"#;

#[test]
fn every_bad_input_fails_clearly_and_overwrites_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path();
    let write = |name: &str, bytes: &[u8]| -> String {
        let p = root.join(name);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(&p, bytes).unwrap();
        s(&p)
    };

    // A real dataset and a real run to corrupt, and existing outputs to protect.
    let data = root.join("data");
    ok(&[
        "demos",
        "--task",
        "picking",
        "--out",
        &s(&data),
        "--num",
        "6",
        "--image-size",
        "16",
    ]);
    let run = root.join("run");
    ok(&[
        "train",
        "--data",
        &s(&data),
        "--model",
        "i",
        "--out",
        &s(&run),
        "--epochs",
        "1",
        "--set",
        "train.batch_size=3",
    ]);
    let sentinel_dir = root.join("existing");
    write("existing/keep.txt", b"an earlier result");
    let report = write("existing/report.json", b"{\"earlier\": true}");
    let png = write("existing/frame.png", b"earlier png");

    let corrupt_data = |name: &str, f: &dyn Fn(&Path)| -> String {
        let d = root.join(name);
        copy_dir(&data, &d);
        f(&d.join("train"));
        s(&d)
    };
    let truncated = corrupt_data("d_truncated", &|d| {
        let p = d.join("joints.npy");
        let b = std::fs::read(&p).unwrap();
        std::fs::write(&p, &b[..b.len() - 64]).unwrap();
    });
    let garbage_npy = corrupt_data("d_garbage", &|d| {
        std::fs::write(d.join("images.npy"), b"not an npy").unwrap();
    });
    let missing_array = corrupt_data("d_missing", &|d| {
        std::fs::remove_file(d.join("torques.npy")).unwrap();
    });
    let no_manifest = corrupt_data("d_nomanifest", &|d| {
        std::fs::remove_file(d.parent().unwrap().join("manifest.json")).unwrap();
    });
    let bad_manifest = corrupt_data("d_badmanifest", &|d| {
        std::fs::write(d.parent().unwrap().join("manifest.json"), b"{ not json").unwrap();
    });
    let nan_data = corrupt_data("d_nan", &|d| {
        // Overwrite the last float of joints.npy with a NaN (little-endian f32).
        let p = d.join("joints.npy");
        let mut b = std::fs::read(&p).unwrap();
        let n = b.len();
        b[n - 4..].copy_from_slice(&f32::NAN.to_le_bytes());
        std::fs::write(&p, b).unwrap();
    });
    let ckpt = std::fs::read(run.join("model.ckpt")).unwrap();
    write("c_truncated/model.ckpt", &ckpt[..ckpt.len() / 2]);
    write("c_garbage/model.ckpt", b"definitely not a checkpoint");
    std::fs::create_dir_all(root.join("c_empty")).unwrap();
    let empty_run = s(&root.join("c_empty"));

    let toml = |name: &str, text: &str| write(&format!("cfg/{name}.toml"), text.as_bytes());
    let cfg_syntax = toml("syntax", "[train\nepochs = 3\n");
    let cfg_unknown = toml("unknown", "[train]\nepochz = 3\n");
    let cfg_type = toml("type", "[train]\nlearning_rate = \"fast\"\n");
    let cfg_range = toml("range", "[train]\nbatch_size = 0\n");
    let cfg_section = toml("section", "[trainer]\nepochs = 3\n");

    let u = |name: &str, text: String| write(&format!("urdf/{name}.urdf"), text.as_bytes());
    let ok_link = link(BOX, "1", INERTIA);
    let urdf_xml = u("malformed", "<robot name='x'><link name='a'>".into());
    let urdf_limits = u(
        "limits",
        urdf(
            &ok_link,
            &joint(
                "revolute",
                r#"<axis xyz="0 0 1"/><limit lower="2" upper="1" effort="1" velocity="1"/>"#,
            ),
        ),
    );
    let urdf_mass = u("mass", urdf(&link(BOX, "-1", INERTIA), &joint("fixed", "")));
    let urdf_parent = u(
        "parent",
        urdf(
            &ok_link,
            r#"<joint name="j" type="fixed"><parent link="nowhere"/><child link="b"/></joint>"#,
        ),
    );
    let urdf_dup = u(
        "duplicate",
        format!(r#"<robot name="r">{ok_link}{ok_link}</robot>"#),
    );
    let urdf_axis = u(
        "axis",
        urdf(
            &ok_link,
            &joint("revolute", &format!(r#"<axis xyz="0 0 0"/>{LIMIT}"#)),
        ),
    );
    let urdf_inertia = u(
        "inertia",
        urdf(
            &link(
                BOX,
                "1",
                r#"ixx="-1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1""#,
            ),
            &joint("fixed", ""),
        ),
    );
    let mesh = |name: &str, file: &str| {
        u(
            name,
            urdf(
                &link(&format!(r#"<mesh filename="{file}"/>"#), "1", INERTIA),
                &joint("fixed", ""),
            ),
        )
    };
    let mesh_missing = mesh("mesh_missing", "gone.stl");
    write("urdf/part.ply", b"ply");
    let mesh_format = mesh("mesh_format", "part.ply");
    write("urdf/broken.stl", b"solid x\n facet garbage\n");
    let mesh_garbage = mesh("mesh_garbage", "broken.stl");
    let mesh_package = mesh("mesh_package", "package://no_such_pkg/meshes/a.stl");
    // Props as a user would write them: an articulated cabinet and a free object.
    let prop_slide = u(
        "prop_slide",
        urdf(
            &ok_link,
            &joint(
                "prismatic",
                r#"<axis xyz="1 0 0"/><limit lower="0.3" upper="0.0" effort="1" velocity="1"/>"#,
            ),
        ),
    );
    let prop_nan = u(
        "prop_nan",
        urdf(
            &link("<box size='0.1 nan 0.1'/>", "1", INERTIA),
            &joint("fixed", ""),
        ),
    );
    let prop_loop = u(
        "prop_loop",
        format!(
            r#"<robot name="r">{ok_link}<link name="b"/>
            <joint name="j1" type="fixed"><parent link="a"/><child link="b"/></joint>
            <joint name="j2" type="fixed"><parent link="b"/><child link="a"/></joint></robot>"#
        ),
    );

    let d = s(&data);
    let r = s(&run);
    let out_run = s(&sentinel_dir);
    let q_ready =
        "0,-0.7853981633974483,0,-2.356194490192345,0,1.5707963267948966,0.7853981633974483";
    let train = |data: &str, extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = ["train", "--data", data, "--model", "i", "--out", &out_run]
            .iter()
            .map(|s| s.to_string())
            .collect();
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let robot = |urdf: &str| -> Vec<String> {
        vec!["robot".into(), "info".into(), "--urdf".into(), urdf.into()]
    };
    let args = |a: &[&str]| -> Vec<String> { a.iter().map(|s| s.to_string()).collect() };

    let cases: Vec<(&str, Vec<String>, Vec<&str>)> = vec![
        // URDF
        (
            "urdf: missing file",
            robot("/no/such.urdf"),
            vec!["/no/such.urdf"],
        ),
        (
            "urdf: malformed XML",
            robot(&urdf_xml),
            vec!["malformed.urdf", "malformed"],
        ),
        (
            "urdf: lower > upper",
            robot(&urdf_limits),
            vec!["joint `j`", "lower limit 2 > upper limit 1"],
        ),
        (
            "urdf: negative mass",
            robot(&urdf_mass),
            vec!["link `a`", "mass = -1"],
        ),
        (
            "urdf: unknown parent",
            robot(&urdf_parent),
            vec!["parent.urdf", "nowhere"],
        ),
        (
            "urdf: duplicate link",
            robot(&urdf_dup),
            vec!["duplicate.urdf", "`a`"],
        ),
        (
            "urdf: zero axis",
            robot(&urdf_axis),
            vec!["axis.urdf", "axis"],
        ),
        (
            "urdf: negative inertia",
            robot(&urdf_inertia),
            vec!["inertia.urdf", "link `a`"],
        ),
        // Meshes
        (
            "mesh: missing",
            robot(&mesh_missing),
            vec!["gone.stl", "not found"],
        ),
        (
            "mesh: unsupported format",
            robot(&mesh_format),
            vec!["part.ply", "unsupported format"],
        ),
        (
            "mesh: unparseable",
            robot(&mesh_garbage),
            vec!["broken.stl"],
        ),
        (
            "mesh: unknown package",
            robot(&mesh_package),
            vec!["no_such_pkg"],
        ),
        // Props
        (
            "prop: inverted slide limits",
            robot(&prop_slide),
            vec!["prop_slide.urdf", "joint `j`"],
        ),
        (
            "prop: NaN box size",
            robot(&prop_nan),
            vec!["prop_nan.urdf", "box size = NaN"],
        ),
        (
            "prop: kinematic loop",
            robot(&prop_loop),
            vec!["prop_loop.urdf"],
        ),
        // Config TOML and settings
        (
            "toml: syntax",
            train(&d, &["--config", &cfg_syntax]),
            vec!["syntax.toml"],
        ),
        (
            "toml: unknown key",
            train(&d, &["--config", &cfg_unknown]),
            vec!["unknown.toml", "train.epochz"],
        ),
        (
            "toml: wrong type",
            train(&d, &["--config", &cfg_type]),
            vec!["type.toml", "learning_rate"],
        ),
        (
            "toml: out of range",
            train(&d, &["--config", &cfg_range]),
            vec!["range.toml", "batch_size"],
        ),
        (
            "toml: unknown section",
            train(&d, &["--config", &cfg_section]),
            vec!["section.toml", "trainer"],
        ),
        (
            "set: no `=`",
            train(&d, &["--set", "train.epochs"]),
            vec!["train.epochs", "key=value"],
        ),
        (
            "set: unknown key",
            train(&d, &["--set", "model.pointz=3"]),
            vec!["model.pointz"],
        ),
        (
            "set: bad value",
            train(&d, &["--set", "train.learning_rate=-1"]),
            vec!["learning_rate"],
        ),
        // Datasets
        (
            "dataset: no directory",
            train("/no/such/data", &[]),
            vec!["/no/such/data"],
        ),
        (
            "dataset: truncated array",
            train(&truncated, &[]),
            vec!["joints.npy", "truncated"],
        ),
        (
            "dataset: garbage array",
            train(&garbage_npy, &[]),
            vec!["images.npy", "magic"],
        ),
        (
            "dataset: missing array",
            train(&missing_array, &[]),
            vec!["torques.npy"],
        ),
        (
            "dataset: missing manifest",
            train(&no_manifest, &[]),
            vec!["manifest.json"],
        ),
        (
            "dataset: garbage manifest",
            train(&bad_manifest, &[]),
            vec!["manifest.json"],
        ),
        (
            "dataset: NaN sample",
            train(&nan_data, &[]),
            vec!["joints.npy", "non-finite"],
        ),
        // Checkpoints
        (
            "checkpoint: none in run",
            args(&[
                "eval", "--run", &empty_run, "--task", "picking", "--trials", "1",
            ]),
            vec!["holds no checkpoint"],
        ),
        (
            "checkpoint: truncated",
            args(&[
                "eval",
                "--run",
                &s(&root.join("c_truncated")),
                "--task",
                "picking",
                "--trials",
                "1",
            ]),
            vec!["model.ckpt"],
        ),
        (
            "checkpoint: garbage",
            args(&[
                "eval",
                "--run",
                &s(&root.join("c_garbage")),
                "--task",
                "picking",
                "--trials",
                "1",
            ]),
            vec!["not a valid checkpoint"],
        ),
        (
            "checkpoint: other task",
            args(&[
                "eval", "--run", &r, "--task", "drawer", "--trials", "1", "--json", &report,
            ]),
            vec!["trained on task `picking`", "not `drawer`"],
        ),
        (
            "checkpoint: stress on other task",
            args(&[
                "stress",
                "--policy",
                &r,
                "--task",
                "door",
                "--episodes",
                "1",
            ]),
            vec!["trained on task `picking`"],
        ),
        // Command-line arguments
        (
            "cli: unknown task",
            args(&[
                "demos",
                "--task",
                "juggling",
                "--out",
                &s(&root.join("new")),
            ]),
            vec!["unknown task `juggling`", "picking"],
        ),
        (
            "cli: zero demos",
            args(&[
                "demos",
                "--task",
                "drawer",
                "--num",
                "0",
                "--out",
                &s(&root.join("new")),
            ]),
            vec!["--num"],
        ),
        (
            "cli: existing dataset",
            args(&["demos", "--task", "picking", "--num", "2", "--out", &d]),
            vec!["exists", "--force"],
        ),
        (
            "cli: existing run",
            train(&d, &[])
                .into_iter()
                .map(|a| if a == out_run { r.clone() } else { a })
                .collect(),
            vec!["already holds a run", "--resume"],
        ),
        (
            "cli: zero trials",
            args(&[
                "eval", "--run", &r, "--task", "picking", "--trials", "0", "--json", &report,
            ]),
            vec!["--trials"],
        ),
        (
            "cli: unknown model",
            args(&["train", "--data", &d, "--model", "iv", "--out", &out_run]),
            vec!["unknown model `iv`"],
        ),
        (
            "cli: joint count",
            args(&["robot", "fk", "--q", "0,0,0"]),
            vec!["expected 7 joint values"],
        ),
        (
            "cli: joint out of limits",
            args(&["robot", "fk", "--q", "0,0,0,0.5,0,0,0"]),
            vec!["panda_joint4", "outside its limits"],
        ),
        (
            "cli: render size",
            args(&["render", "--size", "5000", "--out", &png]),
            vec!["5000"],
        ),
        (
            "cli: render joints",
            args(&["render", "--q", "0,0,x,0,0,0,0", "--out", &png]),
            vec!["not a number"],
        ),
        (
            "cli: stress zero episodes",
            args(&["stress", "--task", "picking", "--episodes", "0"]),
            vec!["--episodes"],
        ),
        (
            "cli: stress inverted friction",
            args(&["stress", "--task", "picking", "--friction", "1.2,0.8"]),
            vec!["friction range"],
        ),
        (
            "cli: stress bad yaw",
            args(&["stress", "--task", "picking", "--yaw", "120"]),
            vec!["yaw"],
        ),
        (
            "cli: stress policy path",
            args(&["stress", "--task", "picking", "--policy", "/no/run"]),
            vec!["/no/run", "scripted"],
        ),
        (
            "cli: stress existing report",
            args(&[
                "stress",
                "--task",
                "picking",
                "--episodes",
                "1",
                "--json",
                &report,
            ]),
            vec!["exists", "--force"],
        ),
        (
            "cli: replay existing gif",
            args(&[
                "stress",
                "replay",
                "--task",
                "picking",
                "--seed",
                "1",
                "--gif",
                &s(&root.join("existing/keep.txt")),
            ]),
            vec!["exists", "--force"],
        ),
        (
            "cli: bench kernels",
            args(&["bench", "train", "--kernels", "x"]),
            vec!["unknown kernels `x`"],
        ),
        (
            "cli: fk frame",
            args(&["robot", "fk", "--q", q_ready, "--frame", "nope"]),
            vec!["unknown frame `nope`"],
        ),
    ];
    assert!(cases.len() >= 30, "{} cases", cases.len());

    let before = files(root);
    let mut problems = Vec::new();
    for (name, argv, needles) in &cases {
        let argv: Vec<&str> = argv.iter().map(String::as_str).collect();
        let out = dpl(&argv);
        let stderr = String::from_utf8_lossy(&out.stderr).to_string();
        if out.status.success() {
            problems.push(format!("{name}: succeeded"));
            continue;
        }
        if stderr.contains("panicked") {
            problems.push(format!("{name}: panicked: {stderr}"));
        }
        for n in needles {
            if !stderr.contains(n) {
                problems.push(format!("{name}: `{}` should mention `{n}`", stderr.trim()));
            }
        }
        let after = files(root);
        for (path, bytes) in &before {
            if after.get(path) != Some(bytes) {
                problems.push(format!("{name}: {path} was changed or removed"));
            }
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}
