//! `dpl_testbed._core`: the Rust side of the Python package. The environments
//! ([`dpl_testbed::closed_loop::rollout::env`]), the built-in policies and the
//! demonstrations, with every long call made with the GIL released. The gymnasium classes
//! (spaces, seeding, autoreset, numpy arrays) are the package's Python code
//! (`dpl_testbed/`): arrays cross as little-endian bytes and become numpy arrays without a
//! copy there.

use dpl_testbed::closed_loop::controller::{CommandReplay, Controller, Step};
use dpl_testbed::closed_loop::eval::{self, EvalOptions, TrialPlan};
use dpl_testbed::closed_loop::metrics;
use dpl_testbed::closed_loop::rollout::env::{
    self, Command, EnvOptions, Observation, Status, VecEnv,
};
use dpl_testbed::closed_loop::rollout::step_controllers;
use dpl_testbed::pipeline::datasets::DemoSet;
use dpl_testbed::pipeline::reproduce::profile::BLEND_IN;
use dpl_testbed::pipeline::reproduce::protocol::{Family, MAX_SEEDS};
use dpl_testbed::run::{check_task, load_run};
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList};
use std::path::PathBuf;
use std::sync::Mutex;

create_exception!(
    _core,
    DplError,
    PyException,
    "An error of the testbed (a bad argument, a missing file, a failed episode)."
);

fn err(e: impl std::fmt::Display) -> PyErr {
    DplError::new_err(e.to_string())
}

fn lock<T>(m: &Mutex<T>) -> PyResult<std::sync::MutexGuard<'_, T>> {
    m.lock()
        .map_err(|_| DplError::new_err("an earlier call panicked while holding this object"))
}

/// f32s from little-endian bytes.
fn floats(bytes: &[u8]) -> Vec<f32> {
    bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

/// Little-endian bytes of f32s.
fn float_bytes<'a>(values: impl Iterator<Item = &'a f32>) -> Vec<u8> {
    values.flat_map(|v| v.to_le_bytes()).collect()
}

fn placement(p: (f64, f64, f64)) -> dpl_tasks::Placement {
    dpl_tasks::Placement {
        dx: p.0,
        dy: p.1,
        yaw: p.2,
        split: dpl_tasks::Split::Evaluation,
    }
}

/// A named option's value (`cubic`, `predicted`, …) by the enum's own serde names.
fn choice<T: serde::de::DeserializeOwned>(what: &str, name: &str) -> PyResult<T> {
    serde_json::from_value(serde_json::Value::String(name.to_string()))
        .map_err(|e| err(format!("{what} `{name}`: {e}")))
}

/// How the environments observe and act, from the constructor's keyword arguments.
struct Looks<'a> {
    image_size: u32,
    interpolation: &'a str,
    gripper_input: &'a str,
    gripper_widths: Option<(f64, f64)>,
    blend_in: usize,
    hold: usize,
}

fn options(looks: &Looks<'_>) -> PyResult<EnvOptions> {
    let interpolation = choice("interpolation", looks.interpolation)?;
    let gripper_input = choice("gripper_input", looks.gripper_input)?;
    let default = EnvOptions::default();
    Ok(EnvOptions {
        image_size: looks.image_size,
        interpolation,
        gripper_input,
        gripper_widths: looks.gripper_widths.unwrap_or(default.gripper_widths),
        blend_in: looks.blend_in,
        hold: looks.hold,
    })
}

/// N environments of one task stepped together in Rust.
#[pyclass(module = "dpl_testbed._core", name = "VecEnv")]
struct PyVecEnv {
    inner: Mutex<VecEnv>,
    task: &'static str,
    n: usize,
    image_size: u32,
    time_limit: f64,
}

/// A reset of one environment: its seed and, optionally, its placement (dx, dy, yaw); or
/// an evaluation's trial (index, scene seed, placement, jerk window in s), as
/// [`trial_plan`] lists them.
#[derive(FromPyObject)]
enum Reset {
    Seeded((u64, Option<(f64, f64, f64)>)),
    Trial(PlannedTrial),
}

/// A trial as it crosses to Python: (index, scene seed, placement (dx, dy, yaw), jerk
/// window in s).
type PlannedTrial = (usize, u64, (f64, f64, f64), f64);

impl Reset {
    fn command(&self) -> Command<'static> {
        match *self {
            Self::Seeded((seed, p)) => Command::Reset(seed, p.map(placement)),
            Self::Trial((index, seed, p, jerk_window)) => Command::Trial(TrialPlan {
                index,
                seed,
                placement: placement(p),
                jerk_window,
            }),
        }
    }
}

