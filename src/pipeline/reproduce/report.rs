//! `report.md` of `dpl reproduce`: Tables II–IV laid out as in the paper, ours beside the
//! paper's, the demonstrator references, every run's checkpoint selection, and the
//! figures shown inline (Markdown images, so the report reads on a code host).

use super::profile::{Condition, Profile, ProfileSettings};
use super::protocol::Family;
use super::timing::Timing;
use crate::closed_loop::metrics::{fisher_exact, holm, mean_std, wilson_interval};
use crate::machine::Machine;
use crate::run::selection::Selection;
use dpl_model::Variant;
use serde::Serialize;
use std::fmt::Write as _;

/// The paper's Tables II, III, IV: (model, [picking, drawer, door]) — success %, jerk
/// mean ± std, attention rate mean ± std.
const PAPER_SUCCESS: [[f64; 3]; 3] = [[83.3, 13.8, 86.7], [55.5, 61.1, 86.1], [88.8, 83.3, 100.0]];
const PAPER_JERK: [[(f64, f64); 3]; 3] = [
    [(70.3, 6.4), (242.0, 23.2), (79.7, 2.1)],
    [(66.9, 5.3), (194.3, 4.3), (78.9, 3.2)],
    [(65.1, 5.3), (161.9, 4.8), (71.7, 3.2)],
];
const PAPER_ATTENTION: [[(f64, f64); 3]; 3] = [
    [(0.60, 0.01), (1.79, 0.13), (0.95, 0.05)],
    [(0.60, 0.01), (1.15, 0.81), (0.80, 0.05)],
    [(0.40, 0.05), (0.71, 0.05), (0.80, 0.05)],
];

/// The paper's success of model (iii) inserting part B's dowels on the real robots
/// (110 of 120, Sec. V), beside the simulated insertion task.
const PAPER_INSERTION_SUCCESS: f64 = 91.7;

fn paper_index(task: &str) -> Option<usize> {
    ["picking", "drawer", "door"]
        .iter()
        .position(|t| *t == task)
}

fn model_index(v: Variant) -> usize {
    match v {
        Variant::Single => 0,
        Variant::Separate => 1,
        Variant::SensoryUnion => 2,
    }
}

/// One cell of the result tables: a task × model over seeds.
#[derive(Debug, Clone, Serialize)]
pub struct Cell {
    /// Task.
    pub task: String,
    /// Its data: the task's name, with `-d<demos>` / `-px<side>` at a sweep point other
    /// than the profile's.
    pub dataset: String,
    /// Demonstrations trained on (of which the validation positions are held out).
    pub demos: usize,
    /// Image side (px).
    pub image_size: u32,
    /// Model.
    pub model: String,
    /// Its other modality m (as its checkpoints recorded it).
    pub modality: String,
    /// Success rate per seed (%).
    pub success: Vec<f64>,
    /// Successful trials per seed.
    pub successes: Vec<usize>,
    /// Trials per seed.
    pub trials: Vec<usize>,
    /// Mean jerk sum per seed (the paper's Table III).
    pub jerk: Vec<f64>,
    /// Mean RMS jerk per seed over the placements' jerk windows (m/s³).
    pub rms_jerk: Vec<f64>,
    /// Mean attention rate per seed.
    pub attention: Vec<f64>,
    /// Demonstrator jerk (reference) at each seed's evaluation placements.
    pub demo_jerk: Vec<f64>,
    /// Success rate (%) of the demonstrations' commands replayed at the model rate, per
    /// seed.
    pub replay_success: Vec<f64>,
    /// Jerk of the demonstrations' commands replayed at the model rate, per seed.
    pub replay_jerk: Vec<f64>,
    /// The demonstrations' RMS jerk over their duration, per seed.
    pub demo_rms_jerk: Vec<f64>,
    /// The replayed commands' RMS jerk over the same windows, per seed.
    pub replay_rms_jerk: Vec<f64>,
    /// Epochs trained.
    pub epochs: usize,
    /// The epoch of the checkpoint evaluated, per seed (that of `model.ckpt` without a
    /// selection).
    pub evaluated_epoch: Vec<usize>,
    /// Each seed's checkpoint selection (empty without one).
    pub selections: Vec<Selection>,
}

/// Mean (± std over seeds when there are several) at `digits` decimals.
fn pm(values: &[f64], digits: usize) -> String {
    let (m, s) = mean_std(values);
    if values.len() > 1 {
        format!("{m:.digits$} ± {s:.digits$}")
    } else {
        format!("{m:.digits$}")
    }
}

