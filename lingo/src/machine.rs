//! What machine a benchmark ran on, so that every figure carries it.

use serde::Serialize;

/// The facts of this machine that matter for reading a benchmark figure.
#[derive(Debug, Clone, Serialize)]
pub struct Machine {
    /// CPU model name from /proc/cpuinfo, or "unknown".
    pub cpu: String,
    /// Logical CPUs available to this process.
    pub cores: usize,
    /// Total memory in GiB, from /proc/meminfo.
    pub mem_gib: f64,
    /// Operating system and architecture.
    pub os: String,
    /// Build profile of this binary.
    pub profile: &'static str,
    /// Threads the benchmark used.
    pub threads: usize,
}

impl Machine {
    /// Reads the machine facts; missing /proc files give "unknown" rather than an error.
    pub fn detect() -> Machine {
        let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
        let cpu = cpuinfo
            .lines()
            .find_map(|l| l.strip_prefix("model name").and_then(|r| r.split(':').nth(1)))
            .map(|s| s.trim().to_string())
            .unwrap_or_else(|| "unknown".into());
        let meminfo = std::fs::read_to_string("/proc/meminfo").unwrap_or_default();
        let mem_kib: f64 = meminfo
            .lines()
            .find_map(|l| l.strip_prefix("MemTotal:"))
            .and_then(|r| r.split_whitespace().next())
            .and_then(|n| n.parse().ok())
            .unwrap_or(0.0);
        Machine {
            cpu,
            cores: std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
            mem_gib: (mem_kib / (1024.0 * 1024.0) * 10.0).round() / 10.0,
            os: format!("{}-{}", std::env::consts::OS, std::env::consts::ARCH),
            profile: if cfg!(debug_assertions) { "debug" } else { "release" },
            threads: 1,
        }
    }
}