/// What one step returns, before Python turns it into numpy arrays.
type StepOut<'py> = (
    Bound<'py, PyBytes>,
    Bound<'py, PyBytes>,
    Bound<'py, PyBytes>,
    Bound<'py, PyBytes>,
    Bound<'py, PyBytes>,
    Vec<f64>,
    Vec<bool>,
    Vec<bool>,
    Bound<'py, PyList>,
);

#[pymethods]
impl PyVecEnv {
    #[new]
    #[allow(clippy::too_many_arguments)] // the keyword arguments of the Python constructor
    #[pyo3(signature = (task, n, image_size = 64, interpolation = "cubic", gripper_input = "predicted", gripper_widths = None, threads = None, blend_in = 0, hold = 0))]
    fn new(
        py: Python<'_>,
        task: &str,
        n: usize,
        image_size: u32,
        interpolation: &str,
        gripper_input: &str,
        gripper_widths: Option<(f64, f64)>,
        threads: Option<usize>,
        blend_in: usize,
        hold: usize,
    ) -> PyResult<Self> {
        let options = options(&Looks {
            image_size,
            interpolation,
            gripper_input,
            gripper_widths,
            blend_in,
            hold,
        })?;
        let task = task.to_string();
        let inner = py
            .detach(move || VecEnv::new(&task, n, options, threads))
            .map_err(err)?;
        let t = inner
            .env(0)
            .map(|e| e.task())
            .ok_or_else(|| err("a vector environment needs at least one environment"))?;
        Ok(Self {
            task: t.name(),
            n,
            image_size,
            time_limit: t.time_limit(),
            inner: Mutex::new(inner),
        })
    }

    /// The task's name.
    #[getter]
    fn task(&self) -> &'static str {
        self.task
    }

    /// The number of environments.
    #[getter]
    fn n(&self) -> usize {
        self.n
    }

    /// Side of the task camera's image (0: none).
    #[getter]
    fn image_size(&self) -> u32 {
        self.image_size
    }

    /// The task's time limit (s).
    #[getter]
    fn time_limit(&self) -> f64 {
        self.time_limit
    }

    /// One step: `actions` is N × 8 float32 (little-endian bytes); `resets[k]`, when not
    /// None, is `(seed, placement)` or a trial `(index, seed, placement, jerk_window)` and
    /// resets environment k instead of acting (its action is ignored). Returns the images, joints, commands, torques and wrenches as bytes, then the
    /// rewards, terminated and truncated flags and the info dicts.
    fn step<'py>(
        &self,
        py: Python<'py>,
        actions: &[u8],
        resets: Vec<Option<Reset>>,
    ) -> PyResult<StepOut<'py>> {
        if actions.len() != self.n * 8 * 4 || resets.len() != self.n {
            return Err(err(format!(
                "step needs {} × 8 float32 actions and {} resets, got {} bytes and {} resets",
                self.n,
                self.n,
                actions.len(),
                resets.len()
            )));
        }
        let actions = floats(actions);
        let results = py
            .detach(|| {
                let commands: Vec<Command<'_>> = resets
                    .iter()
                    .zip(actions.chunks_exact(8))
                    .map(|(r, a)| match r {
                        Some(r) => r.command(),
                        None => Command::Act(a),
                    })
                    .collect();
                self.with_env(|env| env.step(&commands))
            })
            .map_err(err)?;
        self.pack(py, &results)
    }

    /// Steps every environment through `actions` (T × N × 8 float32 bytes) in Rust, with
    /// no Python between steps, and returns the seconds it took: the Rust loop a benchmark
    /// compares the Python loop with (`python -m dpl_testbed.bench`). Stops early when an
    /// episode ends.
    fn run_actions(&self, py: Python<'_>, actions: &[u8]) -> PyResult<(usize, f64)> {
        let per_step = self.n * 8 * 4;
        if actions.is_empty() || !actions.len().is_multiple_of(per_step) {
            return Err(err(format!(
                "run_actions needs T × {} × 8 float32 actions, got {} bytes",
                self.n,
                actions.len()
            )));
        }
        let actions = floats(actions);
        py.detach(|| {
            self.with_env(|inner| {
                let start = std::time::Instant::now();
                let mut steps = 0;
                for step in actions.chunks_exact(self.n * 8) {
                    let commands: Vec<Command<'_>> =
                        step.chunks_exact(8).map(Command::Act).collect();
                    let results = inner.step(&commands)?;
                    steps += 1;
                    if results.iter().any(|(_, s)| s.terminated || s.truncated) {
                        break;
                    }
                }
                Ok((steps, start.elapsed().as_secs_f64()))
            })
        })
        .map_err(err)
    }

    /// Environment `i`'s scene: RGB bytes, height, width (task camera | bird's-eye view).
    fn render<'py>(&self, py: Python<'py>, i: usize) -> PyResult<(Bound<'py, PyBytes>, u32, u32)> {
        let image = py
            .detach(|| self.with_env(|env| env.render(i)))
            .map_err(err)?;
        let (w, h) = image.dimensions();
        Ok((PyBytes::new(py, image.as_raw()), h, w))
    }
}

