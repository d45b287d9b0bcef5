//! A run's configuration, layered: embedded defaults (Table I, K and image size from the
//! dataset, the other modality m from its task) ← `--config FILE.toml` ←
//! `--model`/`--epochs`/`--modality` ← `--set key=value`. A key that does not exist, or a
//! value of the wrong type, is refused and reported against the source that set it.

use crate::{Error, WithPath};
use dpl_model::{DplConfig, TrainConfig, Variant};
use dpl_tasks::Modality;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A run's configuration as written to `RUN/config.toml`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunConfig {
    /// The model.
    pub model: DplConfig,
    /// Training.
    pub train: TrainConfig,
    /// What the model reads from the dataset.
    #[serde(default)]
    pub data: DataConfig,
}

/// The `[data]` section: what the dataset feeds the model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DataConfig {
    /// The other modality m: `torques`, `wrench` or `torques+wrench` ([`Modality`]);
    /// `model.other_dim` follows it.
    pub modality: String,
}

impl Default for DataConfig {
    /// The joint torques (what every run held before the wrench existed).
    fn default() -> Self {
        Self::of(Modality::Torques)
    }
}

impl DataConfig {
    /// The section for `modality`.
    pub fn of(modality: Modality) -> Self {
        Self {
            modality: modality.name().to_string(),
        }
    }
}

impl RunConfig {
    /// The configuration of `variant` with `points` attention points on `image_size`-pixel
    /// frames and m from `modality` (the rest Table I's).
    pub fn new(variant: Variant, points: usize, image_size: usize, modality: Modality) -> Self {
        Self {
            model: DplConfig::new(variant, points)
                .with_image_size(image_size)
                .with_other_dim(modality.width()),
            train: TrainConfig::new(),
            data: DataConfig::of(modality),
        }
    }

    /// The other modality m, parsed.
    pub fn modality(&self) -> Result<Modality, dpl_tasks::modality::UnknownModality> {
        self.data.modality.parse()
    }
}

/// Merges `overlay` into `base`, refusing keys that `base` does not have and values of
/// another type (also what `dpl reproduce --set` changes a profile's settings with).
pub(crate) fn merge(
    base: &mut toml::Value,
    overlay: &toml::Value,
    path: &str,
) -> Result<(), String> {
    match (base, overlay) {
        (toml::Value::Table(b), toml::Value::Table(o)) => {
            for (k, v) in o {
                let key = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                let known = b.keys().cloned().collect::<Vec<_>>().join(", ");
                let Some(slot) = b.get_mut(k) else {
                    return Err(format!("unknown setting `{key}` (known here: {known})"));
                };
                merge(slot, v, &key)?;
            }
            Ok(())
        }
        (toml::Value::Table(_), _) => Err(format!("`{path}` is a section, not a value")),
        (slot, v) => {
            let fits = matches!(
                (&*slot, v),
                (
                    toml::Value::Float(_),
                    toml::Value::Float(_) | toml::Value::Integer(_)
                ) | (toml::Value::Integer(_), toml::Value::Integer(_))
                    | (toml::Value::String(_), toml::Value::String(_))
                    | (toml::Value::Boolean(_), toml::Value::Boolean(_))
                    | (toml::Value::Array(_), toml::Value::Array(_))
            );
            if !fits {
                return Err(format!(
                    "`{path}` expects a {}, got {}",
                    slot.type_str(),
                    v.type_str()
                ));
            }
            *slot = match (&*slot, v) {
                (toml::Value::Float(_), toml::Value::Integer(i)) => toml::Value::Float(*i as f64),
                _ => v.clone(),
            };
            Ok(())
        }
    }
}

