//! `dpl reproduce --launcher slurm` on a real Slurm: a single-node cluster started from
//! Debian's packages (`slurm-wlm`, `munge`) in a temporary directory — `munged`,
//! `slurmctld` and `slurmd` with a generated `slurm.conf`, no systemd — and stopped when
//! the test ends. The smoke profile submitted with `--wait` gives the per-trial CSVs and
//! selections of the local launcher byte for byte; a job that fails is named with the
//! command that reruns it while the other runs finish, and the same command resumes.
//!
//! Needs root and the packages (`.ci/run` installs them). Where they are missing the test
//! fails with the install command, unless `DPL_SKIP_SLURM_TEST=1` says to skip it.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

mod common;

const DAEMONS: [&str; 5] = ["munged", "slurmctld", "slurmd", "sbatch", "sinfo"];
const SKIP: &str = "DPL_SKIP_SLURM_TEST";

/// A program on the PATH or in the system directories daemons live in.
fn program(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .chain(["/usr/sbin".into(), "/usr/bin".into(), "/sbin".into()])
        .map(|d| d.join(name))
        .find(|p| p.is_file())
}

/// The daemons this test started (killed, exactly those, when it ends) and their files.
struct Cluster {
    dir: tempfile::TempDir,
    conf: PathBuf,
    daemons: Vec<Child>,
}