impl PyVecEnv {
    /// Runs `f` on the environments (called with the GIL released); errors as text.
    fn with_env<T>(
        &self,
        f: impl FnOnce(&mut VecEnv) -> Result<T, dpl_testbed::Error>,
    ) -> Result<T, String> {
        let mut env = lock(&self.inner).map_err(|e| e.to_string())?;
        f(&mut env).map_err(|e| e.to_string())
    }

    fn pack<'py>(
        &self,
        py: Python<'py>,
        results: &[(Observation, Status)],
    ) -> PyResult<StepOut<'py>> {
        let obs = || results.iter().map(|(o, _)| o);
        let images: Vec<u8> = obs().flat_map(|o| o.image.iter().copied()).collect();
        let bytes = |f: fn(&Observation) -> &[f32; 8]| {
            PyBytes::new(py, &float_bytes(obs().flat_map(|o| f(o).iter())))
        };
        let infos = PyList::empty(py);
        for (_, s) in results {
            infos.append(info(py, self.task, s)?)?;
        }
        let status = || results.iter().map(|(_, s)| s);
        Ok((
            PyBytes::new(py, &images),
            bytes(|o| &o.joints),
            bytes(|o| &o.commands),
            bytes(|o| &o.torques),
            PyBytes::new(py, &float_bytes(obs().flat_map(|o| o.wrench.iter()))),
            status().map(|s| s.reward).collect(),
            status().map(|s| s.terminated).collect(),
            status().map(|s| s.truncated).collect(),
            infos,
        ))
    }
}

/// The info dict of an episode's status.
fn info<'py>(py: Python<'py>, task: &str, s: &Status) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("task", task)?;
    d.set_item("seed", s.seed)?;
    let p = PyDict::new(py);
    p.set_item("dx", s.placement.dx)?;
    p.set_item("dy", s.placement.dy)?;
    p.set_item("yaw", s.placement.yaw)?;
    d.set_item("placement", p)?;
    d.set_item("time", s.time)?;
    d.set_item("progress", s.progress)?;
    d.set_item("success", s.success)?;
    d.set_item("failure", s.failure.map(|f| f.name()))?;
    if let Some(t) = &s.trial {
        let e = PyDict::new(py);
        e.set_item("success", t.success)?;
        e.set_item("progress", t.progress)?;
        e.set_item("duration", t.duration)?;
        e.set_item("jerk", t.jerk)?;
        e.set_item("rms_jerk", t.rms_jerk)?;
        e.set_item("model_steps", t.model_steps)?;
        e.set_item("failure", t.failure.map(|f| f.name()))?;
        d.set_item("episode", e)?;
    }
    Ok(d)
}

/// The scripted demonstrator as a policy: at reset it scripts the demonstration of the
/// episode's placement and seed, then answers each observation with the demonstration's
/// next command at the model rate (`dpl eval`'s "scripted commands replayed at 10 Hz").
#[pyclass(module = "dpl_testbed._core", name = "ScriptedPolicy")]
struct PyScriptedPolicy {
    task: &'static dyn dpl_tasks::Task,
    replay: Mutex<Option<CommandReplay>>,
}

#[pymethods]
impl PyScriptedPolicy {
    #[new]
    fn new(task: &str) -> PyResult<Self> {
        Ok(Self {
            task: dpl_tasks::static_task(task).map_err(err)?,
            replay: Mutex::new(None),
        })
    }

