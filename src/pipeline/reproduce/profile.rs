//! The profiles of `dpl reproduce`: how many demonstrations, how long a training, which
//! checkpoints are candidates and how many trials. The placement seeds each stage draws
//! from are the protocol's ([`super::protocol`]).

use super::protocol::{Family, PROTOCOL_VERSION};
use crate::Error;
use crate::run::config::{merge, parse_set};
use dpl_model::LrSchedule;
use serde::{Deserialize, Serialize};

/// How big a reproduction is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Profile {
    /// For a 2-core CPU machine: 32×32 images, 50 epochs (the validation loss every 5th),
    /// the checkpoint of epochs 35, 40, 45 or 50 chosen by 8 closed-loop trials, 36 trials
    /// per task × model, each trial's first [`BLEND_IN`] commands blended in from the
    /// measured pose (12–16 minutes for the three tasks on a 2-core AMD EPYC with AVX-512,
    /// 16–20 on one without, by sitting; docs/performance.md). Three settings differ from
    /// Table I / eipl because they matter in so short a training (measured for (iii), drawer, 36 trials, training seeds 0 and 1):
    /// a soft-argmax temperature of 1e-2 instead of 1e-4 (at 60 epochs: 16 and 10
    /// successes against 11 and 0), the learning rate decayed on a cosine instead of
    /// held (at 55 epochs: 15 and 33; held, seed 0: 5), and a joint-input noise of 0.2
    /// of the range instead of 0.1 (all three tasks: 152 of 216 against 141; the drawer
    /// 49 against 42). The selection is there because the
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

/// How many first commands every profile blends in from the measured pose: chosen at
/// development placements only (quick-trained (iii) on all three tasks: K = 3, 5 and 8
/// tried at seed 0, 5 best, and 5 confirmed at seed 1000; docs/evaluation.md, "Input
/// mixing α and the jerk").
pub const BLEND_IN: usize = 5;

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
    /// Training's Gaussian noise on the joint-like inputs (commands, joints, the other
    /// modality) as a fraction of their normalised range (`train.noise.joint_noise`): what
    /// makes a model read its reach from the image rather than from the joint history.
    /// Quick and standard take [`QUICK_JOINT_NOISE`], paper and smoke eipl's 0.1. Absent in
    /// directories begun before it was a setting, which trained with 0.1 and read it (so
    /// quick and standard refuse them).
    #[serde(default = "eipl_joint_noise")]
    pub joint_noise: f64,
    /// Closed-loop trials per task × model × seed.
    pub trials: usize,
    /// Keep a snapshot every this many epochs and evaluate the one chosen by closed-loop
    /// trials (crate::select); 0: evaluate `model.ckpt` (lowest validation loss).
    pub select_every: usize,
    /// Snapshots of earlier epochs are not candidates.
    pub select_from: usize,
    /// Selection trials per candidate.
    pub select_trials: usize,
    /// The validation loss every this many epochs and after the last (`train.validate_every`;
    /// 1: every epoch). `model.ckpt`, the lowest of them, is a selection candidate only
    /// where its epoch is not already a snapshot's. Absent in directories begun before it
    /// existed, which validated every epoch and read 1.
    #[serde(default = "every_epoch")]
    pub validate_every: usize,
    /// Blend each trial's first this many commands in from the measured pose, in the
    /// selection's and the test's trials and the 10 Hz replay's alike (`dpl eval
    /// --blend-in`); 0: off. Absent in directories begun before it existed, which read 0
    /// and so are refused by a profile that blends.
    #[serde(default)]
    pub blend_in: usize,
    /// The version of the evaluation protocol (its placement-seed families).
    pub protocol: u32,
    /// The version of the task scenes and cameras ([`dpl_tasks::SCENES_VERSION`]). Absent
    /// in directories begun before it was recorded, whose picking images came from the
    /// shared front camera: they read 1 and are refused.
    #[serde(default = "first_scenes")]
    pub scenes: u32,
    /// The family the evaluation's trials (and the references beside them) draw their
    /// placements from: `test` for every profile; `development` for a study that chooses
    /// settings (`dpl reproduce --placements development`), whose report says it is not a
    /// result. Absent in directories begun before it existed, which were all test.
    #[serde(default = "test_family")]
    pub placements: Family,
}