/// A reference row: its label, and its per-seed values in a task's cell (the row shows
/// their mean: every seed's placements count, not the last seed's).
type ReferenceRow = (&'static str, fn(&Cell) -> &[f64]);

/// Which of the paper's tables.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Table {
    Success,
    Jerk,
    RmsJerk,
    Attention,
}

impl Table {
    const ALL: [Table; 4] = [
        Table::Success,
        Table::Jerk,
        Table::RmsJerk,
        Table::Attention,
    ];

    fn title(self) -> &'static str {
        match self {
            Self::Success => "Table II — task success rate [%]",
            Self::Jerk => "Table III — sum of squared jerk [m²/s⁶]",
            Self::RmsJerk => {
                "Table III, length-independent — RMS jerk over the scripted demonstration's duration at each placement [m/s³]"
            }
            Self::Attention => "Table IV — attention time-varying rate [1/s]",
        }
    }

    /// Our cell: Table II with the 95 % Wilson interval of the pooled trials (one seed's
    /// 36 trials cannot tell 20 % from 35 %) and, over several seeds, each seed's count
    /// (the spread is the training's, and the mean alone hides it).
    fn ours(self, c: &Cell) -> String {
        match self {
            Self::Success => {
                let (lo, hi) = wilson_interval(c.successes.iter().sum(), c.trials.iter().sum());
                let per_seed = if c.successes.len() > 1 {
                    let counts: Vec<String> = c.successes.iter().map(ToString::to_string).collect();
                    let same = c.trials.windows(2).all(|w| w[0] == w[1]);
                    let of = if same {
                        format!(" of {}", c.trials[0])
                    } else {
                        String::new()
                    };
                    format!(" ({}{of} per seed)", counts.join(" / "))
                } else {
                    String::new()
                };
                let (lo, hi) = (100.0 * lo, 100.0 * hi);
                format!("{} [{lo:.0}–{hi:.0}]{per_seed}", pm(&c.success, 1))
            }
            Self::Jerk => pm(&c.jerk, 1),
            Self::RmsJerk => pm(&c.rms_jerk, 2),
            Self::Attention => pm(&c.attention, 3),
        }
    }

    fn paper(self, task: &str, model: Variant) -> String {
        if task == "insertion" {
            // The paper's chair assembly (Sec. V): the proposed model (iii) only, the
            // insertion of part B on the real robots, no jerk or attention figure.
            return match (self, model) {
                (Self::Success, Variant::SensoryUnion) => {
                    format!("{PAPER_INSERTION_SUCCESS:.1} (part B, real robots)")
                }
                _ => "–".into(),
            };
        }
        let Some(t) = paper_index(task) else {
            return "–".into();
        };
        let m = model_index(model);
        match self {
            Self::Success => format!("{:.1}", PAPER_SUCCESS[m][t]),
            Self::Jerk => format!("{} ± {}", PAPER_JERK[m][t].0, PAPER_JERK[m][t].1),
            Self::RmsJerk => "–".into(),
            Self::Attention => {
                format!(
                    "{:.2} ± {:.2}",
                    PAPER_ATTENTION[m][t].0, PAPER_ATTENTION[m][t].1
                )
            }
        }
    }

    /// The reference rows under the models.
    fn references(self) -> Vec<ReferenceRow> {
        match self {
            Self::Success => vec![("scripted commands replayed at 10 Hz", |c| &c.replay_success)],
            Self::Jerk => vec![
                ("scripted demonstrations (50 Hz)", |c| &c.demo_jerk),
                ("scripted commands replayed at 10 Hz", |c| &c.replay_jerk),
            ],
            Self::RmsJerk => vec![
                ("scripted demonstrations (50 Hz)", |c| &c.demo_rms_jerk),
                ("scripted commands replayed at 10 Hz", |c| {
                    &c.replay_rms_jerk
                }),
            ],
            Self::Attention => vec![],
        }
    }
}

/// Everything the report is written from.
pub(super) struct ReportInput<'a> {
    pub profile: Profile,
    /// The models, in the tables' row order.
    pub models: &'a [Variant],
    /// Training seeds per cell.
    pub seeds: usize,
    pub settings: &'a ProfileSettings,
    pub tasks: &'a [String],
    /// The cells of Tables II–IV (the main sweep point's).
    pub cells: &'a [Cell],
    /// Every cell, of every sweep point.
    pub sweep: &'a [Cell],
    /// The wall-time sentence.
    pub wall: &'a str,
    /// What the results were measured on: each machine of the jobs' records with its
    /// number of jobs ([`crate::machine::tally`]).
    pub machines: &'a [(Machine, usize)],
    /// Where the jobs' time went.
    pub jobs: &'a Timing,
}