    /// The task's name.
    #[getter]
    fn task(&self) -> &'static str {
        self.task.name()
    }

    /// Scripts the demonstration of an episode at `placement` (dx, dy, yaw) from `seed`.
    fn reset(&self, py: Python<'_>, seed: u64, placement: (f64, f64, f64)) -> PyResult<()> {
        let p = self::placement(placement);
        let task = self.task;
        let replay = py
            .detach(move || {
                let options = dpl_tasks::DemoOptions {
                    image_size: 0,
                    ..Default::default()
                };
                let (_, recording, _) =
                    dpl_tasks::run_demo(task, &p, seed, options).map_err(|e| e.to_string())?;
                CommandReplay::new(recording.downsample(5).commands).map_err(|e| e.to_string())
            })
            .map_err(err)?;
        *lock(&self.replay)? = Some(replay);
        Ok(())
    }

    /// The next action (8 values) for this observation.
    fn act(&self) -> PyResult<Vec<f32>> {
        let mut replay = lock(&self.replay)?;
        let replay = replay
            .as_mut()
            .ok_or_else(|| err("the scripted policy has no episode: call reset(info) first"))?;
        let none = dpl_model::RawObservation {
            image: &[],
            commands: &[],
            joints: &[],
            torques: &[],
        };
        match replay.step(&none).map_err(err)? {
            Step::Command(c) => Ok(c.commands.to_vec()),
            Step::NonFinite => Err(err("the replay produced a non-finite command")),
        }
    }
}

/// A trained `dpl` run's model as the policy of `num_envs` environments: one replica of
/// the model per environment, all stepped together (one batch of the model per thread).
#[pyclass(module = "dpl_testbed._core", name = "TrainedPolicy")]
struct PyTrainedPolicy {
    /// On the heap: the model's state is aligned to 64 bytes, more than a Python object's
    /// allocation guarantees for the struct stored inline in it.
    policies: Mutex<Vec<dpl_model::Policy>>,
    task: String,
    image_size: usize,
    widths: (f64, f64),
    variant: &'static str,
    modality: dpl_tasks::Modality,
}

#[pymethods]
impl PyTrainedPolicy {
    /// Loads `run` (a run directory: its selected.ckpt when `dpl select` chose one, else
    /// model.ckpt; or a checkpoint file) for `num_envs` environments, refusing one trained
    /// on a task other than `task`.
    #[new]
    #[pyo3(signature = (run, task = None, num_envs = 1))]
    fn new(py: Python<'_>, run: PathBuf, task: Option<String>, num_envs: usize) -> PyResult<Self> {
        if num_envs == 0 {
            return Err(err("num_envs must be >= 1"));
        }
        let (policy, name) = py
            .detach(|| {
                let ckpt = load_run(&run).map_err(|e| e.to_string())?;
                if let Some(t) = &task {
                    check_task(&ckpt, t).map_err(|e| format!("{}: {e}", run.display()))?;
                }
                let device = dpl_model::burn::prelude::Device::default();
                let policy = dpl_model::Policy::from_checkpoint(&ckpt, &device)
                    .map_err(|e| e.to_string())?;
                Ok::<_, String>((policy, ckpt.meta.task.name.clone()))
            })
            .map_err(err)?;
        let modality = Controller::modality(&policy).map_err(err)?;
        Ok(Self {
            task: name,
            image_size: policy.image_size(),
            widths: Controller::gripper_widths(&policy),
            variant: policy.variant().name(),
            modality,
            policies: Mutex::new((0..num_envs).map(|_| policy.replicate()).collect()),
        })
    }

    /// The task it was trained on.
    #[getter]
    fn task(&self) -> &str {
        &self.task
    }

    /// Side of the images it looks at.
    #[getter]
    fn image_size(&self) -> usize {
        self.image_size
    }

    /// Gripper widths (closed, open) of its training range.
    #[getter]
    fn gripper_widths(&self) -> (f64, f64) {
        self.widths
    }