fn every_epoch() -> usize {
    1
}

fn first_scenes() -> u32 {
    1
}

/// The training's default joint-input noise (`dpl_model::NoiseConfig`'s, eipl's 0.1).
fn eipl_joint_noise() -> f64 {
    dpl_model::data::NoiseConfig::new().joint_noise
}

/// The quick and standard profiles' joint-input noise: chosen at development placements
/// only ((iii), training seeds 0 and 1, 36 trials a cell, by a rule written before either
/// arm ran: 152 successes of 216 against 0.1's 141, the drawer 49 against 42;
/// docs/evaluation.md, "Joint-input noise 0.2 instead of 0.1").
pub const QUICK_JOINT_NOISE: f64 = 0.2;

fn test_family() -> Family {
    Family::Test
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
                joint_noise: QUICK_JOINT_NOISE,
                trials: 36,
                select_every: 5,
                select_from: 35,
                select_trials: 8,
                validate_every: 5,
                blend_in: BLEND_IN,
                protocol: PROTOCOL_VERSION,
                scenes: dpl_tasks::SCENES_VERSION,
                placements: Family::Test,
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
                joint_noise: eipl_joint_noise(),
                trials: 36,
                select_every: 100,
                select_from: 500,
                select_trials: 12,
                validate_every: 10,
                blend_in: BLEND_IN,
                protocol: PROTOCOL_VERSION,
                scenes: dpl_tasks::SCENES_VERSION,
                placements: Family::Test,
            },
            Self::Smoke => ProfileSettings {
                demos: 6,
                image_size: 16,
                epochs: 2,
                batch_size: 2,
                learning_rate: 3e-3,
                lr_schedule: LrSchedule::Cosine,
                temperature: 1e-2,
                joint_noise: eipl_joint_noise(),
                trials: 2,
                select_every: 1,
                select_from: 1,
                select_trials: 1,
                validate_every: 1,
                blend_in: BLEND_IN,
                protocol: PROTOCOL_VERSION,
                scenes: dpl_tasks::SCENES_VERSION,
                placements: Family::Test,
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

/// A point of the sweep axes besides tasks, models and seeds: how many demonstrations per
/// task, at which image side.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Condition {
    /// Demonstrations per task.
    pub demos: usize,
    /// Image side (px).
    pub image_size: u32,
}

/// The fewest demonstrations of a sweep: the five teaching positions and one validation
/// position.
pub const MIN_DEMOS: usize = 6;

/// The image sides a run may have (px).
pub const IMAGE_SIDES: std::ops::RangeInclusive<u32> = 8..=256;

/// How many of `n` demonstrations are trained on: the first round holds the five teaching
/// and the four validation positions, later rounds teaching positions only
/// (`dpl_tasks::demos::demo_placements`).
pub fn training_demos(n: usize) -> usize {
    n - n.saturating_sub(5).min(4)
}

impl ProfileSettings {
    /// The profile's own point of the sweep axes.
    pub fn condition(&self) -> Condition {
        Condition {
            demos: self.demos,
            image_size: self.image_size,
        }
    }