/// The whole `report.md`.
pub(super) fn render_report(input: &ReportInput<'_>) -> String {
    let mut r = String::new();
    preamble(&mut r, input);
    for table in Table::ALL {
        write_table(&mut r, input, table);
    }
    comparisons(&mut r, input);
    sweep_tables(&mut r, input);
    selections(&mut r, input.sweep);
    jobs(&mut r, input.jobs);
    figures(&mut r, input);
    r
}

/// Where the jobs' time went (their records in `jobs/`), and the critical path: the wall
/// time with a node for every job.
fn jobs(r: &mut String, t: &Timing) {
    let _ = writeln!(
        r,
        "## Jobs
"
    );
    let _ = writeln!(
        r,
        "From the jobs' records (`jobs/`, written by whichever launcher ran them; a job that found its work done writes none; a training resumed after a stop counts its earlier sittings' epochs, from its `loss.csv`). Critical path: the longest chain of dependent jobs, {:.0} s ({}) — what a cluster with a node for every job would take; the work in all: {:.0} s.\n",
        t.critical_path,
        t.critical_jobs.join(" → "),
        t.total
    );
    let _ = writeln!(r, "| stage | jobs | recorded | total [s] | longest [s] |");
    let _ = writeln!(r, "|---|---|---|---|---|");
    for s in &t.stages {
        let _ = writeln!(
            r,
            "| {} | {} | {} | {:.0} | {:.0} |",
            s.stage.name(),
            s.jobs,
            s.recorded,
            s.seconds,
            s.longest
        );
    }
    let _ = writeln!(r);
}

/// A study's warning in the preamble: trials at development placements, or
/// settings other than the profile's (each named with the profile's value).
fn study_banner(r: &mut String, input: &ReportInput<'_>) {
    let (s, own) = (input.settings, input.profile.settings());
    let (now, then) = (serde_json::to_value(s), serde_json::to_value(own));
    let changed: Vec<String> = match (now, then) {
        (Ok(serde_json::Value::Object(now)), Ok(then)) => now
            .iter()
            .filter(|(k, v)| k.as_str() != "placements" && then.get(k.as_str()) != Some(v))
            .map(|(k, v)| format!("{k} = {v} (the profile: {})", then[k.as_str()]))
            .collect(),
        _ => Vec::new(),
    };
    if s.placements == Family::Test && changed.is_empty() {
        return;
    }
    let _ = writeln!(
        r,
        "**A study, not a result.** {}{}\n",
        if s.placements == Family::Test {
            String::new()
        } else {
            "The trials ran at development placements, which are for choosing settings: do not report these numbers as the profile's. ".to_string()
        },
        if changed.is_empty() {
            String::new()
        } else {
            format!(
                "Settings changed from the {} profile's: {}.",
                input.profile.name(),
                changed.join("; ")
            )
        }
    );
}

/// "every epoch" or "every N epochs and after the last".
fn validation_cadence(every: usize) -> String {
    if every <= 1 {
        every_epochs(every)
    } else {
        format!("{} and after the last", every_epochs(every))
    }
}

/// "every epoch" or "every N epochs".
fn every_epochs(n: usize) -> String {
    if n <= 1 {
        "every epoch".into()
    } else {
        format!("every {n} epochs")
    }
}

/// The settings of the point whose runs fill Tables II–IV (the profile's own, or a sweep's
/// first point at equal compute when the sweep leaves the profile's out).
fn tables_point(input: &ReportInput<'_>) -> ProfileSettings {
    input.cells.first().map_or(*input.settings, |c| {
        input.settings.at(Condition {
            demos: c.demos,
            image_size: c.image_size,
        })
    })
}

