//! The profiles of `dpl reproduce`: how many demonstrations, how long a training, which
//! checkpoints are candidates and how many trials. The placement seeds each stage draws
//! from are the protocol's ([`super::protocol`]).

use super::protocol::PROTOCOL_VERSION;
use dpl_model::LrSchedule;
use serde::{Deserialize, Serialize};

/// How big a reproduction is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Profile {
    /// For a 2-core CPU machine: 32×32 images, 50 epochs, the checkpoint of epochs 35, 40,
    /// 45 or 50 chosen by 8 closed-loop trials, 36 trials per task × model (about 8 minutes
    /// per task and three models on a 2-core Xeon; docs/performance.md). Two settings differ from Table I / eipl because they matter in
    /// so short a training (measured for (iii), drawer, 36 trials, training seeds 0 and 1):
    /// a soft-argmax temperature of 1e-2 instead of 1e-4 (at 60 epochs: 16 and 10
    /// successes against 11 and 0), and the learning rate decayed on a cosine instead of
    /// held (at 55 epochs: 15 and 33; held, seed 0: 5). The selection is there because the
    /// closed loop of so short a training swings from epoch to epoch, and its validation
    /// loss does not tell (measured at 55 epochs, (iii), seeds 0 and 2: the snapshots of
    /// epochs 35–55 succeeded in 8–19 and 0–15 of 36 trials; 12 selection trials picked
    /// the best at both seeds).
    Quick,
    /// Three training seeds at Table I's 64×64 px, otherwise quick's training, selection
    /// and trials: the profile whose results docs/evaluation.md is to report (hours on a
    /// 2-core CPU machine; its jobs resume).
    Standard,
    /// Table I (64×64), 36 trials per task × model, long training (1000 epochs, the
    /// checkpoint of epochs 500, 600, …, 1000 chosen by 12 trials): a long CPU run or a GPU.
    Paper,
    /// For tests of the pipeline itself: 6 demonstrations at 16×16, 2 epochs (the
    /// checkpoint chosen by 1 trial), 2 trials — seconds, and numbers that mean nothing.
    Smoke,
}

/// The sizes of a profile.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ProfileSettings {
    /// Demonstrations per task.
    pub demos: usize,
    /// Image side.
    pub image_size: u32,
    /// Training epochs.
    pub epochs: usize,
    /// Sequences per mini-batch.
    pub batch_size: usize,
    /// Learning rate.
    pub learning_rate: f64,
    /// Learning-rate schedule over the epochs.
    pub lr_schedule: LrSchedule,
    /// Soft-argmax temperature of the attention encoder.
    pub temperature: f64,
    /// Closed-loop trials per task × model × seed.
    pub trials: usize,
    /// Keep a snapshot every this many epochs and evaluate the one chosen by closed-loop
    /// trials (crate::select); 0: evaluate `model.ckpt` (lowest validation loss).
    pub select_every: usize,
    /// Snapshots of earlier epochs are not candidates.
    pub select_from: usize,
    /// Selection trials per candidate.
    pub select_trials: usize,
    /// The version of the evaluation protocol (its placement-seed families).
    pub protocol: u32,
}

impl Profile {
    /// The profile's settings.
    pub fn settings(self) -> ProfileSettings {
        match self {
            Self::Quick => ProfileSettings {
                demos: 24,
                image_size: 32,
                epochs: 50,
                batch_size: 2,
                learning_rate: 3e-3,
                lr_schedule: LrSchedule::Cosine,
                temperature: 1e-2,
                trials: 36,
                select_every: 5,
                select_from: 35,
                select_trials: 8,
                protocol: PROTOCOL_VERSION,
            },
            Self::Standard => ProfileSettings {
                image_size: 64,
                ..Self::Quick.settings()
            },
            Self::Paper => ProfileSettings {
                demos: 24,
                image_size: 64,
                epochs: 1000,
                batch_size: 5,
                learning_rate: 1e-3,
                lr_schedule: LrSchedule::Constant,
                temperature: 1e-4,
                trials: 36,
                select_every: 100,
                select_from: 500,
                select_trials: 12,
                protocol: PROTOCOL_VERSION,
            },
            Self::Smoke => ProfileSettings {
                demos: 6,
                image_size: 16,
                epochs: 2,
                batch_size: 2,
                learning_rate: 3e-3,
                lr_schedule: LrSchedule::Cosine,
                temperature: 1e-2,
                trials: 2,
                select_every: 1,
                select_from: 1,
                select_trials: 1,
                protocol: PROTOCOL_VERSION,
            },
        }
    }

    /// The default tasks: all three (Tables II–IV have a column each), except for smoke,
    /// whose tests name theirs.
    pub fn default_tasks(self) -> Vec<String> {
        match self {
            Self::Smoke => vec!["drawer".into()],
            Self::Quick | Self::Standard | Self::Paper => {
                vec!["picking".into(), "drawer".into(), "door".into()]
            }
        }
    }

    /// Training seeds per task × model when `--seeds` is not given.
    pub fn default_seeds(self) -> usize {
        match self {
            Self::Standard => 3,
            Self::Quick | Self::Paper | Self::Smoke => 1,
        }
    }
}

impl Profile {
    /// The profile's name as written in `reproduce.json` and `results.json`.
    pub fn name(self) -> String {
        format!("{self:?}").to_lowercase()
    }
}
