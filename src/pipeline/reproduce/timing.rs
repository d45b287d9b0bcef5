//! Where a reproduction's time went, from its jobs' records (`DIR/jobs/`): per stage the
//! jobs' total and longest time, the span from the first job's start to the last one's
//! end, and the plan's critical path — the wall time of a cluster with a node for every
//! job, which no launcher can beat. A job's time is its work over all its sittings
//! ([`JobRecord::work`]: a resumed training counts its earlier epochs); the span is the
//! records' own clock times.

use super::jobs::JobRecord;
use super::plan::{Plan, Stage};
use serde::Serialize;
use std::collections::HashMap;

/// One stage's recorded jobs.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct StageTiming {
    /// The stage.
    pub stage: Stage,
    /// Its jobs in the plan.
    pub jobs: usize,
    /// How many of them have a record.
    pub recorded: usize,
    /// Their total time (s).
    pub seconds: f64,
    /// The longest one (s).
    pub longest: f64,
}

/// The timing of a plan's jobs.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Timing {
    /// Per stage, in order.
    pub stages: Vec<StageTiming>,
    /// First start to last end of the recorded jobs (s).
    pub span: f64,
    /// The sum of the recorded jobs' work (s, earlier sittings included): one
    /// core-slot's worth of work.
    pub total: f64,
    /// The longest chain of dependent jobs (s), jobs without a record counted as 0.
    pub critical_path: f64,
    /// That chain's job ids, first to last.
    pub critical_jobs: Vec<String>,
}

/// The timing of `plan` from `records` (job id → record).
pub fn summarise(plan: &Plan, records: &[(String, JobRecord)]) -> Timing {
    let by_id: HashMap<&str, &JobRecord> = records.iter().map(|(id, r)| (id.as_str(), r)).collect();
    let seconds = |id: &str| by_id.get(id).map_or(0.0, |r| r.work());
    // Jobs come stage by stage, so every dependency is settled before its dependents.
    let mut finish: HashMap<&str, (f64, Option<&str>)> = HashMap::new();
    for job in &plan.jobs {
        let before = job
            .after
            .iter()
            .filter_map(|a| finish.get(a.as_str()).map(|&(t, _)| (t, a.as_str())))
            .fold(None, |best: Option<(f64, &str)>, (t, a)| match best {
                Some((b, _)) if b >= t => best,
                _ => Some((t, a)),
            });
        let start = before.map_or(0.0, |(t, _)| t);
        finish.insert(&job.id, (start + seconds(&job.id), before.map(|(_, a)| a)));
    }
    let end = plan
        .jobs
        .iter()
        .map(|j| (finish[j.id.as_str()].0, j.id.as_str()))
        .fold((0.0, ""), |best, x| if x.0 >= best.0 { x } else { best });
    let mut chain = Vec::new();
    let mut at = (!end.1.is_empty()).then_some(end.1);
    while let Some(id) = at {
        chain.push(id.to_string());
        at = finish[id].1;
    }
    chain.reverse();
    let first = records
        .iter()
        .map(|(_, r)| r.started)
        .fold(f64::INFINITY, f64::min);
    let last = records
        .iter()
        .map(|(_, r)| r.started + r.seconds)
        .fold(f64::NEG_INFINITY, f64::max);
    Timing {
        stages: plan
            .stages
            .iter()
            .map(|s| stage_timing(plan, s.stage, s.jobs, &by_id))
            .collect(),
        span: if records.is_empty() {
            0.0
        } else {
            last - first
        },
        total: records.iter().fold(0.0, |a, (_, r)| a + r.work()),
        critical_path: end.0,
        critical_jobs: chain,
    }
}

fn stage_timing(
    plan: &Plan,
    stage: Stage,
    jobs: usize,
    by_id: &HashMap<&str, &JobRecord>,
) -> StageTiming {
    let times: Vec<f64> = plan
        .jobs
        .iter()
        .filter(|j| j.stage == stage)
        .filter_map(|j| by_id.get(j.id.as_str()).map(|r| r.work()))
        .collect();
    StageTiming {
        stage,
        jobs,
        recorded: times.len(),
        seconds: times.iter().fold(0.0, |a, b| a + b),
        longest: times.iter().copied().fold(0.0, f64::max),
    }
}

impl Timing {
    /// The wall-time sentence of a report written by the report job.
    pub fn sentence(&self) -> String {
        format!(
            "The jobs ran {:.0} s from the first one's start to the last one's end ({:.0} s of work in all; critical path {:.0} s).",
            self.span, self.total, self.critical_path
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::reproduce::Profile;
    use dpl_model::Variant;

    fn record(id: &str, started: f64, seconds: f64) -> (String, JobRecord) {
        let r = JobRecord {
            id: id.into(),
            name: id.into(),
            host: "h".into(),
            started,
            seconds,
            earlier_seconds: 0.0,
            machine: None,
        };
        (id.into(), r)
    }

    #[test]
    fn the_critical_path_is_the_longest_chain_of_dependent_jobs() {
        // Two tasks × one model × one seed: demos/0 → train/0 → select/0 → eval/0, the same
        // for run 1, then the report.
        let tasks = ["picking".to_string(), "door".to_string()];
        let plan = Plan::new(Profile::Quick, &tasks, &[Variant::Single], 1);
        let records = [
            record("demos/0", 0.0, 10.0),
            record("demos/1", 0.0, 30.0),
            record("train/0", 10.0, 100.0),
            record("train/1", 30.0, 50.0),
            record("select/0", 110.0, 5.0),
            record("select/1", 80.0, 5.0),
            record("eval/0", 115.0, 7.0),
            record("eval/1", 85.0, 70.0),
        ];
        let t = summarise(&plan, &records);
        // Chain 0: 10 + 100 + 5 + 7 = 122; chain 1: 30 + 50 + 5 + 70 = 155.
        assert_eq!(t.critical_path, 155.0);
        assert_eq!(
            t.critical_jobs,
            ["demos/1", "train/1", "select/1", "eval/1", "report/0"]
        );
        assert_eq!(t.total, 277.0);
        assert_eq!(t.span, 155.0);
        let train = &t.stages[1];
        assert_eq!(
            (train.stage, train.recorded, train.seconds, train.longest),
            (Stage::Train, 2, 150.0, 100.0)
        );
        // Without records nothing is known, and nothing is made up.
        let none = summarise(&plan, &[]);
        assert_eq!((none.span, none.total, none.critical_path), (0.0, 0.0, 0.0));
        // Training 0 resumed after a stop, 60 s of its epochs in an earlier sitting and
        // 40 s in this one: the same 100 s as in one sitting, so nothing moves.
        let mut resumed = records.clone();
        resumed[2].1.seconds = 40.0;
        resumed[2].1.earlier_seconds = 60.0;
        let r = summarise(&plan, &resumed);
        assert_eq!((r.total, r.critical_path), (277.0, 155.0));
        assert_eq!(r.stages[1].seconds, 150.0);
        // With 120 s before the stop it is 160 s: chain 0 becomes 10 + 160 + 5 + 7 = 182 s,
        // the critical one, and the work 60 s more.
        resumed[2].1.earlier_seconds = 120.0;
        let r = summarise(&plan, &resumed);
        assert_eq!((r.total, r.critical_path), (337.0, 182.0));
        assert_eq!(r.critical_jobs[1], "train/0");
        assert_eq!((r.stages[1].seconds, r.stages[1].longest), (210.0, 160.0));
    }
}
