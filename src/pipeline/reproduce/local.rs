//! The local launcher: the plan's jobs on a pool of workers, each worker with its own
//! thread pool (in one shared pool two trainings wait on each other's parallel sections:
//! 10 s per epoch each on two cores, against 8 s with a pool apiece). A worker takes the
//! ready job of the earliest stage — demonstrations, then trainings, then selections,
//! then evaluations — so no core waits for one task's last evaluation while another task
//! could train. A job that fails or panics ends only itself and the jobs that wait for it.
//!
//! Given the `dpl` executable, a worker runs each training as a child process (`dpl
//! reproduce --out DIR --job ID`, the training on the child's main thread, its output
//! forwarded line by line to the log): glibc serves threads other than the main one from
//! arenas that grow in 64 MB heaps, so a 64-px training's largest tensors (a batch's
//! `[frames, 32, 60, 60]` activations, 74 MB) were mapped and unmapped at every step on a
//! worker thread — two 64-px trainings side by side took 28 s an epoch each on
//! EPYC-AVX2, 17 s as processes. The other jobs stay on the worker's thread, where an
//! evaluation shares its task's demonstrator references with the task's other models.

use super::jobs::Pipeline;
use super::plan::{Job, Stage};
use crate::Error;
use crate::parallel::{catch_panic, thread_pool};
use std::collections::HashMap;
use std::io::{BufRead, BufReader, Read};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::{Condvar, Mutex, MutexGuard, PoisonError};

#[derive(Debug, Clone, Copy, PartialEq)]
enum State {
    Waiting,
    Running,
    Done,
    Failed,
}

/// The jobs' states behind a lock, and the signal that a job ended.
struct Board {
    states: Mutex<Vec<State>>,
    ended: Condvar,
}

impl Board {
    fn lock(&self) -> MutexGuard<'_, Vec<State>> {
        self.states.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// The next job to run (the waiting job of the earliest stage whose dependencies are
    /// done), waiting while running jobs may make one ready; `None` when none is left.
    /// A job waiting for a failed one fails without running.
    fn next(&self, jobs: &[&Job], deps: &[Vec<usize>]) -> Option<usize> {
        let mut states = self.lock();
        loop {
            let mut ready = None;
            for i in 0..jobs.len() {
                if states[i] != State::Waiting {
                    continue;
                }
                if deps[i].iter().any(|&d| states[d] == State::Failed) {
                    states[i] = State::Failed;
                } else if deps[i].iter().all(|&d| states[d] == State::Done)
                    && ready.is_none_or(|r: usize| {
                        (jobs[i].stage, jobs[i].index) < (jobs[r].stage, jobs[r].index)
                    })
                {
                    ready = Some(i);
                }
            }
            if let Some(i) = ready {
                states[i] = State::Running;
                return Some(i);
            }
            if !states.contains(&State::Running) {
                return None;
            }
            states = self
                .ended
                .wait(states)
                .unwrap_or_else(PoisonError::into_inner);
        }
    }

    fn end(&self, i: usize, state: State) {
        self.lock()[i] = state;
        self.ended.notify_all();
    }
}

/// Runs every job of the plan but the report on `workers` workers, the trainings as
/// processes of `exe` where it is given; returns the failed jobs' ids with their errors
/// (jobs that waited for a failed one are not run and not listed: the report names them).
pub(super) fn run_local(
    pipeline: &Pipeline<'_>,
    workers: usize,
    exe: Option<&Path>,
) -> Result<Vec<(String, Error)>, Error> {
    let jobs: Vec<&Job> = pipeline
        .plan
        .jobs
        .iter()
        .filter(|j| j.stage != Stage::Report)
        .collect();
    let index: HashMap<&str, usize> = jobs
        .iter()
        .enumerate()
        .map(|(i, j)| (j.id.as_str(), i))
        .collect();
    let deps: Vec<Vec<usize>> = jobs
        .iter()
        .map(|j| {
            j.after
                .iter()
                .filter_map(|a| index.get(a.as_str()).copied())
                .collect()
        })
        .collect();
    let board = Board {
        states: Mutex::new(vec![State::Waiting; jobs.len()]),
        ended: Condvar::new(),
    };
    let failures = Mutex::new(Vec::new());
    let pools = (0..workers.clamp(1, jobs.len().max(1)))
        .map(|_| thread_pool(None))
        .collect::<Result<Vec<_>, _>>()?;
    std::thread::scope(|scope| {
        for pool in &pools {
            let (board, jobs, deps, failures) = (&board, &jobs, &deps, &failures);
            scope.spawn(move || {
                while let Some(i) = board.next(jobs, deps) {
                    let job = jobs[i];
                    let result = match exe {
                        Some(exe)
                            if job.stage == Stage::Train && !pipeline.is_finished_training(job) =>
                        {
                            run_child(exe, pipeline, job)
                        }
                        _ => catch_panic(|| pool.install(|| pipeline.run(job)))
                            .unwrap_or_else(|_| Err(Error::Run(format!("{} panicked", job.id)))),
                    };
                    let state = match result {
                        Ok(()) => State::Done,
                        Err(e) => {
                            (pipeline.log)(&format!("{} ({}) failed: {e}", job.id, job.name));
                            failures
                                .lock()
                                .unwrap_or_else(PoisonError::into_inner)
                                .push((job.id.clone(), e));
                            State::Failed
                        }
                    };
                    board.end(i, state);
                }
            });
        }
    });
    Ok(failures
        .into_inner()
        .unwrap_or_else(PoisonError::into_inner))
}

/// Runs `job` as `exe reproduce --out DIR --job ID`, each line of its output (stdout and
/// stderr) passed to the pipeline's log as it comes; an error names the exit status and
/// the child's last line of stderr.
fn run_child(exe: &Path, pipeline: &Pipeline<'_>, job: &Job) -> Result<(), Error> {
    let failed = |what: String| Error::Run(format!("{} ({}): {what}", job.id, exe.display()));
    let mut child = Command::new(exe)
        .arg("reproduce")
        .arg("--out")
        .arg(&pipeline.out)
        .arg("--job")
        .arg(&job.id)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| failed(format!("cannot start: {e}")))?;
    let (stdout, stderr) = (child.stdout.take(), child.stderr.take());
    let last_error = std::thread::scope(|scope| {
        let errors = scope.spawn(|| forward_lines(stderr, pipeline.log));
        forward_lines(stdout, pipeline.log);
        errors.join().unwrap_or_default()
    });
    let status = child.wait().map_err(|e| failed(format!("lost: {e}")))?;
    if status.success() {
        return Ok(());
    }
    Err(failed(match last_error {
        Some(line) => format!("{status}: {line}"),
        None => status.to_string(),
    }))
}

/// Passes each line of `from` to `log`; returns the last non-empty one.
fn forward_lines(from: Option<impl Read>, log: &(dyn Fn(&str) + Send + Sync)) -> Option<String> {
    let mut last = None;
    for line in BufReader::new(from?).lines().map_while(Result::ok) {
        log(&line);
        if !line.trim().is_empty() {
            last = Some(line);
        }
    }
    last
}