    /// Its recurrent part: (i), (ii) or (iii).
    #[getter]
    fn variant(&self) -> &'static str {
        self.variant
    }

    /// Its other modality m: torques, wrench or torques+wrench.
    #[getter]
    fn modality(&self) -> &'static str {
        self.modality.name()
    }

    /// Starts a new episode in environment `index` (every environment when `None`):
    /// clears its recurrent state.
    #[pyo3(signature = (index = None))]
    fn reset(&self, index: Option<usize>) -> PyResult<()> {
        let mut policies = lock(&self.policies)?;
        let n = policies.len();
        match index {
            None => policies.iter_mut().for_each(Controller::reset),
            Some(k) => Controller::reset(
                policies
                    .get_mut(k)
                    .ok_or_else(|| err(format!("environment {k} of {n}")))?,
            ),
        }
        Ok(())
    }

    /// The next actions (8 float32 per environment) for one observation per environment:
    /// the images' RGB bytes, the joints, commands and torques as 8 float32 each and the
    /// wrench as 6 (little-endian bytes, environment after environment); the model takes
    /// the torques, the wrench or both as its checkpoint says. Each environment's action
    /// is bit for bit what a policy of its own would answer.
    fn act(
        &self,
        py: Python<'_>,
        image: &[u8],
        joints: &[u8],
        commands: &[u8],
        torques: &[u8],
        wrench: &[u8],
    ) -> PyResult<Vec<f32>> {
        let (j, c) = (floats(joints), floats(commands));
        let (t, w) = (floats(torques), floats(wrench));
        py.detach(|| {
            let mut policies = lock(&self.policies).map_err(|e| e.to_string())?;
            let n = policies.len();
            let s = self.image_size;
            for (what, got, width) in [
                ("image bytes", image.len(), s * s * 3),
                ("joints", j.len(), 8),
                ("commands", c.len(), 8),
                ("torques", t.len(), 8),
                ("wrench values", w.len(), 6),
            ] {
                if got != n * width {
                    return Err(format!(
                        "{got} {what} for {n} environment(s): expected {}",
                        n * width
                    ));
                }
            }
            let other = self
                .modality
                .rows(&t, &w, n)
                .ok_or("torques need 8 values, the wrench 6")?;
            let m = other.len() / n;
            let observations: Vec<_> = (0..n)
                .map(|k| dpl_model::RawObservation {
                    image: &image[k * s * s * 3..(k + 1) * s * s * 3],
                    commands: &c[k * 8..(k + 1) * 8],
                    joints: &j[k * 8..(k + 1) * 8],
                    torques: &other[k * m..(k + 1) * m],
                })
                .collect();
            step_policies(&mut policies, &observations)
        })
        .map_err(err)
    }
}

/// The next commands of `policies`, one observation each, as one flat list: one batched
/// model step per thread ([`step_controllers`]).
fn step_policies(
    policies: &mut [dpl_model::Policy],
    observations: &[dpl_model::RawObservation<'_>],
) -> Result<Vec<f32>, String> {
    let mut refs: Vec<&mut dpl_model::Policy> = policies.iter_mut().collect();
    let steps = step_controllers(&mut refs, observations);
    let mut actions = Vec::with_capacity(8 * steps.len());
    for (k, step) in steps.into_iter().enumerate() {
        match step.map_err(|(_, e)| format!("environment {k}: {e}"))? {
            Step::Command(out) => actions.extend(out.commands),
            Step::NonFinite => {
                return Err(format!(
                    "environment {k}: the model produced a non-finite command"
                ));
            }
        }
    }
    Ok(actions)
}

/// The lower and upper bounds of an action (7 joint limits in rad, the gripper width in m).
#[pyfunction]
fn action_bounds() -> PyResult<(Vec<f32>, Vec<f32>)> {
    let (low, high) = env::action_bounds().map_err(err)?;
    Ok((low.to_vec(), high.to_vec()))
}

/// The trials `dpl eval --trials TRIALS --seed SEED` runs on `task`, in order: (index,
/// scene seed, placement (dx, dy, yaw), jerk window in s), the windows from the scripted
/// demonstrator run at each placement (on `threads`, all cores by default).
#[pyfunction]
#[pyo3(signature = (task, seed, trials, threads = None))]
fn trial_plan(
    py: Python<'_>,
    task: &str,
    seed: u64,
    trials: usize,
    threads: Option<usize>,
) -> PyResult<Vec<PlannedTrial>> {
    let options = EvalOptions {
        trials,
        seed,
        threads,
        ..EvalOptions::default()
    };
    let plan = py
        .detach(|| eval::trial_plan(task, &options))
        .map_err(err)?;
    Ok(plan
        .iter()
        .map(|t| {
            let p = &t.placement;
            (t.index, t.seed, (p.dx, p.dy, p.yaw), t.jerk_window)
        })
        .collect())
}

/// The placement seed of training seed `k` in a family of the evaluation protocol
/// (`development`, `selection` or `test`; docs/evaluation.md).
#[pyfunction]
fn placement_seed(family: &str, k: usize) -> PyResult<u64> {
    if k >= MAX_SEEDS {
        return Err(err(format!(
            "training seed {k}: the protocol has {MAX_SEEDS}"
        )));
    }
    Ok(choice::<Family>("family", family)?.seed(k))
}

/// The 95 % Wilson score interval of `successes` of `trials` (`report.md`'s).
#[pyfunction]
fn wilson_interval(successes: usize, trials: usize) -> PyResult<(f64, f64)> {
    if successes > trials {
        return Err(err(format!("{successes} successes of {trials} trials")));
    }
    Ok(metrics::wilson_interval(successes, trials))
}

/// The two-sided p of Fisher's exact test of `a` successes of `n` against `b` of `m`
/// (`report.md`'s).
#[pyfunction]
fn fisher_exact(a: usize, n: usize, b: usize, m: usize) -> PyResult<f64> {
    if a > n || b > m {
        return Err(err(format!(
            "{a} of {n} against {b} of {m}: more successes than trials"
        )));
    }
    Ok(metrics::fisher_exact(a, n, b, m))
}

/// The number of commands `dpl reproduce`'s profiles blend in from the measured pose.
#[pyfunction]
fn profile_blend_in() -> usize {
    BLEND_IN
}

/// The tasks' names, in the paper's order.
#[pyfunction]
fn task_names() -> Vec<&'static str> {
    dpl_tasks::TASKS.iter().map(|t| t.name()).collect()
}

