//! The bad-input sweep: malformed inputs in seven families — URDFs, meshes, props, config
//! TOML and settings, datasets, checkpoints and command-line arguments, one test each.
//! Every case must fail with a clear message (naming what is wrong), a non-zero exit code
//! and no panic, and leave every file that existed before untouched (outputs are never
//! overwritten by a failed command). The families share one real dataset and one real run,
//! built once and corrupted in copies.

#![allow(clippy::unwrap_used)] // Tests unwrap: a failure is the assertion.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

mod common;
use common::{copy_dir, dpl, files, ok};

fn s(p: &Path) -> String {
    p.to_str().unwrap().to_string()
}

/// A real picking dataset (6 demonstrations at 16 px) and a one-epoch run of model (i) on
/// it, built once for every family of this file.
struct Fixture {
    data: PathBuf,
    run: PathBuf,
}

fn fixture() -> &'static Fixture {
    static FIXTURE: OnceLock<Fixture> = OnceLock::new();
    FIXTURE.get_or_init(|| {
        let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("bad_inputs_fixture");
        let _ = std::fs::remove_dir_all(&root);
        let (data, run) = (root.join("data"), root.join("run"));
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
        Fixture { data, run }
    })
}

/// One malformed input: its name, the `dpl` arguments, and what the message must name.
type Case = (&'static str, Vec<String>, Vec<&'static str>);

fn args(a: &[&str]) -> Vec<String> {
    a.iter().map(ToString::to_string).collect()
}

/// A family's own directory, holding earlier outputs that no failed command may touch.
struct Family {
    dir: tempfile::TempDir,
}

impl Family {
    fn new() -> Self {
        let family = Self {
            dir: tempfile::tempdir().unwrap(),
        };
        family.write("existing/keep.txt", b"an earlier result");
        family.write("existing/report.json", b"{\"earlier\": true}");
        family.write("existing/frame.png", b"earlier png");
        family
    }

    fn root(&self) -> &Path {
        self.dir.path()
    }

    /// Writes `bytes` to `name` under the family's root; returns the path.
    fn write(&self, name: &str, bytes: &[u8]) -> String {
        let p = self.root().join(name);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(&p, bytes).unwrap();
        s(&p)
    }

    /// An existing output of the family.
    fn existing(&self, name: &str) -> String {
        s(&self.root().join("existing").join(name))
    }

    /// A path under the root that does not exist (and must not after the case).
    fn new_path(&self, name: &str) -> String {
        s(&self.root().join("new").join(name))
    }

    /// Runs every case and checks it: failed, no panic, the needles named, nothing under
    /// the family's root or the shared fixture changed.
    fn check(&self, cases: &[Case]) {
        let shared = fixture();
        let before = (files(self.root()), files(&shared.data), files(&shared.run));
        let mut problems = Vec::new();
        for (name, argv, needles) in cases {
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
            let after = (files(self.root()), files(&shared.data), files(&shared.run));
            if after != before {
                problems.push(format!("{name}: changed, added or removed a file"));
            }
        }
        assert!(problems.is_empty(), "{}", problems.join("\n"));
    }
}

/// A URDF with one box link `a`, a child `b` and a joint `j`.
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
const LIMIT: &str = r#"<limit lower="-1" upper="1" effort="1" velocity="1"/>"#;

