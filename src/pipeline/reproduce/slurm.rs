//! The Slurm launcher: one job array per stage of the plan, submitted with `sbatch`, each
//! element running `dpl reproduce --out DIR --job <stage>/$SLURM_ARRAY_TASK_ID` on whatever
//! node Slurm gives it (`DIR` on a filesystem the nodes share). Stages wait for each other
//! the way their jobs do: trainings for every demonstration (`afterok`), a run's selection
//! for its own training and its evaluation for its own selection (`aftercorr`, element by
//! element), the report for every evaluation having ended (`afterany`), so a failed job
//! holds back only its own run; `--kill-on-invalid-dep=yes` ends what can never start.
//! The report (or `--wait`) names the jobs that did not finish and the command that
//! reruns each; submitting the same command again resumes, finished jobs doing nothing.
//!
//! The batch scripts are in `DIR/slurm/<stage>.sh`, the logs in
//! `DIR/logs/<stage>-<index>.out`.

use super::plan::{Plan, Stage, StagePlan};
use crate::Error;
use crate::run::files::{create_dir, write_file};
use std::path::{Path, PathBuf};
use std::process::Command;

/// Options of the Slurm launcher.
#[derive(Debug, Clone, Default)]
pub struct SlurmOptions {
    /// Extra `sbatch` arguments for every stage (`--partition=gpu`, `--time=2:00:00`,
    /// `--gres=gpu:1`, …), in order, after the launcher's own.
    pub sbatch_args: Vec<String>,
    /// Block until the report job has ended; its outcome is the launch's.
    pub wait: bool,
    /// The `sbatch` to run (default: the one on the PATH).
    pub sbatch: Option<PathBuf>,
    /// The `dpl` the jobs run (default: this executable).
    pub dpl: Option<PathBuf>,
}

/// `name` on the PATH, if it is there.
pub fn on_path(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|dir| dir.join(name))
        .find(|p| p.is_file())
}

fn sbatch(options: &SlurmOptions) -> Result<PathBuf, Error> {
    options
        .sbatch
        .clone()
        .or_else(|| on_path("sbatch"))
        .ok_or_else(|| {
            Error::Run(
                "--launcher slurm needs Slurm's `sbatch`, which is not on the PATH (load your cluster's Slurm module, or install Slurm's client: `apt-get install slurm-client`)".into(),
            )
        })
}

/// Refuses a launch that cannot submit (no `sbatch`), before anything is written.
pub fn check_installed(options: &SlurmOptions) -> Result<(), Error> {
    sbatch(options).map(|_| ())
}

/// Quotes `s` for a POSIX shell.
fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// The batch script of a stage: one array element per job.
fn script(dpl: &Path, out: &Path, stage: Stage) -> String {
    let device = std::env::var("BURN_DEVICE")
        .map(|d| format!("export BURN_DEVICE={}\n", quote(&d)))
        .unwrap_or_default();
    format!(
        "#!/bin/sh\n# dpl reproduce, stage `{name}` of {plan}: element i runs job {name}/i.\n{device}exec {dpl} reproduce --out {out} --job {name}/\"$SLURM_ARRAY_TASK_ID\"\n",
        name = stage.name(),
        plan = out.join(super::plan::PLAN_FILE).display(),
        dpl = quote(&dpl.to_string_lossy()),
        out = quote(&out.to_string_lossy()),
    )
}

/// The `sbatch` arguments of `stage`, given the job ids of the stages submitted before it.
fn arguments(
    out: &Path,
    stage: &StagePlan,
    submitted: &[(Stage, String)],
    options: &SlurmOptions,
    wait: bool,
) -> Vec<String> {
    let name = stage.stage.name();
    let mut args = vec![
        "--parsable".to_string(),
        format!("--job-name=dpl-{name}"),
        format!("--array=0-{}", stage.jobs.saturating_sub(1)),
        format!(
            "--output={}",
            out.join("logs").join(format!("{name}-%a.out")).display()
        ),
        "--kill-on-invalid-dep=yes".to_string(),
    ];
    if let Some(after) = stage.after
        && let Some((_, id)) = submitted.iter().find(|(s, _)| *s == after)
    {
        let kind = match (stage.stage, stage.one_to_one) {
            (Stage::Report, _) => "afterany",
            (_, true) => "aftercorr",
            (_, false) => "afterok",
        };
        args.push(format!("--dependency={kind}:{id}"));
    }
    if wait {
        args.push("--wait".into());
    }
    args.extend(options.sbatch_args.iter().cloned());
    args.push(
        out.join("slurm")
            .join(format!("{name}.sh"))
            .display()
            .to_string(),
    );
    args
}