fn preamble(r: &mut String, input: &ReportInput<'_>) {
    let s = &tables_point(input);
    let _ = writeln!(r, "# dpl reproduce — {:?} profile\n", input.profile);
    if s.condition() != input.settings.condition() {
        let _ = writeln!(
            r,
            "Tables II–IV and Fisher's tests below show this sweep's point of {} demonstrations at {} px, trained at equal compute; the profile's own point ({} demonstrations at {} px, {} epochs) is not in the sweep.\n",
            s.demos,
            s.image_size,
            input.settings.demos,
            input.settings.image_size,
            input.settings.epochs
        );
    }
    let _ = writeln!(
        r,
        "{} demonstrations per task at {}×{} px; {} epochs (batch {}, lr {}, {} schedule, soft-argmax temperature {}, joint-input noise σ {} of the range, the validation loss {}); {} closed-loop trials per task × model × seed; {} seed(s). {}\n",
        s.demos,
        s.image_size,
        s.image_size,
        s.epochs,
        s.batch_size,
        s.learning_rate,
        s.lr_schedule.name(),
        s.temperature,
        s.joint_noise,
        validation_cadence(s.validate_every),
        s.trials,
        input.seeds,
        input.wall
    );
    let modalities: Vec<String> = input
        .tasks
        .iter()
        .map(|t| {
            let m = input.cells.iter().find(|c| &c.task == t);
            format!("{t} {}", m.map_or("?", |c| c.modality.as_str()))
        })
        .collect();
    let _ = writeln!(
        r,
        "The model's other modality m (its fourth input beside the image, the commands and the joints): {} (torques: the 7 joint torques and the grip force; wrench: the wrist force/torque sensor's 6 values).\n",
        modalities.join(", ")
    );
    let _ = writeln!(
        r,
        "Ours: mean over seeds (± std over seeds when there are several); in Table II, in brackets, the 95 % Wilson interval of the success rate over all of the cell's trials, and with several seeds each seed's successes. Paper: Tables II–IV of the paper (sim, 36 trials). Jerk: Σ‖third difference of the TCP position at 50 Hz / Δt³‖² over an episode [m²/s⁶], mean over trials; attention rate: mean ‖Δpoint‖/Δt of the encoder's points at 10 Hz in [0, 1] image coordinates [1/s].\n"
    );
    study_banner(r, input);
    let _ = writeln!(
        r,
        "Protocol {}: {}; checkpoints are chosen at *selection* placements (seeds {} + training seed); settings are chosen at *development* placements (every other seed). See docs/evaluation.md.\n",
        s.protocol,
        if s.placements == Family::Test {
            format!(
                "every number here comes from *test* placements (seeds {} + training seed), which nothing else draws from",
                Family::Test.seed(0)
            )
        } else {
            format!(
                "every trial here ran at *development* placements (seeds {} + training seed)",
                s.placements.seed(0)
            )
        },
        Family::Selection.seed(0)
    );
    if s.placements == Family::Test {
        let _ = writeln!(
            r,
            "A policy of your own on the same trials, for a paired comparison with a cell here: `dpl_testbed.evaluate(policy, task, training_seed=k, blend_in={})` from Python, or `dpl eval --run RUN --task TASK --seed {} + k --blend-in {}` for a `dpl` run (docs/python.md, *Scoring a policy*).\n",
            s.blend_in,
            Family::Test.seed(0),
            s.blend_in
        );
    }
    if s.blend_in > 0 {
        let _ = writeln!(
            r,
            "Every trial (the models', the selection's and the 10 Hz replay's) blends its first {} commands in from the measured pose: command k moves (k + 1) / {} of the way from the measured joints to the target, so a first prediction far from the start pose is not sent as one step (chosen at development placements; docs/evaluation.md).\n",
            s.blend_in,
            s.blend_in + 1
        );
    }
    if s.select_every > 0 {
        let _ = writeln!(
            r,
            "The checkpoint evaluated is chosen by closed-loop trials: of the snapshots kept {} from epoch {} on (and the lowest-validation-loss `model.ckpt` where no snapshot has its epoch), the one with the most successes in {} selection trials, ties going to the farther task progress, then to the later epoch (see Checkpoint selection below).\n",
            every_epochs(s.select_every),
            s.select_from,
            s.select_trials
        );
    }
    let _ = writeln!(
        r,
        "{}. Results are bit-identical for the same seeds on the same CPU family and renderer only (AVX2 and AVX-512 matrix kernels round differently; Vulkan lavapipe and GL llvmpipe frames differ within the golden tolerance, and every training sees them).\n",
        measured_on(input.machines)
    );
}

/// `Measured on: …` for one machine, or each machine with its jobs for several.
fn measured_on(machines: &[(Machine, usize)]) -> String {
    match machines {
        [(m, _)] => format!("Measured on: {}", m.describe()),
        _ => {
            let each: Vec<String> = machines
                .iter()
                .map(|(m, jobs)| format!("{} ({jobs} jobs)", m.describe()))
                .collect();
            format!(
                "Measured on {} machines (the jobs' records): {}",
                machines.len(),
                each.join("; ")
            )
        }
    }
}

/// A sweep axis: its title, unit and value in a cell.
type Axis = (&'static str, &'static str, fn(&Cell) -> usize);

const AXES: [Axis; 2] = [
    ("the number of demonstrations", "demos", |c| c.demos),
    ("the image side", "px", |c| c.image_size as usize),
];

