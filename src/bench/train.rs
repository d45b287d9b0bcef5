//! `dpl bench train`: training throughput of the Table-I model on synthetic sequences,
//! per backend, image-layer implementation and recurrent variant, with an optional
//! per-part breakdown of the step (`docs/performance.md`).

use crate::Error;
use dpl_model::Kernels;
use dpl_model::burn::optim::{AdamConfig, GradientsParams};
use dpl_model::burn::prelude::Device;
use dpl_model::loss::LossWeightsConfig;
use dpl_model::model::DplConfig;
use dpl_model::profile::{ProfileConfig, ProfileRow, profile_step};
use dpl_model::recurrent::Variant;
use dpl_model::synthetic::moving_blob_batch;
use serde::Serialize;
use std::time::Instant;

/// A CPU backend of burn to measure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Backend {
    /// burn's dispatch default (burn-flex on the CPU; `BURN_DEVICE` overrides it).
    Default,
    /// burn-flex.
    Flex,
    /// burn-ndarray (slow: minutes per variant).
    Ndarray,
}

impl Backend {
    fn device(self) -> Device {
        match self {
            Self::Default => Device::default(),
            Self::Flex => Device::flex(),
            // Deprecated upstream, still measured as the reference CPU backend.
            #[allow(deprecated)]
            Self::Ndarray => Device::ndarray(),
        }
    }

    fn name(self) -> &'static str {
        match self {
            Self::Default => "default",
            Self::Flex => "flex",
            Self::Ndarray => "ndarray",
        }
    }
}

/// What `dpl bench train` measures.
#[derive(Debug, Clone)]
pub struct TrainBenchOptions {
    /// Backends.
    pub backends: Vec<Backend>,
    /// Image-layer implementations.
    pub kernels: Vec<Kernels>,
    /// Sequences per batch.
    pub batch: usize,
    /// Steps per sequence (> 1).
    pub steps: usize,
    /// Timed optimisation steps per variant (after two warm-up steps).
    pub iterations: usize,
    /// Image side (64: Table I).
    pub image_size: usize,
    /// Also time each part of the step.
    pub breakdown: bool,
}

/// One backend × kernels × variant.
#[derive(Debug, Clone, Serialize)]
pub struct TrainResult {
    /// Backend and the device it resolved to.
    pub backend: String,
    /// Image-layer implementation.
    pub kernels: String,
    /// Recurrent part.
    pub variant: String,
    /// Frames (sequence steps) per second of forward + backward + Adam.
    pub frames_per_second: f64,
    /// Every timed step (s).
    pub step_seconds: Vec<f64>,
}

/// One breakdown of a step.
#[derive(Debug, Clone, Serialize)]
pub struct Breakdown {
    /// Backend.
    pub backend: String,
    /// Image-layer implementation.
    pub kernels: String,
    /// Recurrent part.
    pub variant: String,
    /// The parts.
    pub rows: Vec<BreakdownRow>,
}

/// One part of a step.
#[derive(Debug, Clone, Serialize)]
pub struct BreakdownRow {
    /// Part of the step.
    pub part: String,
    /// Times per step.
    pub count: usize,
    /// Forward ms.
    pub forward_ms: f64,
    /// Backward ms.
    pub backward_ms: f64,
}

impl From<&ProfileRow> for BreakdownRow {
    fn from(r: &ProfileRow) -> Self {
        Self {
            part: r.part.clone(),
            count: r.count,
            forward_ms: r.forward_ms,
            backward_ms: r.backward_ms,
        }
    }
}

/// `dpl bench train`.
#[derive(Debug, Clone, Serialize)]
pub struct TrainBench {
    /// Throughput per backend × kernels × variant.
    pub results: Vec<TrainResult>,
    /// With `breakdown`, where each step's time goes.
    pub breakdown: Vec<Breakdown>,
}

impl TrainBenchOptions {
    fn validate(&self) -> Result<(), Error> {
        if self.batch == 0 || self.steps < 2 || self.iterations == 0 {
            return Err(Error::Run(
                "--batch, --steps (> 1) and --iterations must be positive".into(),
            ));
        }
        if !(8..=256).contains(&self.image_size) {
            return Err(Error::Run(format!(
                "--image-size must be in 8..=256 pixels, not {}",
                self.image_size
            )));
        }
        Ok(())
    }
}

/// Measures every backend × kernels × variant of `options`; `each` is called with every
/// result as it is measured.
pub fn train(
    options: &TrainBenchOptions,
    mut each: impl FnMut(&TrainResult),
) -> Result<TrainBench, Error> {
    options.validate()?;
    let mut bench = TrainBench {
        results: Vec::new(),
        breakdown: Vec::new(),
    };
    for &backend in &options.backends {
        let device = backend.device().autodiff();
        let label = format!("{} ({device:?})", backend.name());
        let data = moving_blob_batch(&device, options.batch, options.steps, options.image_size);
        for &kernels in &options.kernels {
            for variant in Variant::ALL {
                let step_seconds = time_steps(options, variant, kernels, &data, &device);
                let frames = (options.batch * options.steps * options.iterations) as f64;
                let result = TrainResult {
                    backend: label.clone(),
                    kernels: kernels.name().into(),
                    variant: variant.name().into(),
                    frames_per_second: frames / step_seconds.iter().sum::<f64>(),
                    step_seconds,
                };
                each(&result);
                bench.results.push(result);
                if options.breakdown {
                    bench
                        .breakdown
                        .push(breakdown(options, variant, kernels, &label, &device));
                }
            }
        }
    }
    Ok(bench)
}

/// The wall seconds of each timed training step, after two warm-up steps (allocator and
/// thread pool).
fn time_steps(
    options: &TrainBenchOptions,
    variant: Variant,
    kernels: Kernels,
    data: &dpl_model::model::SequenceBatch,
    device: &Device,
) -> Vec<f64> {
    let weights = LossWeightsConfig::new().init();
    let mut model = DplConfig::new(variant, 8)
        .with_image_size(options.image_size)
        .init(device);
    model.set_kernels(kernels);
    let mut optim = AdamConfig::new().init();
    let mut seconds = Vec::with_capacity(options.iterations);
    for i in 0..options.iterations + 2 {
        let start = Instant::now();
        let loss = model.sequence_loss(data, data, &weights).total;
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        model = optim.step(1e-3, model, grads);
        if i >= 2 {
            seconds.push(start.elapsed().as_secs_f64());
        }
    }
    seconds
}

fn breakdown(
    options: &TrainBenchOptions,
    variant: Variant,
    kernels: Kernels,
    backend: &str,
    device: &Device,
) -> Breakdown {
    let config = ProfileConfig {
        variant,
        kernels,
        batch: options.batch,
        steps: options.steps,
        iterations: options.iterations,
        points: 8,
        image_size: options.image_size,
    };
    Breakdown {
        backend: backend.into(),
        kernels: kernels.name().into(),
        variant: variant.name().into(),
        rows: profile_step(&config, device)
            .iter()
            .map(BreakdownRow::from)
            .collect(),
    }
}