fn joint(kind: &str, extra: &str) -> String {
    format!(r#"<joint name="j" type="{kind}"><parent link="a"/><child link="b"/>{extra}</joint>"#)
}

fn robot_info(urdf: &str) -> Vec<String> {
    args(&["robot", "info", "--urdf", urdf])
}

#[test]
fn bad_urdfs() {
    let f = Family::new();
    let u = |name: &str, text: String| f.write(&format!("urdf/{name}.urdf"), text.as_bytes());
    let ok_link = link(BOX, "1", INERTIA);
    let limits = r#"<axis xyz="0 0 1"/><limit lower="2" upper="1" effort="1" velocity="1"/>"#;
    let parent =
        r#"<joint name="j" type="fixed"><parent link="nowhere"/><child link="b"/></joint>"#;
    let bad_inertia = r#"ixx="-1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1""#;
    let cases: Vec<Case> = vec![
        (
            "urdf: missing file",
            robot_info("/no/such.urdf"),
            vec!["/no/such.urdf"],
        ),
        (
            "urdf: malformed XML",
            robot_info(&u("malformed", "<robot name='x'><link name='a'>".into())),
            vec!["malformed.urdf", "malformed"],
        ),
        (
            "urdf: lower > upper",
            robot_info(&u("limits", urdf(&ok_link, &joint("revolute", limits)))),
            vec!["joint `j`", "lower limit 2 > upper limit 1"],
        ),
        (
            "urdf: negative mass",
            robot_info(&u(
                "mass",
                urdf(&link(BOX, "-1", INERTIA), &joint("fixed", "")),
            )),
            vec!["link `a`", "mass = -1"],
        ),
        (
            "urdf: unknown parent",
            robot_info(&u("parent", urdf(&ok_link, parent))),
            vec!["parent.urdf", "nowhere"],
        ),
        (
            "urdf: duplicate link",
            robot_info(&u(
                "duplicate",
                format!(r#"<robot name="r">{ok_link}{ok_link}</robot>"#),
            )),
            vec!["duplicate.urdf", "`a`"],
        ),
        (
            "urdf: zero axis",
            robot_info(&u(
                "axis",
                urdf(
                    &ok_link,
                    &joint("revolute", &format!(r#"<axis xyz="0 0 0"/>{LIMIT}"#)),
                ),
            )),
            vec!["axis.urdf", "axis"],
        ),
        (
            "urdf: negative inertia",
            robot_info(&u(
                "inertia",
                urdf(&link(BOX, "1", bad_inertia), &joint("fixed", "")),
            )),
            vec!["inertia.urdf", "link `a`"],
        ),
    ];
    f.check(&cases);
}

#[test]
fn bad_meshes() {
    let f = Family::new();
    let mesh = |name: &str, file: &str| {
        let text = urdf(
            &link(&format!(r#"<mesh filename="{file}"/>"#), "1", INERTIA),
            &joint("fixed", ""),
        );
        robot_info(&f.write(&format!("urdf/{name}.urdf"), text.as_bytes()))
    };
    f.write("urdf/part.ply", b"ply");
    f.write("urdf/broken.stl", b"solid x\n facet garbage\n");
    let cases: Vec<Case> = vec![
        (
            "mesh: missing",
            mesh("mesh_missing", "gone.stl"),
            vec!["gone.stl", "not found"],
        ),
        (
            "mesh: unsupported format",
            mesh("mesh_format", "part.ply"),
            vec!["part.ply", "unsupported format"],
        ),
        (
            "mesh: unparseable",
            mesh("mesh_garbage", "broken.stl"),
            vec!["broken.stl"],
        ),
        (
            "mesh: unknown package",
            mesh("mesh_package", "package://no_such_pkg/meshes/a.stl"),
            vec!["no_such_pkg"],
        ),
    ];
    f.check(&cases);
}

#[test]
fn bad_props() {
    let f = Family::new();
    let u = |name: &str, text: String| f.write(&format!("urdf/{name}.urdf"), text.as_bytes());
    let ok_link = link(BOX, "1", INERTIA);
    let slide = r#"<axis xyz="1 0 0"/><limit lower="0.3" upper="0.0" effort="1" velocity="1"/>"#;
    let prop_loop = format!(
        r#"<robot name="r">{ok_link}<link name="b"/>
        <joint name="j1" type="fixed"><parent link="a"/><child link="b"/></joint>
        <joint name="j2" type="fixed"><parent link="b"/><child link="a"/></joint></robot>"#
    );
    let nan_box = link("<box size='0.1 nan 0.1'/>", "1", INERTIA);
    let cases: Vec<Case> = vec![
        (
            "prop: inverted slide limits",
            robot_info(&u("prop_slide", urdf(&ok_link, &joint("prismatic", slide)))),
            vec!["prop_slide.urdf", "joint `j`"],
        ),
        (
            "prop: NaN box size",
            robot_info(&u("prop_nan", urdf(&nan_box, &joint("fixed", "")))),
            vec!["prop_nan.urdf", "box size = NaN"],
        ),
        (
            "prop: kinematic loop",
            robot_info(&u("prop_loop", prop_loop)),
            vec!["prop_loop.urdf"],
        ),
    ];
    f.check(&cases);
}

/// `dpl train` of model (i) from `data` into the family's existing output directory.
fn train(f: &Family, data: &str, extra: &[&str]) -> Vec<String> {
    let out = s(&f.root().join("existing"));
    let mut v = args(&["train", "--data", data, "--model", "i", "--out", &out]);
    v.extend(args(extra));
    v
}

#[test]
fn bad_config_toml_and_settings() {
    let f = Family::new();
    let d = s(&fixture().data);
    let toml = |name: &str, text: &str| f.write(&format!("cfg/{name}.toml"), text.as_bytes());
    let cfg = |name, text| train(&f, &d, &["--config", &toml(name, text)]);
    let set = |value: &str| train(&f, &d, &["--set", value]);
    let cases: Vec<Case> = vec![
        (
            "toml: syntax",
            cfg("syntax", "[train\nepochs = 3\n"),
            vec!["syntax.toml"],
        ),
        (
            "toml: unknown key",
            cfg("unknown", "[train]\nepochz = 3\n"),
            vec!["unknown.toml", "train.epochz"],
        ),
        (
            "toml: wrong type",
            cfg("type", "[train]\nlearning_rate = \"fast\"\n"),
            vec!["type.toml", "learning_rate"],
        ),
        (
            "toml: out of range",
            cfg("range", "[train]\nbatch_size = 0\n"),
            vec!["range.toml", "batch_size"],
        ),
        (
            "toml: unknown section",
            cfg("section", "[trainer]\nepochs = 3\n"),
            vec!["section.toml", "trainer"],
        ),
        (
            "set: no `=`",
            set("train.epochs"),
            vec!["train.epochs", "key=value"],
        ),
        (
            "set: unknown key",
            set("model.pointz=3"),
            vec!["model.pointz"],
        ),
        (
            "set: bad value",
            set("train.learning_rate=-1"),
            vec!["learning_rate"],
        ),
    ];
    f.check(&cases);
}

/// A copy of the fixture's dataset under the family's root, `corrupt` applied to its
/// training split.
fn corrupt_data(f: &Family, name: &str, corrupt: impl Fn(&Path)) -> String {
    let d = f.root().join(name);
    copy_dir(&fixture().data, &d);
    corrupt(&d.join("train"));
    s(&d)
}

#[test]
fn bad_datasets() {
    let f = Family::new();
    let truncated = corrupt_data(&f, "d_truncated", |d| {
        let p = d.join("joints.npy");
        let b = std::fs::read(&p).unwrap();
        std::fs::write(&p, &b[..b.len() - 64]).unwrap();
    });
    let garbage = corrupt_data(&f, "d_garbage", |d| {
        std::fs::write(d.join("images.npy"), b"not an npy").unwrap();
    });
    let missing = corrupt_data(&f, "d_missing", |d| {
        std::fs::remove_file(d.join("torques.npy")).unwrap();
    });
    let no_manifest = corrupt_data(&f, "d_nomanifest", |d| {
        std::fs::remove_file(d.parent().unwrap().join("manifest.json")).unwrap();
    });
    let bad_manifest = corrupt_data(&f, "d_badmanifest", |d| {
        std::fs::write(d.parent().unwrap().join("manifest.json"), b"{ not json").unwrap();
    });
    let nan = corrupt_data(&f, "d_nan", |d| {
        // The last float of joints.npy becomes a NaN (little-endian f32).
        let p = d.join("joints.npy");
        let mut b = std::fs::read(&p).unwrap();
        let n = b.len();
        b[n - 4..].copy_from_slice(&f32::NAN.to_le_bytes());
        std::fs::write(&p, b).unwrap();
    });
    let cases: Vec<Case> = vec![
        (
            "dataset: no directory",
            train(&f, "/no/such/data", &[]),
            vec!["/no/such/data"],
        ),
        (
            "dataset: truncated array",
            train(&f, &truncated, &[]),
            vec!["joints.npy", "truncated"],
        ),
        (
            "dataset: garbage array",
            train(&f, &garbage, &[]),
            vec!["images.npy", "magic"],
        ),
        (
            "dataset: missing array",
            train(&f, &missing, &[]),
            vec!["torques.npy"],
        ),
        (
            "dataset: missing manifest",
            train(&f, &no_manifest, &[]),
            vec!["manifest.json"],
        ),
        (
            "dataset: garbage manifest",
            train(&f, &bad_manifest, &[]),
            vec!["manifest.json"],
        ),
        (
            "dataset: NaN sample",
            train(&f, &nan, &[]),
            vec!["joints.npy", "non-finite"],
        ),
    ];
    f.check(&cases);
}

#[test]
fn bad_checkpoints() {
    let f = Family::new();
    let ckpt = std::fs::read(fixture().run.join("model.ckpt")).unwrap();
    f.write("c_truncated/model.ckpt", &ckpt[..ckpt.len() / 2]);
    f.write("c_garbage/model.ckpt", b"definitely not a checkpoint");
    std::fs::create_dir_all(f.root().join("c_empty")).unwrap();
    let eval = |run: &str, task: &str| {
        let json = f.new_path("report.json");
        args(&[
            "eval", "--run", run, "--task", task, "--trials", "1", "--json", &json,
        ])
    };
    let dir = |name: &str| s(&f.root().join(name));
    let r = s(&fixture().run);
    let cases: Vec<Case> = vec![
        (
            "checkpoint: none in run",
            eval(&dir("c_empty"), "picking"),
            vec!["holds no checkpoint"],
        ),
        (
            "checkpoint: truncated",
            eval(&dir("c_truncated"), "picking"),
            vec!["model.ckpt"],
        ),
        (
            "checkpoint: garbage",
            eval(&dir("c_garbage"), "picking"),
            vec!["not a valid checkpoint"],
        ),
        (
            "checkpoint: other task",
            eval(&r, "drawer"),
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
        (
            "checkpoint: select on other task",
            args(&["select", "--run", &r, "--task", "door", "--trials", "1"]),
            vec!["trained on task `picking`"],
        ),
    ];
    f.check(&cases);
}

const Q_READY: &str =
    "0,-0.7853981633974483,0,-2.356194490192345,0,1.5707963267948966,0.7853981633974483";

/// `stress --task picking` with `extra`.
fn stress(extra: &[&str]) -> Vec<String> {
    let mut v = args(&["stress", "--task", "picking"]);
    v.extend(args(extra));
    v
}

/// One `eval` trial of the fixture's run with `extra`.
fn eval(extra: &[&str]) -> Vec<String> {
    let r = s(&fixture().run);
    let mut v = args(&["eval", "--run", &r, "--task", "picking", "--trials", "1"]);
    v.extend(args(extra));
    v
}

#[test]
fn bad_command_line_values() {
    let f = Family::new();
    let d = s(&fixture().data);
    let png = f.new_path("frame.png");
    let cases: Vec<Case> = vec![
        (
            "cli: unknown task",
            args(&["demos", "--task", "juggling", "--out", &f.new_path("data")]),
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
                &f.new_path("data"),
            ]),
            vec!["--num"],
        ),
        (
            "cli: unknown model",
            args(&[
                "train",
                "--data",
                &d,
                "--model",
                "iv",
                "--out",
                &f.new_path("run"),
            ]),
            vec!["invalid value 'iv'", "possible values: i, ii, iii"],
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
            "cli: fk frame",
            args(&["robot", "fk", "--q", Q_READY, "--frame", "nope"]),
            vec!["unknown frame `nope`"],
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
            stress(&["--episodes", "0"]),
            vec!["--episodes"],
        ),
        (
            "cli: stress inverted friction",
            stress(&["--friction", "1.2,0.8"]),
            vec!["friction range"],
        ),
        (
            "cli: stress bad yaw",
            stress(&["--yaw", "120"]),
            vec!["yaw"],
        ),
        (
            "cli: stress policy path",
            stress(&["--policy", "/no/run"]),
            vec!["/no/run", "scripted"],
        ),
        (
            "cli: bench kernels",
            args(&["bench", "train", "--kernels", "x"]),
            vec!["invalid value 'x'", "reference", "fast"],
        ),
    ];
    f.check(&cases);
}

#[test]
fn bad_eval_values() {
    let f = Family::new();
    f.check(&[
        (
            "cli: zero trials",
            eval(&["--trials", "0", "--json", &f.new_path("r.json")]),
            vec!["--trials"],
        ),
        (
            "cli: gif trials without gif",
            eval(&["--gif-trials", "1", "--json", &f.new_path("r.json")]),
            vec!["--gif <GIF>"],
        ),
        (
            "cli: zero gif trials",
            eval(&["--gif", &f.new_path("gifs"), "--gif-trials", "0"]),
            vec!["invalid value '0'", "--gif-trials"],
        ),
    ]);
}

/// Outputs that exist are refused without `--force`, before any work.
#[test]
fn existing_outputs_are_refused() {
    let f = Family::new();
    let (d, r) = (s(&fixture().data), s(&fixture().run));
    let existing_dir = s(&f.root().join("existing"));
    let report = f.existing("report.json");
    let cases: Vec<Case> = vec![
        (
            "cli: existing dataset",
            args(&["demos", "--task", "picking", "--num", "2", "--out", &d]),
            vec!["exists", "--force"],
        ),
        (
            "cli: existing run",
            args(&["train", "--data", &d, "--model", "i", "--out", &r]),
            vec!["already holds a run", "--resume"],
        ),
        (
            "cli: eval existing json",
            eval(&["--json", &report]),
            vec!["report.json", "exists", "--force"],
        ),
        (
            "cli: eval existing csv",
            eval(&["--csv", &f.existing("keep.txt")]),
            vec!["keep.txt", "exists", "--force"],
        ),
        (
            "cli: eval gif directory with files",
            eval(&["--gif", &existing_dir]),
            vec!["already holds files", "--force"],
        ),
        (
            "cli: predict into a directory with files",
            args(&["predict", "--run", &r, "--data", &d, "--out", &existing_dir]),
            vec!["already holds files", "--force"],
        ),
        (
            "cli: render existing png",
            args(&["render", "--out", &f.existing("frame.png")]),
            vec!["frame.png", "exists", "--force"],
        ),
        (
            "cli: stress existing report",
            stress(&["--episodes", "1", "--json", &report]),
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
                &f.existing("keep.txt"),
            ]),
            vec!["exists", "--force"],
        ),
    ];
    f.check(&cases);
}