impl Drop for Cluster {
    fn drop(&mut self) {
        for child in self.daemons.iter_mut().rev() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

impl Cluster {
    /// Starts munged, slurmctld and slurmd; `None` when the test is opted out.
    fn start() -> Option<Self> {
        let missing: Vec<&str> = DAEMONS
            .into_iter()
            .filter(|d| program(d).is_none())
            .collect();
        let root = Command::new("id")
            .arg("-u")
            .output()
            .is_ok_and(|o| o.stdout.starts_with(b"0\n"));
        if !missing.is_empty() || !root {
            let why = if root {
                format!("{} not installed", missing.join(", "))
            } else {
                "the test starts munged and slurmd, which needs root".to_string()
            };
            if std::env::var(SKIP).is_ok_and(|v| v == "1") {
                eprintln!("skipping the Slurm test ({why}; {SKIP}=1)");
                return None;
            }
            panic!(
                "the Slurm test needs a single-node Slurm: {why}. Install it with `apt-get install -y slurm-wlm munge` (as root), or set {SKIP}=1 to skip this test"
            );
        }
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        for sub in ["munge", "state", "spool", "log"] {
            std::fs::create_dir_all(d.join(sub)).unwrap();
        }
        let key = d.join("munge/munge.key");
        let mut bytes = vec![0; 1024];
        std::io::Read::read_exact(
            &mut std::fs::File::open("/dev/urandom").unwrap(),
            &mut bytes,
        )
        .unwrap();
        std::fs::write(&key, bytes).unwrap();
        set_mode(&key, 0o400);
        let socket = d.join("munge/munge.socket");
        let mut cluster = Self {
            conf: d.join("slurm.conf"),
            dir,
            daemons: vec![],
        };
        let d = cluster.dir.path().to_path_buf();
        cluster.spawn(
            "munged",
            &[
                "-F",
                "--force",
                &format!("--socket={}", socket.display()),
                &format!("--key-file={}", key.display()),
                &format!("--log-file={}", d.join("log/munged.log").display()),
                &format!("--pid-file={}", d.join("munge/munged.pid").display()),
                &format!("--seed-file={}", d.join("munge/seed").display()),
            ],
        );
        wait_for(|| socket.exists(), "munged's socket");
        std::fs::write(&cluster.conf, slurm_conf(&d, &socket)).unwrap();
        let conf = cluster.conf.display().to_string();
        cluster.spawn("slurmctld", &["-D", "-c", "-f", &conf]);
        cluster.spawn("slurmd", &["-D", "-f", &conf]);
        wait_for(
            || cluster.node_state().trim() == "idle",
            "the node to be idle",
        );
        Some(cluster)
    }

    fn spawn(&mut self, name: &str, args: &[&str]) {
        let log = std::fs::File::create(self.dir.path().join(format!("log/{name}.out"))).unwrap();
        let child = Command::new(program(name).unwrap())
            .args(args)
            .env("SLURM_CONF", &self.conf)
            .stdout(log.try_clone().unwrap())
            .stderr(log)
            .stdin(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("starting {name}: {e}"));
        self.daemons.push(child);
    }

    fn node_state(&self) -> String {
        let out = Command::new(program("sinfo").unwrap())
            .args(["-h", "-o", "%T"])
            .env("SLURM_CONF", &self.conf)
            .output()
            .unwrap();
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    /// `dpl reproduce` (smoke, models (i) and (iii)) into `out` with `extra` arguments,
    /// submitting to this cluster.
    fn reproduce(&self, out: &Path, extra: &[&str]) -> std::process::Output {
        let out = out.display().to_string();
        let mut args = vec![
            "reproduce",
            "--profile",
            "smoke",
            "--models",
            "i,iii",
            "--out",
            &out,
        ];
        args.extend(extra);
        common::command(&args)
            .env("SLURM_CONF", &self.conf)
            .output()
            .unwrap()
    }
}

#[cfg(unix)]
fn set_mode(path: &Path, mode: u32) {
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode)).unwrap();
}

fn wait_for(mut ready: impl FnMut() -> bool, what: &str) {
    let start = Instant::now();
    while !ready() {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "waited a minute for {what}"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// A slurm.conf for this machine as one node: its short host name, its CPUs, half its
/// memory (a RealMemory above the real value takes the node out of service), ports of its
/// own, every state and log file under `dir`, and the plugins that work without systemd
/// or cgroups.
fn slurm_conf(dir: &Path, socket: &Path) -> String {
    let host =
        String::from_utf8(Command::new("hostname").arg("-s").output().unwrap().stdout).unwrap();
    let host = host.trim();
    let cpus = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
    let meminfo = std::fs::read_to_string("/proc/meminfo").unwrap();
    let kb: u64 = meminfo
        .lines()
        .find_map(|l| l.strip_prefix("MemTotal:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap();
    let port = 20_000 + (std::process::id() % 20_000) * 2;
    let d = dir.display();
    format!(
        "ClusterName=dpltest\nSlurmctldHost={host}(127.0.0.1)\nSlurmctldPort={port}\nSlurmdPort={}\nSlurmUser=root\nAuthType=auth/munge\nAuthInfo=socket={}\nCredType=cred/munge\nStateSaveLocation={d}/state\nSlurmdSpoolDir={d}/spool\nSlurmctldPidFile={d}/slurmctld.pid\nSlurmdPidFile={d}/slurmd.pid\nSlurmctldLogFile={d}/log/slurmctld.log\nSlurmdLogFile={d}/log/slurmd.log\nProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\nJobAcctGatherType=jobacct_gather/none\nAccountingStorageType=accounting_storage/none\nMpiDefault=none\nSelectType=select/cons_tres\nSelectTypeParameters=CR_CPU\nReturnToService=2\nNodeName={host} NodeAddr=127.0.0.1 CPUs={cpus} RealMemory={} State=UNKNOWN\nPartitionName=main Nodes=ALL Default=YES MaxTime=INFINITE State=UP\n",
        port + 1,
        socket.display(),
        kb / 1024 / 2
    )
}

const COMPARED: [&str; 4] = [
    "eval/drawer_i_seed0.csv",
    "eval/drawer_iii_seed0.csv",
    "runs/drawer/i/seed0/selection.json",
    "runs/drawer/iii/seed0/selection.json",
];

#[test]
fn slurm_runs_the_plan_as_the_local_launcher_does_names_a_failed_job_and_resumes() {
    let Some(cluster) = Cluster::start() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let (local, slurm) = (tmp.path().join("local"), tmp.path().join("slurm"));
    let here = cluster.reproduce(&local, &[]);
    assert!(
        here.status.success(),
        "{}",
        String::from_utf8_lossy(&here.stderr)
    );
    // Run (iii)'s directory is a file: its training fails, (i) goes on to its evaluation.
    std::fs::create_dir_all(slurm.join("runs/drawer/iii")).unwrap();
    std::fs::write(slurm.join("runs/drawer/iii/seed0"), b"in the way").unwrap();
    let failed = cluster.reproduce(&slurm, &["--launcher", "slurm", "--wait"]);
    let message = String::from_utf8_lossy(&failed.stderr);
    assert!(!failed.status.success(), "{message}");
    let rerun = format!("--out {} --job train/1", slurm.display());
    for needle in [
        "train/1 (drawer/iii/seed0",
        "logs/train-1.out",
        &rerun,
        "resumes",
    ] {
        assert!(message.contains(needle), "`{needle}` not in: {message}");
    }
    assert!(
        slurm.join("eval/drawer_i_seed0.csv").is_file(),
        "run (i) did not finish"
    );
    let log = std::fs::read_to_string(slurm.join("logs/train-1.out")).unwrap();
    assert!(log.contains("seed0"), "{log}");
    // Out of the way, the same command resumes: only (iii)'s jobs do work.
    std::fs::remove_file(slurm.join("runs/drawer/iii/seed0")).unwrap();
    let resumed = cluster.reproduce(&slurm, &["--launcher", "slurm", "--wait"]);
    let stdout = String::from_utf8_lossy(&resumed.stdout);
    assert!(
        resumed.status.success(),
        "{}{stdout}",
        String::from_utf8_lossy(&resumed.stderr)
    );
    assert!(stdout.contains("report in"), "{stdout}");
    let train0 = std::fs::read_to_string(slurm.join("logs/train-0.out")).unwrap();
    assert!(train0.contains("train: done"), "{train0}");
    for file in COMPARED {
        assert!(
            std::fs::read(local.join(file)).unwrap() == std::fs::read(slurm.join(file)).unwrap(),
            "{file} differs between the local launcher and Slurm"
        );
    }
    let report = std::fs::read_to_string(slurm.join("report.md")).unwrap();
    assert!(
        report.contains("## Jobs") && report.contains("Critical path"),
        "{report}"
    );
    // A submission Slurm rejects stops the launch with sbatch's own message.
    let rejected = cluster.reproduce(
        &slurm,
        &["--launcher", "slurm", "--sbatch-arg=--partition=nowhere"],
    );
    let message = String::from_utf8_lossy(&rejected.stderr);
    assert!(!rejected.status.success());
    for needle in [
        "sbatch refused stage `demos`",
        "nowhere",
        "nothing finished is lost",
    ] {
        assert!(message.contains(needle), "`{needle}` not in: {message}");
    }
    assert!(
        slurm.join("report.md").is_file(),
        "the finished report was lost"
    );
}

/// Without `sbatch` on the PATH a launch is refused, naming it, before anything is
/// written; `--job` on a directory without a plan is refused too. (No cluster needed.)
#[test]
fn a_launch_without_sbatch_is_refused_before_anything_is_written() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let out_arg = out.display().to_string();
    let args = [
        "reproduce",
        "--profile",
        "smoke",
        "--out",
        &out_arg,
        "--launcher",
        "slurm",
    ];
    let refused = common::command(&args)
        .env("PATH", tmp.path())
        .output()
        .unwrap();
    let message = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success());
    assert!(
        message.contains("`sbatch`, which is not on the PATH"),
        "{message}"
    );
    assert!(!out.exists(), "the refused launch created its directory");
    let job = common::dpl(&["reproduce", "--out", &out_arg, "--job", "train/0"]);
    assert!(!job.status.success());
    assert!(String::from_utf8_lossy(&job.stderr).contains("holds no plan.json"));
}
