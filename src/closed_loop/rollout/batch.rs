//! Trials in lockstep: at every control instant the running episodes' cameras are
//! rendered as the tiles of one pass, the controllers step together (a trained model's
//! replicas as one batched model step per thread, [`Controller::step_all`]), then each
//! episode applies its command and its physics steps to the next control instant, all
//! episodes in parallel on the current rayon pool. Episodes that end drop out; the others
//! go on.
//!
//! Nothing an episode computes depends on the others: each has its own world and its own
//! controller state, a tile is byte for byte the frame rendered alone, a row of a batched
//! model step is bit for bit the step alone, and the physics of a world runs on one thread
//! whichever it is. So a trial is what [`super::rollout`] gives for it alone, whatever the
//! batch, its order or the number of threads.

use super::episode::{Ending, Episode, Observed, Views};
use super::phases::PHASES;
use super::trial::{RolloutOptions, Trial};
use crate::Error;
use crate::closed_loop::controller::{Controller, Step};
use crate::parallel::catch_panic;
use dpl_model::{Checkpoint, Policy};
use dpl_sim::World;
use dpl_sim::render::{Camera, Frame, Renderer, RendererConfig};
use dpl_tasks::{FailureKind, Placement, Task};
use rayon::prelude::*;

/// One trial of a batch: what [`super::rollout`] takes besides the task, the controller
/// and the renderer.
#[derive(Debug, Clone, Copy)]
pub struct BatchTrial<'p> {
    /// Trial index.
    pub index: usize,
    /// Seed of the scene.
    pub seed: u64,
    /// Where the props are.
    pub placement: &'p Placement,
    /// The rollout's options.
    pub options: RolloutOptions,
}

/// What a batch of `width` trials of a model needs on a pool of `threads`: a policy per
/// trial (replicas of one model, so that they step as one batch) and a renderer per
/// thread (at most one per trial).
pub fn model_workers(
    ckpt: &Checkpoint,
    width: usize,
    threads: usize,
) -> Result<(Vec<Policy>, Vec<Renderer>), Error> {
    let device = dpl_model::burn::prelude::Device::default();
    let lead = Policy::from_checkpoint(ckpt, &device)?;
    let policies = (0..width).map(|_| lead.replicate()).collect();
    let renderers = (0..threads.clamp(1, width.max(1)))
        .map(|_| Renderer::new(RendererConfig::default()))
        .collect::<Result<Vec<_>, _>>()?;
    Ok((policies, renderers))
}

/// A running episode of the batch with its controller.
struct Slot<'t, 'c, C> {
    /// Position in the batch.
    at: usize,
    episode: Episode<'t>,
    controller: &'c mut C,
    views: Views,
}