/// Submits the plan, stage by stage; with `wait`, blocks until the report job ends and
/// returns its outcome.
pub fn launch(
    plan: &Plan,
    out: &Path,
    options: &SlurmOptions,
    log: &(dyn Fn(&str) + Send + Sync),
) -> Result<String, Error> {
    let sbatch = sbatch(options)?;
    let out =
        std::path::absolute(out).map_err(|e| Error::Run(format!("{}: {e}", out.display())))?;
    let dpl = match &options.dpl {
        Some(p) => p.clone(),
        None => {
            std::env::current_exe().map_err(|e| Error::Run(format!("the dpl executable: {e}")))?
        }
    };
    for dir in ["logs", "slurm"] {
        create_dir(&out.join(dir))?;
    }
    let mut submitted: Vec<(Stage, String)> = Vec::new();
    for stage in &plan.stages {
        let path = out.join("slurm").join(format!("{}.sh", stage.stage.name()));
        write_file(&path, script(&dpl, &out, stage.stage).as_bytes())?;
        let wait = options.wait && stage.stage == Stage::Report;
        let args = arguments(&out, stage, &submitted, options, wait);
        if wait {
            log(&format!(
                "slurm: waiting for the report job (logs in {})",
                out.join("logs").display()
            ));
        }
        let run = Command::new(&sbatch).args(&args).output();
        let output = run.map_err(|e| Error::Run(format!("{}: {e}", sbatch.display())))?;
        let stdout = String::from_utf8_lossy(&output.stdout);
        let id = stdout
            .trim()
            .split(';')
            .next()
            .unwrap_or_default()
            .to_string();
        // With --wait, sbatch's status is the job's; without an id nothing was submitted.
        if !output.status.success() && (!wait || id.is_empty()) {
            let earlier: Vec<String> = submitted
                .iter()
                .map(|(s, id)| format!("{} {id}", s.name()))
                .collect();
            return Err(Error::Run(format!(
                "sbatch refused stage `{}`: {} (command: {} {}); stages submitted before it: {} (they run on; `scancel` stops them); nothing finished is lost",
                stage.stage.name(),
                String::from_utf8_lossy(&output.stderr).trim(),
                sbatch.display(),
                args.join(" "),
                if earlier.is_empty() {
                    "none".into()
                } else {
                    earlier.join(", ")
                }
            )));
        }
        log(&format!(
            "slurm: stage {} ({} job(s)) submitted as {id}",
            stage.stage.name(),
            stage.jobs
        ));
        if wait {
            return waited(&out, output.status.success());
        }
        submitted.push((stage.stage, id));
    }
    let ids: Vec<String> = submitted
        .iter()
        .map(|(s, id)| format!("{} {id}", s.name()))
        .collect();
    Ok(format!(
        "submitted {} job arrays ({}); logs in {}; the report will be {}",
        submitted.len(),
        ids.join(", "),
        out.join("logs").display(),
        out.join("report.md").display()
    ))
}

/// The outcome of a launch that waited for its report job.
fn waited(out: &Path, succeeded: bool) -> Result<String, Error> {
    let report = out.join("report.md");
    if succeeded && report.exists() {
        return Ok(format!("report in {}", report.display()));
    }
    let log = out.join("logs").join("report-0.out");
    let text = std::fs::read_to_string(&log).unwrap_or_default();
    let last = text
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("(no output)");
    Err(Error::Run(format!(
        "the report job did not succeed: {last} (its log: {})",
        log.display()
    )))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::reproduce::Profile;
    use dpl_model::Variant;

    #[test]
    fn stages_wait_for_theirs_element_by_element_and_user_arguments_come_last() {
        let plan = Plan::new(Profile::Smoke, &["drawer".into()], &Variant::ALL, 2);
        let out = Path::new("/shared/out");
        let options = SlurmOptions {
            sbatch_args: vec!["--partition=gpu".into(), "--gres=gpu:1".into()],
            ..SlurmOptions::default()
        };
        let submitted = [
            (Stage::Demos, "10".to_string()),
            (Stage::Train, "11".into()),
            (Stage::Select, "12".into()),
            (Stage::Eval, "13".into()),
        ];
        let args = |stage: usize, wait: bool| {
            arguments(
                out,
                &plan.stages[stage],
                &submitted[..stage],
                &options,
                wait,
            )
        };
        let demos = args(0, false);
        assert!(
            !demos.iter().any(|a| a.starts_with("--dependency")),
            "{demos:?}"
        );
        assert!(demos.contains(&"--array=0-0".to_string()));
        let train = args(1, false);
        assert!(train.contains(&"--array=0-5".to_string()), "{train:?}");
        assert!(
            train.contains(&"--dependency=afterok:10".to_string()),
            "{train:?}"
        );
        assert!(train.contains(&"--output=/shared/out/logs/train-%a.out".to_string()));
        assert!(args(2, false).contains(&"--dependency=aftercorr:11".to_string()));
        assert!(args(3, false).contains(&"--dependency=aftercorr:12".to_string()));
        let report = args(4, true);
        assert!(
            report.contains(&"--dependency=afterany:13".to_string()),
            "{report:?}"
        );
        assert!(report.contains(&"--wait".to_string()));
        let n = report.len();
        assert_eq!(report[n - 3..n - 1], ["--partition=gpu", "--gres=gpu:1"]);
        assert_eq!(report[n - 1], "/shared/out/slurm/report.sh");
    }

    #[test]
    fn the_batch_script_runs_its_array_element_and_quotes_paths() {
        let s = script(
            Path::new("/opt/dpl it's"),
            Path::new("/data/out"),
            Stage::Select,
        );
        assert!(s.starts_with("#!/bin/sh\n"), "{s}");
        assert!(
            s.contains(r#"exec '/opt/dpl it'\''s' reproduce --out '/data/out' --job select/"$SLURM_ARRAY_TASK_ID""#),
            "{s}"
        );
    }
}
