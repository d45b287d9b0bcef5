//! `dpl reproduce`.

use clap::{Args, ValueEnum};
use dpl_testbed::pipeline::reproduce::k8s::K8sOptions;
use dpl_testbed::pipeline::reproduce::protocol::Family;
use dpl_testbed::pipeline::reproduce::slurm::SlurmOptions;
use dpl_testbed::pipeline::reproduce::{Launcher, Profile, ReproduceOptions, reproduce, run_job};
use std::path::PathBuf;

/// Where `dpl reproduce` runs its plan's jobs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum LauncherKind {
    /// Here, on `--train-jobs` workers.
    Local,
    /// Nowhere: write DIR/plan.json for `--job` runs started by hand or another tool.
    Plan,
    /// One Slurm job array per stage (`sbatch`).
    Slurm,
    /// Kubernetes manifests (one Indexed Job per stage) in DIR/k8s/, with apply.sh.
    K8s,
}

/// Which placements `dpl reproduce` evaluates at.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum PlacementsArg {
    /// The test family (seeds 20000 + training seed): the numbers to report.
    Test,
    /// The development family (seeds 1000 + training seed): a study that chooses a
    /// setting; its report says it is not a result.
    Development,
}

/// Run the whole pipeline (demos → train → select → eval → report) for tasks × models ×
/// seeds.
#[derive(Debug, Args)]
pub struct ReproduceArgs {
    /// quick (a 2-core CPU machine, minutes), standard (three seeds at 64 px, hours),
    /// paper (Table I and the paper's training length) or smoke (seconds, for tests of the
    /// pipeline). Default: quick; with --job, the plan's.
    #[arg(long, value_enum)]
    profile: Option<Profile>,
    /// Tasks, comma-separated (default: picking, drawer and door; drawer for smoke).
    #[arg(long, value_delimiter = ',')]
    tasks: Vec<String>,
    /// Models, comma-separated.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "i,ii,iii")]
    models: Vec<dpl_model::Variant>,
    /// Training seeds per task × model (default: 3 for standard, else 1).
    #[arg(long)]
    seeds: Option<usize>,
    /// Sweep: demonstrations per task, comma-separated (`24,96,384`; default: the
    /// profile's). Each count trains at equal compute: epochs scale with the training
    /// demonstrations. The report gets a table per swept axis.
    #[arg(long, value_delimiter = ',')]
    demos: Vec<usize>,
    /// Sweep: image sides in px, comma-separated (`32,64`; default: the profile's).
    #[arg(long, value_delimiter = ',')]
    image_size: Vec<u32>,
    /// A study: change one of the profile's settings (`epochs=30`, `select_from=20`,
    /// `lr_schedule=constant`; repeat it for several). The directory records the changed
    /// settings and the report names them. Choose settings with `--placements development`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    changes: Vec<String>,
    /// Where the evaluation's trials (and the scripted and replay references beside them)
    /// draw their placements from: test (the numbers to report) or development (for
    /// choosing settings; docs/evaluation.md).
    #[arg(long, value_enum, default_value_t = PlacementsArg::Test)]
    placements: PlacementsArg,
    /// Output directory (reused: finished jobs are skipped). For Slurm and Kubernetes, on
    /// a filesystem every node shares.
    #[arg(long)]
    out: PathBuf,
    /// Where the jobs run.
    #[arg(long, value_enum, default_value_t = LauncherKind::Local)]
    launcher: LauncherKind,
    /// Run one job of DIR/plan.json here (`train/3`; what a Slurm array element or a
    /// Kubernetes pod runs) and nothing else.
    #[arg(long, conflicts_with_all = ["tasks", "models", "seeds", "launcher", "demos", "image_size", "changes", "placements"])]
    job: Option<String>,
    /// Local workers, each with its own thread pool, each taking the ready job of the
    /// earliest stage, each training a child process of this executable (default: the
    /// cores, at most 3; on the 2-core EPYC-AVX2 two workers ran the quick profile in
    /// 1,163 s and three in 1,365 s, docs/performance.md).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..))]
    train_jobs: Option<u16>,
    /// Slurm: an extra `sbatch` argument for every stage (repeat it: `--sbatch-arg=--partition=gpu`).
    #[arg(long = "sbatch-arg", allow_hyphen_values = true)]
    sbatch_args: Vec<String>,
    /// Slurm: block until the report is written (or a job failed for good).
    #[arg(long)]
    wait: bool,
    /// Slurm: the dpl executable the jobs run (default: this one).
    #[arg(long)]
    dpl: Option<PathBuf>,
    #[command(flatten)]
    k8s: K8sArgs,
}