    /// The `--set` overrides a training run of these settings gets (`dpl train`): its
    /// seed, batch size, learning rate and schedule, the attention's temperature, the
    /// validation cadence and the joint-input noise.
    ///
    /// ```
    /// use dpl_testbed::pipeline::reproduce::Profile;
    /// let sets = Profile::Quick.settings().overrides(2);
    /// assert!(sets.contains(&"train.seed=2".to_string()));
    /// assert!(sets.contains(&"train.lr_schedule=cosine".to_string()));
    /// ```
    pub fn overrides(&self, seed: usize) -> Vec<String> {
        vec![
            format!("train.seed={seed}"),
            format!("train.batch_size={}", self.batch_size),
            format!("train.learning_rate={}", self.learning_rate),
            format!("model.temperature={}", self.temperature),
            format!("train.lr_schedule={}", self.lr_schedule.name()),
            format!("train.validate_every={}", self.validate_every),
            format!("train.noise.joint_noise={}", self.joint_noise),
        ]
    }

    /// These settings with `changes` (`key=value`, `dpl reproduce --set`) applied in order:
    /// a study at development placements of a setting the profile might take. The keys are
    /// the fields of [`ProfileSettings`] but `protocol`, `scenes` (what the code is) and
    /// `placements` (`--placements` says where trials draw from); values are parsed and type-checked as `dpl train
    /// --set` does (TOML, else a string: `lr_schedule=constant`). An unknown key, a value of the wrong kind or a
    /// combination no run could have ([`ProfileSettings::check`]) is refused, naming it.
    ///
    /// ```
    /// use dpl_testbed::pipeline::reproduce::Profile;
    /// let quick = Profile::Quick.settings();
    /// let short = quick.with_changes(&["epochs=30".into(), "select_from=20".into()]).unwrap();
    /// assert_eq!((short.epochs, short.select_from, short.batch_size), (30, 20, 2));
    /// assert!(quick.with_changes(&["epoch=30".into()]).is_err());
    /// assert!(quick.with_changes(&["select_from=60".into()]).is_err());
    /// ```
    pub fn with_changes(&self, changes: &[String]) -> Result<Self, Error> {
        let refused =
            |change: &str, message: String| Error::Run(format!("--set {change}: {message}"));
        let mut value = toml::Value::try_from(self).map_err(|e| Error::Run(e.to_string()))?;
        let changeable: Vec<String> = value
            .as_table()
            .into_iter()
            .flat_map(|t| t.keys())
            .filter(|k| !matches!(k.as_str(), "protocol" | "scenes" | "placements"))
            .cloned()
            .collect();
        for change in changes {
            let overlay = parse_set(change).map_err(Error::Run)?;
            let key = overlay.as_table().and_then(|t| t.keys().next());
            if !key.is_some_and(|k| changeable.contains(k)) {
                return Err(refused(
                    change,
                    format!(
                        "`{}` is not a setting that can change (settings: {})",
                        key.map_or("", String::as_str),
                        changeable.join(", ")
                    ),
                ));
            }
            merge(&mut value, &overlay, "").map_err(|m| refused(change, m))?;
        }
        let changed: Self = value
            .try_into()
            .map_err(|e: toml::de::Error| refused(&changes.join(" --set "), e.to_string()))?;
        changed.check()?;
        Ok(changed)
    }

