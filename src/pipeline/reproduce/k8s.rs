//! The Kubernetes launcher: manifests, not a run. `DIR/k8s/` gets a PersistentVolumeClaim
//! for the output directory, a Job that writes the plan onto it, one Indexed Job per stage
//! (`completionMode: Indexed`; the pod of completion index i runs
//! `dpl reproduce --out <mount> --job <stage>/$JOB_COMPLETION_INDEX`, retried per index
//! with `backoffLimitPerIndex`, Kubernetes ≥ 1.29), and `apply.sh`, which applies them in
//! order and lets each stage start once the one before has ended — complete, or failed in
//! some indices, whose runs the report then names. Jobs of a stage wait for the whole
//! stage before (an Indexed Job cannot wait for one index of another).

use super::plan::{Plan, Stage};
use crate::Error;
use crate::run::files::{create_dir, write_file};
use serde_json::{Value, json};
use std::fmt::Write as _;
use std::path::Path;

/// Options of the Kubernetes manifests.
#[derive(Debug, Clone)]
pub struct K8sOptions {
    /// The container image holding `dpl` (on its PATH) and `/bin/sh`.
    pub image: String,
    /// The prefix of every object's name.
    pub name: String,
    /// Size of the output directory's volume claim (`50Gi`).
    pub storage: String,
    /// The claim's storage class (default: the cluster's).
    pub storage_class: Option<String>,
    /// Where the claim is mounted in the pods: the jobs' `--out`.
    pub mount: String,
    /// CPU request and limit per pod (`2`, `500m`).
    pub cpu: String,
    /// Memory request and limit per pod (`8Gi`).
    pub memory: String,
    /// GPUs (`nvidia.com/gpu`) per training pod; 0: none.
    pub gpus: u32,
    /// Node selector labels `key=value` of every pod.
    pub node_selector: Vec<String>,
    /// Pods of a stage running at once (0: all of the stage's jobs).
    pub parallelism: usize,
}

impl Default for K8sOptions {
    fn default() -> Self {
        Self {
            image: "dpl-testbed:latest".into(),
            name: "dpl".into(),
            storage: "50Gi".into(),
            storage_class: None,
            mount: "/data".into(),
            cpu: "2".into(),
            memory: "8Gi".into(),
            gpus: 0,
            node_selector: vec![],
            parallelism: 0,
        }
    }
}

/// The manifests' files, in the order `apply.sh` applies them.
pub fn files(plan: &Plan, options: &K8sOptions) -> Result<Vec<(String, Value)>, Error> {
    let mut selector = serde_json::Map::new();
    for pair in &options.node_selector {
        let (k, v) = pair
            .split_once('=')
            .ok_or_else(|| Error::Run(format!("--k8s-node-selector `{pair}` is not key=value")))?;
        selector.insert(k.into(), v.into());
    }
    let mut out = vec![("00-pvc.yaml".to_string(), claim(options))];
    let plan_args = plan_command(plan, options);
    out.push((
        "01-plan.yaml".into(),
        job(options, "plan", 1, false, &plan_args, &selector, 0),
    ));
    for (i, s) in plan.stages.iter().enumerate() {
        let command = format!(
            "exec dpl reproduce --out {} --job {}/\"$JOB_COMPLETION_INDEX\"",
            options.mount,
            s.stage.name()
        );
        let gpus = if s.stage == Stage::Train {
            options.gpus
        } else {
            0
        };
        let manifest = job(
            options,
            s.stage.name(),
            s.jobs,
            true,
            &command,
            &selector,
            gpus,
        );
        out.push((format!("{:02}-{}.yaml", i + 2, s.stage.name()), manifest));
    }
    Ok(out)
}