/// The `--launcher k8s` options.
#[derive(Debug, Args)]
struct K8sArgs {
    /// Kubernetes: the container image, with `dpl` on its PATH.
    #[arg(long, default_value = "dpl-testbed:latest")]
    image: String,
    /// Kubernetes: the prefix of the objects' names.
    #[arg(long, default_value = "dpl")]
    k8s_name: String,
    /// Kubernetes: the output volume claim's size.
    #[arg(long, default_value = "50Gi")]
    k8s_storage: String,
    /// Kubernetes: the claim's storage class (ReadWriteMany; default: the cluster's).
    #[arg(long)]
    k8s_storage_class: Option<String>,
    /// Kubernetes: where the claim is mounted in the pods (their --out).
    #[arg(long, default_value = "/data")]
    k8s_mount: String,
    /// Kubernetes: CPU request and limit per pod.
    #[arg(long, default_value = "2")]
    k8s_cpu: String,
    /// Kubernetes: memory request and limit per pod.
    #[arg(long, default_value = "8Gi")]
    k8s_memory: String,
    /// Kubernetes: nvidia.com/gpu per training pod (build the image with `--features cuda`
    /// and set BURN_DEVICE=cuda when writing the manifests).
    #[arg(long, default_value_t = 0)]
    k8s_gpus: u32,
    /// Kubernetes: a node selector label `key=value` for every pod (repeatable).
    #[arg(long)]
    k8s_node_selector: Vec<String>,
    /// Kubernetes: pods of a stage at once (0: all).
    #[arg(long, default_value_t = 0)]
    k8s_parallelism: usize,
}

impl K8sArgs {
    fn options(self) -> K8sOptions {
        K8sOptions {
            image: self.image,
            name: self.k8s_name,
            storage: self.k8s_storage,
            storage_class: self.k8s_storage_class,
            mount: self.k8s_mount,
            cpu: self.k8s_cpu,
            memory: self.k8s_memory,
            gpus: self.k8s_gpus,
            node_selector: self.k8s_node_selector,
            parallelism: self.k8s_parallelism,
        }
    }
}

/// Runs `dpl reproduce`.
pub fn run(args: ReproduceArgs) -> anyhow::Result<()> {
    let log = |line: &str| println!("{line}");
    if let Some(id) = &args.job {
        println!("{}", run_job(&args.out, id, args.profile, &log)?);
        return Ok(());
    }
    if args.launcher != LauncherKind::Slurm
        && (args.wait || !args.sbatch_args.is_empty() || args.dpl.is_some())
    {
        anyhow::bail!("--wait, --sbatch-arg and --dpl are options of --launcher slurm");
    }
    let profile = args.profile.unwrap_or(Profile::Quick);
    let launcher = match args.launcher {
        LauncherKind::Local => Launcher::Local {
            workers: args.train_jobs.map_or_else(default_workers, usize::from),
            // The trainings run as processes of this executable (where it can be named).
            exe: std::env::current_exe().ok(),
        },
        LauncherKind::Plan => Launcher::Plan,
        LauncherKind::Slurm => Launcher::Slurm(SlurmOptions {
            sbatch_args: args.sbatch_args,
            wait: args.wait,
            sbatch: None,
            dpl: args.dpl,
        }),
        LauncherKind::K8s => Launcher::Kubernetes(args.k8s.options()),
    };
    let summary = reproduce(&ReproduceOptions {
        profile,
        tasks: args.tasks,
        models: args.models,
        seeds: args.seeds.unwrap_or(profile.default_seeds()),
        demos: args.demos,
        image_sizes: args.image_size,
        changes: args.changes,
        placements: match args.placements {
            PlacementsArg::Test => Family::Test,
            PlacementsArg::Development => Family::Development,
        },
        out: args.out,
        launcher,
        log: Box::new(log),
    })?;
    println!("{summary}");
    Ok(())
}

/// The local launcher's workers when `--train-jobs` is not given: one per core, at most
/// three (each has its own thread pool; more workers than cores only interleave them).
fn default_workers() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get().min(3))
}