/// With a sweep, per axis that has several values: each task's success against it, at the
/// main point's value of the other axis (every point in results.json).
fn sweep_tables(r: &mut String, input: &ReportInput<'_>) {
    let Some(main) = input.cells.first() else {
        return;
    };
    for (i, (title, unit, value)) in AXES.iter().enumerate() {
        let other = AXES[1 - i].2;
        let at = |c: &&Cell| other(c) == other(main);
        let mut values: Vec<usize> = input.sweep.iter().filter(at).map(value).collect();
        values.sort_unstable();
        values.dedup();
        if values.len() < 2 {
            continue;
        }
        let _ = writeln!(
            r,
            "## Success against {title}\n\nA sweep at equal compute: every point's runs train on as many sequences as the profile's (the epochs scale with the training demonstrations: `E ep`), with {} {} throughout. Success rate [%] at the evaluation's placements, as in Table II.\n",
            other(main),
            AXES[1 - i].1
        );
        for task in input.tasks {
            let head: Vec<String> = values.iter().map(|v| format!("{v} {unit}")).collect();
            let _ = writeln!(r, "| {task} | {} |", head.join(" | "));
            let _ = writeln!(r, "|---|{}", "---|".repeat(values.len()));
            for &m in input.models {
                let row: Vec<String> = values
                    .iter()
                    .map(|&v| {
                        input
                            .sweep
                            .iter()
                            .filter(at)
                            .find(|c| c.task == *task && c.model == m.name() && value(c) == v)
                            .map_or("–".into(), |c| {
                                format!("{} ({} ep)", Table::Success.ours(c), c.epochs)
                            })
                    })
                    .collect();
                let _ = writeln!(r, "| {} | {} |", model_label(m), row.join(" | "));
            }
            let _ = writeln!(r);
        }
    }
}

/// One task's row of the comparison: (iii)'s pooled successes and trials, and per other
/// model its pooled successes and trials and Fisher's p (`None`: not evaluated).
type ComparisonRow<'a> = (&'a str, (usize, usize), Vec<Option<((usize, usize), f64)>>);

/// Per task, Fisher's exact test (two-sided, on the pooled successes of all seeds) of
/// (iii) against each other model, with Holm's adjustment over all of the table's tests,
/// and the tasks where (iii) succeeds more often than every other model at an adjusted
/// p below 0.05.
fn comparisons(r: &mut String, input: &ReportInput<'_>) {
    let pooled = |task: &str, m: Variant| {
        input
            .cells
            .iter()
            .find(|c| c.task == task && c.model == m.name())
            .map(|c| {
                (
                    c.successes.iter().sum::<usize>(),
                    c.trials.iter().sum::<usize>(),
                )
            })
    };
    let others: Vec<Variant> = input
        .models
        .iter()
        .copied()
        .filter(|&m| m != Variant::SensoryUnion)
        .collect();
    if !input.models.contains(&Variant::SensoryUnion) || others.is_empty() {
        return;
    }
    let rows: Vec<ComparisonRow<'_>> = input
        .tasks
        .iter()
        .filter_map(|t| {
            let (a, n) = pooled(t, Variant::SensoryUnion)?;
            let tests = others
                .iter()
                .map(|&m| pooled(t, m).map(|(b, k)| ((b, k), fisher_exact(a, n, b, k))))
                .collect();
            Some((t.as_str(), (a, n), tests))
        })
        .collect();
    let p: Vec<f64> = rows
        .iter()
        .flat_map(|(_, _, tests)| tests.iter().flatten().map(|&(_, p)| p))
        .collect();
    let _ = writeln!(
        r,
        "## Does (iii) differ from the others?\n\nFisher's exact test, two-sided, on each cell's successes pooled over its seeds: the probability of a difference at least this large if the two models succeeded equally often. Beside each p, Holm's adjustment over the table's {} tests together: where it is below 0.05, the chance that any of the differences so named is a false one is at most 5 %.\n",
        p.len()
    );
    let mut header = String::from("| Task | (iii) |");
    let mut line = String::from("|---|---|");
    for m in &others {
        let m = m.name();
        let _ = write!(header, " ({m}) | p, (iii) vs ({m}) | Holm |");
        line.push_str("---|---|---|");
    }
    let _ = writeln!(r, "{header}\n{line}");
    let mut adjusted = holm(&p).into_iter();
    let mut ahead = Vec::new();
    for (t, (a, n), tests) in &rows {
        let mut row = format!("| {t} | {a}/{n} |");
        let mut above_all = true;
        for test in tests {
            match test {
                Some(((b, k), p)) => {
                    let h = adjusted.next().unwrap_or(1.0);
                    let _ = write!(row, " {b}/{k} | {p:.2e} | {h:.2e} |");
                    above_all &= h < 0.05 && a * k > b * n;
                }
                None => {
                    row.push_str(" – | – | – |");
                    above_all = false;
                }
            }
        }
        let _ = writeln!(r, "{row}");
        if above_all {
            ahead.push(*t);
        }
    }
    let named = if ahead.is_empty() {
        "none".to_string()
    } else {
        ahead.join(", ")
    };
    let _ = writeln!(
        r,
        "\n(iii) succeeds more often than every other model here, Holm-adjusted p < 0.05, on {} of {} task(s): {named}.\n",
        ahead.len(),
        rows.len()
    );
}