/// The command of the job that writes the plan onto the volume.
fn plan_command(plan: &Plan, options: &K8sOptions) -> String {
    let models: Vec<&str> = plan.models.iter().map(|m| m.name()).collect();
    let axis = |flag: &str, value: fn(&super::profile::Condition) -> usize| {
        let mut values: Vec<String> = Vec::new();
        for v in plan.conditions.iter().map(value).map(|v| v.to_string()) {
            if !values.contains(&v) {
                values.push(v);
            }
        }
        format!(" {flag} {}", values.join(","))
    };
    format!(
        "exec dpl reproduce --out {} --profile {} --tasks {} --models {} --seeds {}{}{} --launcher plan",
        options.mount,
        plan.profile.name(),
        plan.tasks.join(","),
        models.join(","),
        plan.seeds,
        axis("--demos", |c| c.demos),
        axis("--image-size", |c| c.image_size as usize),
    )
}

fn claim(options: &K8sOptions) -> Value {
    let mut spec = json!({
        "accessModes": ["ReadWriteMany"],
        "resources": { "requests": { "storage": options.storage } },
    });
    if let Some(class) = &options.storage_class {
        spec["storageClassName"] = class.clone().into();
    }
    json!({
        "apiVersion": "v1",
        "kind": "PersistentVolumeClaim",
        "metadata": { "name": format!("{}-out", options.name) },
        "spec": spec,
    })
}

/// A Job of `completions` pods running `command` in `/bin/sh`, Indexed when `indexed`.
fn job(
    options: &K8sOptions,
    stage: &str,
    completions: usize,
    indexed: bool,
    command: &str,
    selector: &serde_json::Map<String, Value>,
    gpus: u32,
) -> Value {
    let mut limits = json!({ "cpu": options.cpu, "memory": options.memory });
    if gpus > 0 {
        limits["nvidia.com/gpu"] = gpus.into();
    }
    let mut env = vec![];
    if let Ok(device) = std::env::var("BURN_DEVICE") {
        env.push(json!({ "name": "BURN_DEVICE", "value": device }));
    }
    let container = json!({
        "name": "dpl",
        "image": options.image,
        "command": ["/bin/sh", "-c", command],
        "env": env,
        "resources": { "requests": { "cpu": options.cpu, "memory": options.memory }, "limits": limits },
        "volumeMounts": [{ "name": "out", "mountPath": options.mount }],
    });
    let mut pod = json!({
        "restartPolicy": "Never",
        "containers": [container],
        "volumes": [{ "name": "out", "persistentVolumeClaim": { "claimName": format!("{}-out", options.name) } }],
    });
    if !selector.is_empty() {
        pod["nodeSelector"] = Value::Object(selector.clone());
    }
    let name = format!("{}-{stage}", options.name);
    let parallelism = match options.parallelism {
        0 => completions,
        n => n.min(completions),
    };
    let mut spec = json!({
        "completions": completions,
        "parallelism": parallelism,
        "template": { "metadata": { "labels": { "app": options.name, "stage": stage } }, "spec": pod },
    });
    if indexed {
        spec["completionMode"] = "Indexed".into();
        spec["backoffLimitPerIndex"] = 2.into();
        spec["maxFailedIndexes"] = completions.into();
    } else {
        spec["backoffLimit"] = 2.into();
    }
    json!({
        "apiVersion": "batch/v1",
        "kind": "Job",
        "metadata": { "name": name, "labels": { "app": options.name, "stage": stage } },
        "spec": spec,
    })
}

/// `value` as block-style YAML (strings double-quoted, as in JSON, which YAML reads).
pub fn to_yaml(value: &Value) -> String {
    let mut s = String::new();
    block(&mut s, value, 0);
    s
}

fn scalar(value: &Value) -> String {
    match value {
        Value::Object(m) if m.is_empty() => "{}".into(),
        Value::Array(a) if a.is_empty() => "[]".into(),
        other => other.to_string(),
    }
}

fn nested(value: &Value) -> bool {
    matches!(value, Value::Object(m) if !m.is_empty())
        || matches!(value, Value::Array(a) if !a.is_empty())
}