    /// Refuses settings no run could have: no demonstrations to train on, an image side
    /// outside 8–256 px, no epoch, batch, trial or validation cadence, a rate or
    /// temperature that is not a positive number, a selection window that holds fewer
    /// than two candidates, a joint-input noise that is negative or not finite.
    pub fn check(&self) -> Result<(), Error> {
        let bad = |what: &str| Err(Error::Run(format!("profile settings: {what}")));
        if self.demos < MIN_DEMOS {
            return bad(&format!("demos = {} (at least {MIN_DEMOS})", self.demos));
        }
        if !IMAGE_SIDES.contains(&self.image_size) {
            return bad(&format!("image_size = {} (8 to 256 px)", self.image_size));
        }
        for (name, v) in [
            ("epochs", self.epochs),
            ("batch_size", self.batch_size),
            ("trials", self.trials),
            ("validate_every", self.validate_every),
        ] {
            if v == 0 {
                return bad(&format!("{name} = 0 (at least 1)"));
            }
        }
        for (name, v) in [
            ("learning_rate", self.learning_rate),
            ("temperature", self.temperature),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(&format!("{name} = {v} (a positive number)"));
            }
        }
        if !(self.joint_noise.is_finite() && self.joint_noise >= 0.0) {
            return bad(&format!(
                "joint_noise = {} (a number ≥ 0)",
                self.joint_noise
            ));
        }
        if self.select_every > 0
            && (self.select_trials == 0
                || self.select_from == 0
                || self.select_from + self.select_every > self.epochs)
        {
            return bad(&format!(
                "select_every = {}, select_from = {}, select_trials = {} over {} epochs: the selection needs trials and two candidates (a snapshot at select_from, another select_every later, by the last epoch)",
                self.select_every, self.select_from, self.select_trials, self.epochs
            ));
        }
        Ok(())
    }

    /// These settings at `c`, **at equal compute**: the epochs (and the snapshot schedule
    /// of the checkpoint selection) scale with the training demonstrations, so every point
    /// trains on as many sequences as the profile does. Epochs are rounded, and kept to
    /// at least two selection candidates (two epochs, the first candidate an epoch before
    /// the last) where the profile selects. The image side changes nothing else.
    pub fn at(&self, c: Condition) -> Self {
        let ratio = training_demos(self.demos) as f64 / training_demos(c.demos) as f64;
        let scaled = |v: usize| ((v as f64 * ratio).round() as usize).max(1);
        let mut s = Self {
            demos: c.demos,
            image_size: c.image_size,
            epochs: scaled(self.epochs),
            validate_every: scaled(self.validate_every),
            ..*self
        };
        if self.select_every > 0 {
            s.epochs = s.epochs.max(2);
            s.select_every = scaled(self.select_every).min(s.epochs - 1);
            s.select_from = scaled(self.select_from).clamp(1, s.epochs - s.select_every);
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sweep_point_trains_on_as_many_sequences_as_the_profile() {
        let quick = Profile::Quick.settings();
        assert_eq!(quick.at(quick.condition()), quick);
        // 24 demonstrations train on 20, 96 on 92, 384 on 380: 50 epochs × 20 = 1,000
        // sequences become 10.9 and 2.6 epochs, rounded.
        let (d96, d384) = (
            quick.at(Condition {
                demos: 96,
                image_size: 32,
            }),
            quick.at(Condition {
                demos: 384,
                image_size: 32,
            }),
        );
        assert_eq!((d96.epochs, d96.select_every, d96.select_from), (11, 1, 8));
        assert_eq!(
            (d384.epochs, d384.select_every, d384.select_from),
            (3, 1, 2)
        );
        // Fewer demonstrations train longer; the image side alone changes nothing else.
        let d12 = quick.at(Condition {
            demos: 12,
            image_size: 32,
        });
        assert_eq!(
            (d12.epochs, d12.select_every, d12.select_from),
            (125, 13, 88)
        );
        let px64 = quick.at(Condition {
            demos: 24,
            image_size: 64,
        });
        assert_eq!(
            px64,
            ProfileSettings {
                image_size: 64,
                ..quick
            }
        );
        // The smoke profile's 2 epochs stay 2 with two candidates.
        let smoke = Profile::Smoke.settings();
        let s12 = smoke.at(Condition {
            demos: 12,
            image_size: 16,
        });
        assert_eq!((s12.epochs, s12.select_every, s12.select_from), (2, 1, 1));
    }

    /// Each profile's joint noise and a study's are what their trainings get (the other
    /// noise terms stay the training's defaults), and a directory begun before the setting
    /// existed reads the 0.1 it trained with.
    #[test]
    fn the_joint_noise_reaches_the_training_and_older_directories_read_the_default() {
        use crate::run::config::{ConfigSources, RunConfig, resolve_config};
        use dpl_model::data::NoiseConfig;
        let trained = |s: &ProfileSettings| {
            let defaults = RunConfig::new(
                dpl_model::Variant::Single,
                4,
                32,
                dpl_tasks::Modality::Torques,
            );
            let sources = ConfigSources {
                set: s.overrides(0),
                ..Default::default()
            };
            resolve_config(defaults, &sources).unwrap().train.noise
        };
        for p in [Profile::Paper, Profile::Smoke] {
            assert_eq!(trained(&p.settings()), NoiseConfig::new(), "{p:?}");
        }
        for p in [Profile::Quick, Profile::Standard] {
            let noise = trained(&p.settings());
            assert_eq!(noise.joint_noise, 0.2, "{p:?}");
            assert_eq!(noise.with_joint_noise(0.1), NoiseConfig::new(), "{p:?}");
        }
        let smoke = Profile::Smoke.settings();
        let study = smoke.with_changes(&["joint_noise=0.25".into()]).unwrap();
        assert_eq!(trained(&study).joint_noise, 0.25);
        // A directory begun before the setting existed trained with 0.1 and reads it.
        for p in [Profile::Quick, Profile::Smoke] {
            let mut older = serde_json::to_value(p.settings()).unwrap();
            older.as_object_mut().unwrap().remove("joint_noise");
            let read: ProfileSettings = serde_json::from_value(older).unwrap();
            assert_eq!(read.joint_noise, 0.1, "{p:?}");
        }
    }

    #[test]
    fn changes_apply_in_order_and_bad_ones_name_the_key_or_value() {
        let quick = Profile::Quick.settings();
        assert_eq!(quick.with_changes(&[]).unwrap(), quick);
        let changed = quick
            .with_changes(&[
                "epochs=30".into(),
                "select_from = 20".into(),
                "lr_schedule=constant".into(),
                "learning_rate=1e-3".into(),
                "epochs=40".into(),
            ])
            .unwrap();
        assert_eq!(
            changed,
            ProfileSettings {
                epochs: 40,
                select_from: 20,
                lr_schedule: LrSchedule::Constant,
                learning_rate: 1e-3,
                ..quick
            }
        );
        let refused = |change: &str| {
            quick
                .with_changes(&[change.to_string()])
                .unwrap_err()
                .to_string()
        };
        for (change, named) in [
            ("epoch=30", "`epoch` is not a setting"),
            ("protocol=1", "`protocol` is not a setting"),
            ("scenes=1", "`scenes` is not a setting"),
            ("placements=test", "`placements` is not a setting"),
            ("epochs", "expected key=value"),
            ("epochs=-3", "epochs=-3"),
            ("lr_schedule=wobbly", "wobbly"),
            ("epochs=0", "epochs = 0"),
            ("validate_every=0", "validate_every = 0"),
            ("temperature=0", "temperature = 0"),
            ("joint_noise=-0.1", "joint_noise = -0.1"),
            ("joint_noise=nan", "joint_noise = NaN"),
            ("image_size=4", "image_size = 4"),
            ("demos=5", "demos = 5"),
            // The window 35..50 holds no candidate after epoch 30.
            ("epochs=30", "select_from = 35"),
        ] {
            let message = refused(change);
            assert!(message.contains(named), "{change}: {message}");
        }
        // Every profile's own settings pass the same check.
        for p in [
            Profile::Quick,
            Profile::Standard,
            Profile::Paper,
            Profile::Smoke,
        ] {
            p.settings().check().unwrap();
        }
    }

    #[test]
    fn the_training_demonstrations_are_the_demonstrators_train_split() {
        let task = dpl_tasks::task("drawer").unwrap();
        for n in [6, 7, 9, 10, 12, 24, 96] {
            let placements = dpl_tasks::demos::demo_placements(task.as_ref(), n).unwrap();
            let train = placements
                .iter()
                .filter(|p| p.split == dpl_tasks::Split::Train)
                .count();
            assert_eq!(training_demos(n), train, "{n} demonstrations");
        }
    }
}