/// Runs `trials` in lockstep, trial k driven by `controllers[k]`, and returns them in the
/// order given. A fault (an error or a panic) ends only the episode it happened in, as
/// [`super::guarded`] does for one; a failed render ends the episodes it was for.
///
/// Everything runs on the current rayon pool (install one to choose the threads): the
/// controllers and the physics one episode per task, the renders one group of tiles per
/// renderer (give one renderer per thread).
pub fn rollout_batch<C: Controller + Send>(
    task: &dyn Task,
    trials: &[BatchTrial<'_>],
    controllers: &mut [C],
    renderers: &mut [Renderer],
) -> Result<Vec<Trial>, Error> {
    if controllers.len() != trials.len() {
        return Err(Error::Run(format!(
            "a batch of {} trials was given {} controllers",
            trials.len(),
            controllers.len()
        )));
    }
    if renderers.is_empty() && !trials.is_empty() {
        return Err(Error::Run(
            "a batch of trials needs at least one renderer".into(),
        ));
    }
    let mut done: Vec<Option<Trial>> = trials.iter().map(|_| None).collect();
    let mut slots = Vec::with_capacity(trials.len());
    for (at, (t, controller)) in trials.iter().zip(controllers.iter_mut()).enumerate() {
        let started =
            catch_panic(|| Episode::start(task, t.placement, t.seed, &mut *controller, t.options));
        match flatten(started) {
            Ok(episode) => slots.push(Slot {
                at,
                episode,
                controller,
                views: Views::default(),
            }),
            Err((kind, message)) => done[at] = Some(faulted(t, kind, message)),
        }
    }
    while !slots.is_empty() {
        end_due(&mut slots, trials, &mut done);
        {
            let _render = PHASES.render.time();
            render(&mut slots, renderers, trials, &mut done);
        }
        let outcomes = {
            let _control = PHASES.control.time();
            control(&mut slots)
        };
        let mut running = Vec::with_capacity(slots.len());
        for (slot, outcome) in slots.into_iter().zip(outcomes) {
            let t = &trials[slot.at];
            match outcome {
                Ok(None) => running.push(slot),
                Ok(Some(end)) => done[slot.at] = Some(finish(slot.episode, t, end)),
                Err((kind, message)) => done[slot.at] = Some(faulted(t, kind, message)),
            }
        }
        slots = running;
    }
    Ok(done.into_iter().flatten().collect())
}

/// A fault of an episode: its class and message.
pub type Fault = (FailureKind, String);

/// One control period of every running episode: the controllers step together, then each
/// episode acts on its answer and steps its physics, in parallel. The end each episode
/// came to in the period, or its fault.
fn control<C: Controller + Send>(
    slots: &mut [Slot<'_, '_, C>],
) -> Vec<Result<Option<Ending>, Fault>> {
    let observed: Vec<Observed> = slots.iter().map(|s| s.episode.observe()).collect();
    let views: Vec<Views> = slots
        .iter_mut()
        .map(|s| std::mem::take(&mut s.views))
        .collect();
    let steps = {
        let mut controllers: Vec<&mut C> = slots.iter_mut().map(|s| &mut *s.controller).collect();
        let observations: Vec<_> = observed.iter().zip(&views).map(|(o, v)| o.raw(v)).collect();
        let _controllers = PHASES.controllers.time();
        step_controllers(&mut controllers, &observations)
    };
    slots
        .par_iter_mut()
        .zip(observed)
        .zip(views)
        .zip(steps)
        .map(|(((s, observed), views), step)| {
            let step = step?;
            flatten(catch_panic(|| s.episode.act(&observed, step, views)))
        })
        .collect()
}

/// The controllers' answers, controller k observing `observations[k]`: one
/// [`Controller::step_all`] per thread of the current rayon pool, over a contiguous share
/// of the controllers (the model's kernels run on the calling thread, so one batch of all
/// would leave the other cores idle). A panic fails the share it happened in.
pub fn step_controllers<C: Controller + Send>(
    controllers: &mut [&mut C],
    observations: &[dpl_model::RawObservation<'_>],
) -> Vec<Result<Step, Fault>> {
    let per = controllers
        .len()
        .div_ceil(rayon::current_num_threads().max(1))
        .max(1);
    controllers
        .par_chunks_mut(per)
        .zip(observations.par_chunks(per))
        .flat_map_iter(|(cs, os)| match catch_panic(|| C::step_all(cs, os)) {
            Ok(steps) => steps
                .into_iter()
                .map(|s| s.map_err(|e| (FailureKind::Error, e.to_string())))
                .collect::<Vec<_>>(),
            Err(message) => cs
                .iter()
                .map(|_| Err((FailureKind::Panic, message.clone())))
                .collect(),
        })
        .collect()
}

/// A guarded call's result with its fault classified: an error or a panic, with the
/// message.
fn flatten<T>(r: Result<Result<T, Error>, String>) -> Result<T, Fault> {
    match r {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err((FailureKind::Error, e.to_string())),
        Err(message) => Err((FailureKind::Panic, message)),
    }
}

fn faulted(t: &BatchTrial<'_>, kind: FailureKind, message: String) -> Trial {
    Trial::faulted(t.index, t.seed, t.placement, kind, message)
}

fn finish(mut episode: Episode<'_>, t: &BatchTrial<'_>, end: Ending) -> Trial {
    episode.finish(t.index, t.seed, t.placement, end)
}

/// Ends the episodes whose end is due at this control instant.
fn end_due<C>(
    slots: &mut Vec<Slot<'_, '_, C>>,
    trials: &[BatchTrial<'_>],
    done: &mut [Option<Trial>],
) {
    let mut running = Vec::with_capacity(slots.len());
    for mut slot in slots.drain(..) {
        let t = &trials[slot.at];
        match catch_panic(|| slot.episode.due_end()) {
            Ok(None) => running.push(slot),
            Ok(Some(end)) => done[slot.at] = Some(finish(slot.episode, t, end)),
            Err(message) => done[slot.at] = Some(faulted(t, FailureKind::Panic, message)),
        }
    }
    *slots = running;
}

/// Renders the task cameras of the episodes that look or record, and the bird's-eye
/// cameras of those that record, as tiles: the episodes split into one contiguous group
/// per renderer, the groups rendered in parallel. A failed render ends the episodes of
/// its group.
fn render<C>(
    slots: &mut Vec<Slot<'_, '_, C>>,
    renderers: &mut [Renderer],
    trials: &[BatchTrial<'_>],
    done: &mut [Option<Trial>],
) {
    let looking: Vec<usize> = (0..slots.len())
        .filter(|&k| slots[k].episode.renders())
        .collect();
    let per = looking.len().div_ceil(renderers.len().max(1)).max(1);
    let chunks: Vec<&[usize]> = looking.chunks(per).collect();
    let rendered: Vec<Result<Vec<Views>, Error>> = {
        let groups: Vec<Vec<Request<'_>>> = chunks
            .iter()
            .map(|ks| ks.iter().map(|&k| Request::of(&slots[k].episode)).collect())
            .collect();
        groups
            .par_iter()
            .zip(renderers.par_iter_mut())
            .map(|(group, renderer)| render_group(group, renderer))
            .collect()
    };
    let mut failed = vec![false; slots.len()];
    for (ks, result) in chunks.iter().zip(rendered) {
        match result {
            Ok(views) => {
                for (&k, v) in ks.iter().zip(views) {
                    slots[k].views = v;
                }
            }
            Err(e) => {
                for &k in *ks {
                    failed[k] = true;
                    let at = slots[k].at;
                    done[at] = Some(faulted(&trials[at], FailureKind::Error, e.to_string()));
                }
            }
        }
    }
    let mut keep = failed.into_iter().map(|f| !f);
    slots.retain(|_| keep.next().unwrap_or(true));
}

/// What one episode asks to be rendered at a control instant.
struct Request<'e> {
    world: &'e World,
    camera: &'e Camera,
    birdseye: Option<&'e Camera>,
}

impl<'e> Request<'e> {
    fn of(episode: &'e Episode<'_>) -> Self {
        let (world, camera, birdseye) = episode.cameras();
        Self {
            world,
            camera,
            birdseye,
        }
    }
}

/// One renderer's group: the task cameras as tiles, then the bird's-eye cameras of the
/// recording episodes as tiles; the views in the group's order.
fn render_group(group: &[Request<'_>], renderer: &mut Renderer) -> Result<Vec<Views>, Error> {
    let task: Vec<_> = group.iter().map(|r| (r.world, r.camera)).collect();
    let birdseye: Vec<_> = group
        .iter()
        .filter_map(|r| r.birdseye.map(|c| (r.world, c)))
        .collect();
    let mut task_frames = tiles(renderer, &task)?.into_iter();
    let mut bird_frames = tiles(renderer, &birdseye)?.into_iter();
    Ok(group
        .iter()
        .map(|r| Views {
            task: task_frames.next(),
            birdseye: r.birdseye.and_then(|_| bird_frames.next()),
        })
        .collect())
}

/// The frames of `views`, in order: one tiled render per image size (the cameras of one
/// task and controller share theirs).
pub(super) fn tiles(
    renderer: &mut Renderer,
    views: &[(&World, &Camera)],
) -> Result<Vec<Frame>, Error> {
    let size = |i: usize| (views[i].1.width, views[i].1.height);
    let mut sizes: Vec<(u32, u32)> = (0..views.len()).map(size).collect();
    sizes.sort_unstable();
    sizes.dedup();
    let mut frames: Vec<Option<Frame>> = views.iter().map(|_| None).collect();
    for wh in sizes {
        let group: Vec<usize> = (0..views.len()).filter(|&i| size(i) == wh).collect();
        let of_size: Vec<_> = group.iter().map(|&i| views[i]).collect();
        for (&i, frame) in group.iter().zip(renderer.render_tiles(&of_size)?) {
            frames[i] = Some(frame);
        }
    }
    Ok(frames.into_iter().flatten().collect())
}