fn block(s: &mut String, value: &Value, indent: usize) {
    let pad = " ".repeat(indent);
    match value {
        Value::Object(m) if !m.is_empty() => {
            for (k, v) in m {
                if nested(v) {
                    let _ = writeln!(s, "{pad}{k}:");
                    block(s, v, indent + 2);
                } else {
                    let _ = writeln!(s, "{pad}{k}: {}", scalar(v));
                }
            }
        }
        Value::Array(a) if !a.is_empty() => {
            for v in a {
                if nested(v) {
                    // The item's first line goes after the dash, the rest below it.
                    let mut item = String::new();
                    block(&mut item, v, indent + 2);
                    let _ = write!(s, "{pad}- {}", &item[indent + 2..]);
                } else {
                    let _ = writeln!(s, "{pad}- {}", scalar(v));
                }
            }
        }
        other => {
            let _ = writeln!(s, "{pad}{}", scalar(other));
        }
    }
}

/// `apply.sh`: the claim, the plan's Job, then each stage's Indexed Job once the one
/// before has ended.
fn apply_script(files: &[(String, Value)]) -> String {
    let mut s = String::from(
        "#!/bin/sh\n# Applies the manifests of a dpl reproduction in order: a stage starts once the\n# Job before it has ended (Complete, or Failed in some indices: the report names them).\nset -eu\ncd \"$(dirname \"$0\")\"\nwait_job() {\n  while :; do\n    state=$(kubectl get job \"$1\" -o jsonpath='{.status.conditions[?(@.status==\"True\")].type}')\n    case \"$state\" in *Complete*|*Failed*) echo \"$1: $state\"; return ;; esac\n    sleep 10\n  done\n}\n",
    );
    for (file, manifest) in files {
        let _ = writeln!(s, "kubectl apply -f {file}");
        if manifest["kind"] == "Job" {
            let name = manifest["metadata"]["name"].as_str().unwrap_or_default();
            let _ = writeln!(s, "wait_job {name}");
        }
    }
    s
}

/// Writes the manifests and `apply.sh` into `DIR/k8s/`; returns a summary.
pub fn write(plan: &Plan, out: &Path, options: &K8sOptions) -> Result<String, Error> {
    let files = files(plan, options)?;
    let dir = out.join("k8s");
    create_dir(&dir)?;
    for (name, manifest) in &files {
        write_file(&dir.join(name), to_yaml(manifest).as_bytes())?;
    }
    let apply = dir.join("apply.sh");
    write_file(&apply, apply_script(&files).as_bytes())?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let _ = std::fs::set_permissions(&apply, std::fs::Permissions::from_mode(0o755));
    }
    Ok(format!(
        "{} manifests in {} (a claim, the plan's Job and one Indexed Job per stage); apply them in order with {}",
        files.len(),
        dir.display(),
        apply.display()
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::reproduce::Profile;
    use dpl_model::Variant;

    #[test]
    fn yaml_nests_maps_and_lists_and_quotes_strings() {
        let v = json!({ "a": { "b": [1, { "c": "x: y", "d": [] }], "e": {} }, "f": true });
        assert_eq!(
            to_yaml(&v),
            "a:\n  b:\n    - 1\n    - c: \"x: y\"\n      d: []\n  e: {}\nf: true\n"
        );
    }

    #[test]
    fn the_apply_script_waits_for_each_stage_before_the_next() {
        let plan = Plan::new(Profile::Smoke, &["drawer".into()], &[Variant::Single], 1);
        let files = files(&plan, &K8sOptions::default()).unwrap();
        let script = apply_script(&files);
        let order: Vec<&str> = script
            .lines()
            .filter(|l| l.starts_with("kubectl apply") || l.starts_with("wait_job "))
            .collect();
        assert_eq!(
            order,
            [
                "kubectl apply -f 00-pvc.yaml",
                "kubectl apply -f 01-plan.yaml",
                "wait_job dpl-plan",
                "kubectl apply -f 02-demos.yaml",
                "wait_job dpl-demos",
                "kubectl apply -f 03-train.yaml",
                "wait_job dpl-train",
                "kubectl apply -f 04-select.yaml",
                "wait_job dpl-select",
                "kubectl apply -f 05-eval.yaml",
                "wait_job dpl-eval",
                "kubectl apply -f 06-report.yaml",
                "wait_job dpl-report",
            ]
        );
    }
}