fn model_label(m: Variant) -> String {
    if m == Variant::SensoryUnion {
        "(iii): ours".to_string()
    } else {
        format!("({})", m.name())
    }
}

fn write_table(r: &mut String, input: &ReportInput<'_>, table: Table) {
    let tasks = input.tasks;
    let _ = writeln!(r, "## {}\n", table.title());
    let mut header = String::from("| Model |");
    let mut line = String::from("|---|");
    for t in tasks {
        let _ = write!(header, " {t} (ours) | {t} (paper) |");
        line.push_str("---|---|");
    }
    let _ = writeln!(r, "{header}\n{line}");
    for &m in input.models {
        let mut row = format!("| {} |", model_label(m));
        for t in tasks {
            let ours = input
                .cells
                .iter()
                .find(|c| &c.task == t && c.model == m.name())
                .map_or("–".to_string(), |c| table.ours(c));
            let _ = write!(row, " {ours} | {} |", table.paper(t, m));
        }
        let _ = writeln!(r, "{row}");
    }
    for (label, value) in table.references() {
        let mut row = format!("| {label} |");
        for t in tasks {
            let d = input
                .cells
                .iter()
                .find(|c| &c.task == t)
                .map_or(f64::NAN, |c| mean_std(value(c)).0);
            let _ = write!(row, " {d:.1} | – |");
        }
        let _ = writeln!(r, "{row}");
    }
    let _ = writeln!(r);
}

fn selections(r: &mut String, cells: &[Cell]) {
    if cells.iter().all(|c| c.selections.is_empty()) {
        return;
    }
    let _ = writeln!(
        r,
        "## Checkpoint selection\n\nPer run, each candidate's epoch: successes of the selection trials (mean task progress at the end, in the task's unit); the evaluated one in bold.\n\n| Task | Model | Seed | Candidates | Evaluated epoch |\n|---|---|---|---|---|"
    );
    for c in cells {
        for (seed, sel) in c.selections.iter().enumerate() {
            let candidates: Vec<String> = sel
                .candidates
                .iter()
                .enumerate()
                .map(|(i, k)| {
                    let text = format!(
                        "{}: {}/{} ({:.3})",
                        k.epoch, k.successes, sel.options.trials, k.progress
                    );
                    if i == sel.chosen {
                        format!("**{text}**")
                    } else {
                        text
                    }
                })
                .collect();
            let _ = writeln!(
                r,
                "| {} | ({}) | {seed} | {} | {} |",
                c.dataset,
                c.model,
                candidates.join(" · "),
                sel.best().epoch
            );
        }
    }
    let _ = writeln!(r);
}

