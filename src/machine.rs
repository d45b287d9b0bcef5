//! The machine a result was measured on. Floats differ across CPU families (the matrix
//! kernels pick AVX2 or AVX-512 code at run time), so the same seed gives the same bytes on
//! the same family only; every results file records what it ran on. The frames differ
//! between renderers too (Vulkan lavapipe and GL llvmpipe agree within the golden tolerance,
//! not byte for byte), and every training sees them, so the renderer is recorded beside the
//! CPU.

use serde::{Deserialize, Serialize};

/// The instruction-set extensions that change which kernels run.
const FEATURES: [&str; 10] = [
    "sse4_2",
    "avx",
    "avx2",
    "fma",
    "avx512f",
    "avx512bw",
    "avx512vl",
    "avx512_vnni",
    "avx512_bf16",
    "avx512_fp16",
];

/// CPU, SIMD features, threads, compute device and renderer of this process.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Machine {
    /// The CPU's model name (`/proc/cpuinfo`), or `unknown`.
    pub cpu: String,
    /// Which of the kernel-relevant SIMD extensions the CPU has.
    pub simd: Vec<String>,
    /// Logical cores available to this process.
    pub threads: usize,
    /// burn's default device (`BURN_DEVICE` selects another).
    pub device: String,
    /// The adapter frames are rendered on (`name (backend, device type)`; `WGPU_BACKEND`
    /// selects another), `none` without one; empty in results written before it was
    /// recorded.
    #[serde(default)]
    pub renderer: String,
}

impl Machine {
    /// This machine.
    pub fn current() -> Self {
        let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
        let (cpu, simd) = parse_cpuinfo(&info);
        Self {
            cpu,
            simd,
            threads: std::thread::available_parallelism().map_or(1, std::num::NonZero::get),
            device: format!("{:?}", dpl_model::burn::prelude::Device::default()),
            renderer: renderer(),
        }
    }

    /// One line for a report: `CPU (SIMD …), N threads, device, frames rendered on …`.
    pub fn describe(&self) -> String {
        let renderer = if self.renderer.is_empty() {
            "a renderer not recorded"
        } else {
            &self.renderer
        };
        format!(
            "{} ({}), {} threads, {}, frames rendered on {renderer}",
            self.cpu,
            if self.simd.is_empty() {
                "no SIMD extensions known".to_string()
            } else {
                self.simd.join(" ")
            },
            self.threads,
            self.device
        )
    }
}

/// The adapter this process renders on, probed once (a probe opens no device).
fn renderer() -> String {
    static RENDERER: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    RENDERER
        .get_or_init(|| {
            dpl_sim::render::adapter_summary().map_or_else(|_| "none".into(), |a| a.to_string())
        })
        .clone()
}

/// The distinct machines of jobs' records, in order of first appearance, each with how
/// many jobs ran on it; records without a machine (written before it was recorded) are
/// left out. Where none has one, `fallback` (the machine writing the report) with 0 jobs.
pub fn tally<'a>(
    machines: impl IntoIterator<Item = &'a Machine>,
    fallback: Machine,
) -> Vec<(Machine, usize)> {
    let mut seen: Vec<(Machine, usize)> = Vec::new();
    for m in machines {
        match seen.iter_mut().find(|(s, _)| s == m) {
            Some((_, n)) => *n += 1,
            None => seen.push((m.clone(), 1)),
        }
    }
    if seen.is_empty() {
        seen.push((fallback, 0));
    }
    seen
}

/// This machine's host name (the kernel's), or `localhost` where none can be read.
pub fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .ok()
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "localhost".into())
}

/// The model name and the kernel-relevant flags of the first processor in a
/// `/proc/cpuinfo` text.
fn parse_cpuinfo(text: &str) -> (String, Vec<String>) {
    let field = |name: &str| {
        text.lines()
            .find(|l| l.split(':').next().is_some_and(|k| k.trim() == name))
            .and_then(|l| l.split_once(':'))
            .map(|(_, v)| v.trim().to_string())
    };
    let cpu = field("model name").unwrap_or_else(|| "unknown".into());
    let flags = field("flags").unwrap_or_default();
    let flags: Vec<&str> = flags.split_whitespace().collect();
    let simd = FEATURES
        .iter()
        .filter(|f| flags.contains(f))
        .map(|f| (*f).to_string())
        .collect();
    (cpu, simd)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_model_and_the_kernel_relevant_flags_are_read() {
        let text = "processor\t: 0\nmodel name\t: AMD EPYC 7B13\nflags\t\t: fpu sse4_2 avx avx2 fma bmi2\n\nprocessor\t: 1\nmodel name\t: other\n";
        let (cpu, simd) = parse_cpuinfo(text);
        assert_eq!(cpu, "AMD EPYC 7B13");
        assert_eq!(simd, ["sse4_2", "avx", "avx2", "fma"]);
        assert_eq!(parse_cpuinfo(""), ("unknown".to_string(), vec![]));
    }

    fn machine(cpu: &str, renderer: &str) -> Machine {
        Machine {
            cpu: cpu.into(),
            simd: vec!["avx2".into()],
            threads: 2,
            device: "Flex".into(),
            renderer: renderer.into(),
        }
    }

    #[test]
    fn jobs_are_tallied_by_machine_renderer_included() {
        let lvp = machine("EPYC", "llvmpipe (vulkan, Cpu)");
        let gl = machine("EPYC", "llvmpipe (gl, Cpu)");
        let xeon = machine("Xeon", "llvmpipe (vulkan, Cpu)");
        let jobs = [&lvp, &gl, &lvp, &xeon, &lvp];
        let t = tally(jobs, xeon.clone());
        assert_eq!(t, vec![(lvp.clone(), 3), (gl, 1), (xeon.clone(), 1)]);
        assert_eq!(tally([], xeon.clone()), vec![(xeon, 0)]);
        assert!(
            lvp.describe()
                .ends_with("frames rendered on llvmpipe (vulkan, Cpu)")
        );
        assert!(
            machine("EPYC", "")
                .describe()
                .ends_with("a renderer not recorded")
        );
    }

    #[test]
    fn results_written_before_the_renderer_was_recorded_still_read() {
        let old = r#"{"cpu":"EPYC","simd":["avx2"],"threads":2,"device":"Flex"}"#;
        let m: Machine = serde_json::from_str(old).expect("an old machine record");
        assert_eq!(m, machine("EPYC", ""));
    }
}