/// Parses `key.path=value` into a nested table (value as TOML, else as a string).
pub(crate) fn parse_set(item: &str) -> Result<toml::Value, String> {
    let (key, value) = item
        .split_once('=')
        .ok_or_else(|| format!("--set `{item}`: expected key=value"))?;
    let key = key.trim();
    if key.is_empty() || key.split('.').any(|p| p.is_empty()) {
        return Err(format!("--set `{item}`: empty key"));
    }
    let value = value.trim();
    let parsed = toml::from_str::<toml::Table>(&format!("v = {value}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(value.to_string()));
    let mut v = parsed;
    for part in key.rsplit('.') {
        let mut t = toml::Table::new();
        t.insert(part.to_string(), v);
        v = toml::Value::Table(t);
    }
    Ok(v)
}

/// How a run's configuration is put together.
#[derive(Debug, Clone, Default)]
pub struct ConfigSources {
    /// `--config FILE.toml`.
    pub file: Option<PathBuf>,
    /// `--model`.
    pub variant: Option<Variant>,
    /// `--epochs`.
    pub epochs: Option<usize>,
    /// `--modality`.
    pub modality: Option<Modality>,
    /// `--set key=value`, in order.
    pub set: Vec<String>,
}

/// Resolves the configuration: defaults (Table I, K and image size from the dataset) ←
/// file ← `--model`/`--epochs` ← `--set`.
pub fn resolve_config(defaults: RunConfig, sources: &ConfigSources) -> Result<RunConfig, Error> {
    let config_error = |path: &Path, message: String| Error::Config {
        path: path.to_path_buf(),
        message,
    };
    let mut value = toml::Value::try_from(&defaults)
        .map_err(|e| config_error(Path::new("<defaults>"), e.to_string()))?;
    if let Some(file) = &sources.file {
        let text = std::fs::read_to_string(file).with_path(file)?;
        let overlay: toml::Value = toml::from_str::<toml::Table>(&text)
            .map(toml::Value::Table)
            .map_err(|e| config_error(file, e.to_string()))?;
        merge(&mut value, &overlay, "").map_err(|m| config_error(file, m))?;
    }
    let flags = Path::new("<command line>");
    let mut overlays = Vec::new();
    if let Some(v) = sources.variant {
        overlays.push(format!("model.variant=\"{}\"", v.name()));
    }
    if let Some(e) = sources.epochs {
        overlays.push(format!("train.epochs={e}"));
    }
    if let Some(m) = sources.modality {
        overlays.push(format!("data.modality=\"{m}\""));
    }
    overlays.extend(sources.set.iter().cloned());
    for item in &overlays {
        let overlay = parse_set(item).map_err(|m| config_error(flags, m))?;
        merge(&mut value, &overlay, "").map_err(|m| config_error(flags, m))?;
    }
    // A bad value is reported against the source that set it: the command line when a
    // flag names the key, else the file.
    let source_of = |key: &str| -> &Path {
        let flagged = overlays
            .iter()
            .any(|o| o.split('=').next().is_some_and(|k| k.trim() == key));
        match &sources.file {
            Some(file) if !flagged => file,
            _ => flags,
        }
    };
    let mut config: RunConfig = value.try_into().map_err(|e: toml::de::Error| {
        config_error(sources.file.as_deref().unwrap_or(flags), e.to_string())
    })?;
    let modality = config
        .modality()
        .map_err(|e| config_error(source_of("data.modality"), e.to_string()))?;
    // model.other_dim follows data.modality; set to anything else it is refused.
    if config.model.other_dim == defaults.model.other_dim {
        config.model.other_dim = modality.width();
    } else if config.model.other_dim != modality.width() {
        return Err(config_error(
            source_of("model.other_dim"),
            format!(
                "model.other_dim = {} does not fit data.modality = \"{modality}\" ({} values)",
                config.model.other_dim,
                modality.width()
            ),
        ));
    }
    dpl_model::model::validate(&config.model)
        .map_err(|e| config_error(source_of(&format!("model.{}", e.key)), e.to_string()))?;
    config.train.validate().map_err(|e| {
        let key = match &e {
            dpl_model::train::TrainError::Setting { key, .. } => format!("train.{key}"),
            _ => String::new(),
        };
        config_error(source_of(&key), e.to_string())
    })?;
    Ok(config)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn defaults() -> RunConfig {
        RunConfig::new(Variant::Single, 4, 64, Modality::Torques)
    }

    #[test]
    fn the_other_modality_sets_its_width() {
        let resolve = |modality, set: &[&str]| {
            resolve_config(
                defaults(),
                &ConfigSources {
                    modality,
                    set: set.iter().map(|s| s.to_string()).collect(),
                    ..Default::default()
                },
            )
        };
        let c = resolve(None, &[]).unwrap();
        assert_eq!(
            (c.modality().unwrap(), c.model.other_dim),
            (Modality::Torques, 8)
        );
        let c = resolve(Some(Modality::Wrench), &[]).unwrap();
        assert_eq!((c.data.modality.as_str(), c.model.other_dim), ("wrench", 6));
        let c = resolve(None, &["data.modality=\"torques+wrench\""]).unwrap();
        assert_eq!(c.model.other_dim, 14);
        let c = resolve(Some(Modality::Wrench), &["model.other_dim=6"]).unwrap();
        assert_eq!(c.model.other_dim, 6);
        let err = resolve(Some(Modality::Wrench), &["model.other_dim=5"])
            .unwrap_err()
            .to_string();
        assert!(err.contains("does not fit data.modality"), "{err}");
        let err = resolve(None, &["data.modality=\"force\""])
            .unwrap_err()
            .to_string();
        assert!(err.contains("unknown modality `force`"), "{err}");
        // A config.toml written before the [data] section still reads (torques).
        let mut value = toml::Value::try_from(defaults()).unwrap();
        let table = value.as_table_mut().unwrap();
        table.remove("data");
        let text = toml::to_string(&value).unwrap();
        let parsed: RunConfig = toml::from_str(&text).unwrap();
        assert_eq!(parsed.data, DataConfig::default());
    }

    #[test]
    fn config_layers_and_unknown_keys() {
        let c = resolve_config(
            defaults(),
            &ConfigSources {
                variant: Some(Variant::Separate),
                epochs: Some(7),
                set: vec![
                    "train.learning_rate=0.01".into(),
                    "train.noise.image_noise=0".into(),
                ],
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(c.model.variant, Variant::Separate);
        assert_eq!(c.train.epochs, 7);
        assert_eq!(c.train.learning_rate, 0.01);
        assert_eq!(c.train.noise.image_noise, 0.0);
        for (set, needle) in [
            (
                "train.learnig_rate=0.1",
                "unknown setting `train.learnig_rate`",
            ),
            ("model.points=0", "K must be at least 1"),
            ("train.epochs=\"many\"", "expects a integer"),
            ("train", "expected key=value"),
            ("model.variant=\"iv\"", "unknown variant"),
        ] {
            let err = resolve_config(
                defaults(),
                &ConfigSources {
                    set: vec![set.into()],
                    ..Default::default()
                },
            )
            .unwrap_err()
            .to_string();
            assert!(err.contains(needle), "{set}: {err}");
        }
    }
}