/// The figures of every task × model's first seed, inline.
fn figures(r: &mut String, input: &ReportInput<'_>) {
    let _ = writeln!(
        r,
        "## Figures\n\nFor each task × model, training seed 0: the loss curves; the hidden states of the first evaluation trial in the plane of their first two principal components, coloured by time (the paper's Fig. 4); open-loop predictions on a validation demonstration (recorded next frames with the encoder's attention points above, predicted frames with the predicted points below); and the first evaluation trial, the task camera with its attention points beside a bird's-eye view. Per-trial results are in `eval/*.csv`.\n"
    );
    for task in input.tasks {
        for &m in input.models {
            let dataset = input
                .cells
                .iter()
                .find(|c| c.task == *task && c.model == m.name())
                .map_or(task.as_str(), |c| c.dataset.as_str());
            let stem = format!("{dataset}_{}_seed0", m.name());
            let name = format!("{task}, model {}", model_label(m));
            let _ = writeln!(r, "### {name}\n");
            let _ = writeln!(r, "![{name}: loss curves](figures/{stem}_loss.png)\n");
            let _ = writeln!(
                r,
                "![{name}: hidden-state PCA](figures/pca_{task}_{}.png)\n",
                m.name()
            );
            let _ = writeln!(
                r,
                "![{name}: open-loop predictions](figures/{stem}_predictions/seq_00_strip.png)\n"
            );
            let _ = writeln!(
                r,
                "![{name}: closed-loop trial](figures/{stem}_trials/trial_00.gif)\n"
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cell(successes: &[usize], trials: usize) -> Cell {
        let rate = |k: usize| 100.0 * k as f64 / trials as f64;
        Cell {
            task: "drawer".into(),
            dataset: "drawer".into(),
            demos: 6,
            image_size: 16,
            model: "iii".into(),
            modality: "torques".into(),
            success: successes.iter().map(|&k| rate(k)).collect(),
            successes: successes.to_vec(),
            trials: vec![trials; successes.len()],
            jerk: vec![1.0; successes.len()],
            rms_jerk: vec![1.0; successes.len()],
            demo_rms_jerk: vec![1.0; successes.len()],
            replay_rms_jerk: vec![1.0; successes.len()],
            attention: vec![0.1; successes.len()],
            demo_jerk: vec![1.0; successes.len()],
            replay_success: vec![100.0; successes.len()],
            replay_jerk: vec![1.0; successes.len()],
            epochs: 2,
            evaluated_epoch: vec![2; successes.len()],
            selections: vec![],
        }
    }

    fn report(seeds: usize, cell: Cell) -> String {
        report_of(&Profile::Smoke.settings(), seeds, cell)
    }

    fn report_of(settings: &ProfileSettings, seeds: usize, cell: Cell) -> String {
        let tasks = ["drawer".to_string()];
        render_cells(
            settings,
            &tasks,
            &[Variant::SensoryUnion],
            seeds,
            std::slice::from_ref(&cell),
        )
    }

    /// The smoke profile's report of `cells` (tasks × models × seeds), without job records.
    fn render_cells(
        settings: &ProfileSettings,
        tasks: &[String],
        models: &[Variant],
        seeds: usize,
        cells: &[Cell],
    ) -> String {
        let plan =
            crate::pipeline::reproduce::plan::Plan::new(Profile::Smoke, tasks, models, seeds);
        render_report(&ReportInput {
            profile: Profile::Smoke,
            models,
            seeds,
            settings,
            tasks,
            cells,
            sweep: cells,
            wall: "",
            machines: &[(Machine::current(), 0)],
            jobs: &crate::pipeline::reproduce::timing::summarise(&plan, &[]),
        })
    }

    #[test]
    fn several_machines_are_each_named_with_their_jobs() {
        let on = |renderer: &str| Machine {
            renderer: renderer.into(),
            ..Machine::current()
        };
        let (vk, gl) = (on("lavapipe (vulkan, Cpu)"), on("llvmpipe (gl, Cpu)"));
        let one = measured_on(&[(vk.clone(), 12)]);
        assert_eq!(one, format!("Measured on: {}", vk.describe()));
        let two = measured_on(&[(vk.clone(), 12), (gl.clone(), 3)]);
        assert!(
            two.starts_with("Measured on 2 machines (the jobs' records): ")
                && two.contains(&format!(
                    "{} (12 jobs); {} (3 jobs)",
                    vk.describe(),
                    gl.describe()
                )),
            "{two}"
        );
    }

    #[test]
    fn table_ii_gives_mean_std_pooled_interval_and_each_seeds_count() {
        // 15, 31 and 1 of 36: mean 43.5 %, population std 34.0 %; 47 of 108 pooled, whose
        // Wilson interval at z = 1.96 is 34.55–52.93 %.
        let three = report(3, cell(&[15, 31, 1], 36));
        let expected = "| (iii): ours | 43.5 ± 34.0 [35–53] (15 / 31 / 1 of 36 per seed) | 83.3 |";
        assert!(three.contains(expected), "{expected}\nnot in\n{three}");
        // 15 of 36: 41.7 %, interval 27.14–57.80 %.
        let one = report(1, cell(&[15], 36));
        assert!(
            one.contains("| (iii): ours | 41.7 [27–58] | 83.3 |"),
            "{one}"
        );
    }

    #[test]
    fn fishers_tests_carry_holms_adjustment_and_name_where_iii_leads() {
        // Six tests; SciPy's two-sided p for 30/36 vs 10/36 is 3.7335e-6, 21 vs 8 of 36
        // 3.5799e-3, 21 vs 1 2.2804e-7, 0 vs 36 4.5196e-21, and equal counts 1. Holm
        // multiplies the k-th smallest by 7 − k: 2.71e-20, 1.14e-6, 1.49e-5, 1.07e-2.
        let tasks: Vec<String> = ["picking", "drawer", "door"].map(String::from).into();
        let counts = [
            ("picking", [10, 30, 30]),
            ("drawer", [8, 1, 21]),
            ("door", [36, 0, 0]),
        ];
        let models = [Variant::Single, Variant::Separate, Variant::SensoryUnion];
        let mut cells = Vec::new();
        for (task, k) in counts {
            for (m, k) in models.iter().zip(k) {
                let mut c = cell(&[k], 36);
                (c.task, c.dataset, c.model) = (task.into(), task.into(), m.name().into());
                cells.push(c);
            }
        }
        let r = render_cells(&Profile::Smoke.settings(), &tasks, &models, 1, &cells);
        for expected in [
            "Holm's adjustment over the table's 6 tests together",
            "| Task | (iii) | (i) | p, (iii) vs (i) | Holm | (ii) | p, (iii) vs (ii) | Holm |",
            "| picking | 30/36 | 10/36 | 3.73e-6 | 1.49e-5 | 30/36 | 1.00e0 | 1.00e0 |",
            "| drawer | 21/36 | 8/36 | 3.58e-3 | 1.07e-2 | 1/36 | 2.28e-7 | 1.14e-6 |",
            "| door | 0/36 | 36/36 | 4.52e-21 | 2.71e-20 | 0/36 | 1.00e0 | 1.00e0 |",
            // Picking ties (ii), and on the door (iii) is the one behind.
            "on 1 of 3 task(s): drawer.",
        ] {
            assert!(r.contains(expected), "{expected}\nnot in\n{r}");
        }
    }

    #[test]
    fn a_sweep_without_the_profiles_point_describes_the_point_its_tables_show() {
        // Regression: a sweep of 96 and 384 demonstrations under quick said "24
        // demonstrations … 50 epochs … snapshots every 5 epochs from epoch 35" above
        // tables of 96 demonstrations trained 11 epochs with snapshots from epoch 8.
        let quick = Profile::Quick.settings();
        let mut d96 = cell(&[13], 36);
        (d96.demos, d96.image_size, d96.epochs) = (96, 32, 11);
        let r = report_of(&quick, 1, d96);
        for expected in [
            "96 demonstrations per task at 32×32 px; 11 epochs",
            "the validation loss every epoch)",
            "this sweep's point of 96 demonstrations at 32 px, trained at equal compute; the profile's own point (24 demonstrations at 32 px, 50 epochs) is not in the sweep",
            "of the snapshots kept every epoch from epoch 8 on",
        ] {
            assert!(r.contains(expected), "{expected}\nnot in\n{r}");
        }
        let mut own = cell(&[13], 36);
        (own.demos, own.image_size, own.epochs) = (24, 32, 50);
        let r = report_of(&quick, 1, own);
        assert!(!r.contains("this sweep's point"), "{r}");
        assert!(
            r.contains("24 demonstrations per task at 32×32 px; 50 epochs")
                && r.contains("kept every 5 epochs from epoch 35 on"),
            "{r}"
        );
    }

    #[test]
    fn a_study_says_so_and_names_what_it_changed() {
        let own = report(1, cell(&[1], 2));
        assert!(!own.contains("A study"), "{own}");
        assert!(
            own.contains("comes from *test* placements (seeds 20000"),
            "{own}"
        );
        let yours = "`dpl_testbed.evaluate(policy, task, training_seed=k, blend_in=5)`";
        assert!(own.contains(yours), "{own}");
        let changed = ProfileSettings {
            epochs: 3,
            ..Profile::Smoke.settings()
        };
        let r = report_of(&changed, 1, cell(&[1], 2));
        assert!(
            r.contains("**A study, not a result.** Settings changed from the smoke profile's: epochs = 3 (the profile: 2)."),
            "{r}"
        );
        assert!(r.contains("comes from *test* placements"), "{r}");
        let development = ProfileSettings {
            placements: Family::Development,
            ..Profile::Smoke.settings()
        };
        let r = report_of(&development, 1, cell(&[1], 2));
        assert!(
            r.contains("The trials ran at development placements"),
            "{r}"
        );
        assert!(!r.contains("Settings changed"), "{r}");
        assert!(
            r.contains("ran at *development* placements (seeds 1000"),
            "{r}"
        );
        assert!(!r.contains("*test* placements"), "{r}");
        assert!(!r.contains("dpl_testbed.evaluate"), "{r}");
    }

    #[test]
    fn the_figures_are_linked_inline() {
        let r = report(1, cell(&[1], 2));
        for link in [
            "](figures/drawer_iii_seed0_loss.png)",
            "](figures/pca_drawer_iii.png)",
            "](figures/drawer_iii_seed0_predictions/seq_00_strip.png)",
            "](figures/drawer_iii_seed0_trials/trial_00.gif)",
        ] {
            assert!(r.contains("![drawer, model (iii): ours"), "{r}");
            assert!(r.contains(link), "{link} not in\n{r}");
        }
    }
}