/// One array of a split: (name, dtype, shape, bytes).
type ArrayOut<'py> = (&'static str, &'static str, Vec<usize>, Bound<'py, PyBytes>);

/// `n` scripted demonstrations of `task` from `seed` with `image_size` images, as the
/// arrays `dpl demos` writes: (top-level manifest JSON, [(split, split manifest JSON,
/// arrays)]).
#[pyfunction]
#[pyo3(signature = (task, n = 24, seed = 0, image_size = 64))]
#[allow(clippy::type_complexity)]
fn demos<'py>(
    py: Python<'py>,
    task: &str,
    n: usize,
    seed: u64,
    image_size: u32,
) -> PyResult<(String, Vec<(String, String, Vec<ArrayOut<'py>>)>)> {
    let task = dpl_tasks::static_task(task).map_err(err)?;
    if image_size > env::MAX_IMAGE_SIZE {
        return Err(err(format!(
            "image size {image_size} px is over the largest, {}",
            env::MAX_IMAGE_SIZE
        )));
    }
    let (manifest, splits) = py
        .detach(move || {
            let config = dpl_sim::render::RendererConfig::default();
            let mut renderer = dpl_sim::render::Renderer::new(config).map_err(|e| e.to_string())?;
            let set = DemoSet::record(task, n, seed, image_size, &mut renderer, |_| {})
                .map_err(|e| e.to_string())?;
            let splits = set.splits().map_err(|e| e.to_string())?;
            let manifest = serde_json::to_string(&set.manifest).map_err(|e| e.to_string())?;
            Ok::<_, String>((manifest, splits))
        })
        .map_err(err)?;
    let mut out = Vec::new();
    for split in splits {
        let name = dpl_tasks::dataset::split_name(split.manifest.split).to_string();
        let manifest = serde_json::to_string(&split.manifest).map_err(err)?;
        let arrays = split
            .arrays
            .iter()
            .map(|a| match a {
                dpl_tasks::dataset::SplitArray::U8 { name, shape, data } => {
                    (*name, "uint8", shape.clone(), PyBytes::new(py, data))
                }
                dpl_tasks::dataset::SplitArray::F32 { name, shape, data } => (
                    *name,
                    "float32",
                    shape.clone(),
                    PyBytes::new(py, &float_bytes(data.iter())),
                ),
            })
            .collect();
        out.push((name, manifest, arrays));
    }
    Ok((manifest, out))
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyVecEnv>()?;
    m.add_class::<PyScriptedPolicy>()?;
    m.add_class::<PyTrainedPolicy>()?;
    m.add_function(wrap_pyfunction!(action_bounds, m)?)?;
    m.add_function(wrap_pyfunction!(task_names, m)?)?;
    m.add_function(wrap_pyfunction!(demos, m)?)?;
    m.add_function(wrap_pyfunction!(trial_plan, m)?)?;
    m.add_function(wrap_pyfunction!(placement_seed, m)?)?;
    m.add_function(wrap_pyfunction!(profile_blend_in, m)?)?;
    m.add_function(wrap_pyfunction!(wilson_interval, m)?)?;
    m.add_function(wrap_pyfunction!(fisher_exact, m)?)?;
    m.add("DplError", m.py().get_type::<DplError>())?;
    Ok(())
}
