//! The machine a result was measured on. Floats differ across CPU families (the matrix
//! kernels pick AVX2 or AVX-512 code at run time), so the same seed gives the same bytes on
//! the same family only; every results file records what it ran on.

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

/// CPU, SIMD features, threads and compute device of this process.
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
        }
    }

    /// One line for a report: `CPU (SIMD …), N threads, device`.
    pub fn describe(&self) -> String {
        format!(
            "{} ({}), {} threads, {}",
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
}
