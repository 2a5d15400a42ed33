//! The compute device of the networks, chosen at run time: `ndarray` (default), `flex`, `wgpu`,
//! `cuda` or `cuda:N`. The GPU devices exist where the binary was built with the cargo feature
//! of the same name; asking for one that was not compiled in, or one whose adapter or driver is
//! missing, is a one-line error ([`DeviceKind::open`]), never a panic.

use std::fmt;
use std::str::FromStr;

use burn::tensor::Device;
use serde::{Deserialize, Serialize};

/// The compute device for networks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum DeviceKind {
    /// burn's ndarray CPU backend (default).
    Ndarray,
    /// burn's flex CPU backend.
    Flex,
    /// burn's wgpu backend (Vulkan, Metal, DX12; cargo feature `wgpu`), default adapter.
    Wgpu,
    /// burn's CUDA backend (cargo feature `cuda`), GPU number N.
    Cuda(usize),
}

/// The names `--device` and a config's `device` accept.
pub const DEVICE_NAMES: &str = "ndarray, flex, wgpu, cuda, cuda:N";

impl FromStr for DeviceKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Ok(match s {
            "ndarray" => DeviceKind::Ndarray,
            "flex" => DeviceKind::Flex,
            "wgpu" => DeviceKind::Wgpu,
            "cuda" => DeviceKind::Cuda(0),
            _ => match s.strip_prefix("cuda:").map(str::parse::<usize>) {
                Some(Ok(n)) => DeviceKind::Cuda(n),
                _ => {
                    return Err(format!(
                        "unknown device '{s}' (expected one of {DEVICE_NAMES})"
                    ));
                }
            },
        })
    }
}

impl TryFrom<String> for DeviceKind {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

impl From<DeviceKind> for String {
    fn from(d: DeviceKind) -> String {
        d.to_string()
    }
}

impl fmt::Display for DeviceKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DeviceKind::Ndarray => f.write_str("ndarray"),
            DeviceKind::Flex => f.write_str("flex"),
            DeviceKind::Wgpu => f.write_str("wgpu"),
            DeviceKind::Cuda(0) => f.write_str("cuda"),
            DeviceKind::Cuda(n) => write!(f, "cuda:{n}"),
        }
    }
}

impl DeviceKind {
    /// Whether this is a GPU device (tensors live apart from the host).
    pub fn is_gpu(self) -> bool {
        matches!(self, DeviceKind::Wgpu | DeviceKind::Cuda(_))
    }

    /// The device, or why it cannot be used here, in one line: not compiled in (naming the
    /// cargo feature to build with), or no adapter / driver / GPU of that number (the
    /// backend's reason). Every command that computes calls this before it starts.
    pub fn open(self) -> Result<Device, String> {
        match self {
            #[allow(deprecated)] // ndarray is deprecated upstream but is the product's default
            DeviceKind::Ndarray => Ok(Device::ndarray()),
            DeviceKind::Flex => Ok(Device::flex()),
            DeviceKind::Wgpu => open_wgpu(),
            DeviceKind::Cuda(n) => open_cuda(n),
        }
    }

    /// The device of a config that [`DeviceKind::open`] accepted (CPU devices always are).
    ///
    /// # Panics
    /// When the device cannot be opened: commands call `open` first, so this is a bug.
    pub fn device(self) -> Device {
        self.open()
            .unwrap_or_else(|e| panic!("device {self} used without DeviceKind::open: {e}"))
    }
}

/// The message for a GPU device this binary was built without.
#[allow(dead_code)] // unused when both GPU features are compiled in
fn not_compiled(name: &str, feature: &str) -> String {
    format!(
        "--device {name}: this eamarl was built without it; rebuild with `cargo build --release --features {feature}`"
    )
}

#[cfg(not(feature = "wgpu"))]
fn open_wgpu() -> Result<Device, String> {
    Err(not_compiled("wgpu", "wgpu"))
}

/// wgpu's runtime is initialised once per process (a second `init` is refused), so the device
/// — or the reason there is none — is kept.
#[cfg(feature = "wgpu")]
fn open_wgpu() -> Result<Device, String> {
    static WGPU: std::sync::OnceLock<Result<Device, String>> = std::sync::OnceLock::new();
    WGPU.get_or_init(|| {
        Device::wgpu_options()
            .init()
            .map_err(|e| one_line(&format!("--device wgpu: {e}")))
    })
    .clone()
}

#[cfg(not(feature = "cuda"))]
fn open_cuda(n: usize) -> Result<Device, String> {
    let name = DeviceKind::Cuda(n).to_string();
    Err(not_compiled(&name, "cuda"))
}

/// Ask the CUDA driver first (burn's CUDA runtime unwraps its errors): the driver library, its
/// initialisation, and the number of GPUs.
#[cfg(feature = "cuda")]
fn open_cuda(n: usize) -> Result<Device, String> {
    let name = DeviceKind::Cuda(n).to_string();
    // SAFETY: only tries to dlopen the driver library by its usual names.
    if !unsafe { cudarc::driver::sys::is_culib_present() } {
        return Err(format!(
            "--device {name}: no CUDA driver on this machine (libcuda.so not found)"
        ));
    }
    cudarc::driver::result::init().map_err(|e| {
        one_line(&format!(
            "--device {name}: the CUDA driver failed to start: {e}"
        ))
    })?;
    let count = cudarc::driver::result::device::get_count()
        .map_err(|e| one_line(&format!("--device {name}: cannot count CUDA GPUs: {e}")))?;
    if n >= count.max(0) as usize {
        return Err(format!(
            "--device {name}: this machine has {count} CUDA GPU(s) (numbered from 0)"
        ));
    }
    Ok(Device::cuda(n))
}

/// Backend messages can span lines; errors here are one line.
#[allow(dead_code)] // unused without GPU features
fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// Keep the CPU devices' freed tensor buffers on the heap for reuse. burn's CPU backends
/// allocate every op's output afresh (flex also copies each one once to align it); above glibc's
/// mmap threshold (128 KiB at first, a `[1024, 32]` f32 tensor) every such buffer is a new
/// mapping whose pages fault in on first touch and are unmapped again on free, and freed heap
/// above 128 KiB is returned to the kernel. Buffers up to 32 MiB now come from the heap: a
/// `[1024, 18] x [18, 128]` product on flex 450 -> 97 µs. Every thread allocates from the one
/// main heap, and up to 1 GiB of it is kept when freed: the training loop runs on a worker
/// thread, whose own glibc arena is made of 64 MiB heaps unmapped whenever they empty, and an
/// update whose tensors outgrow 64 MiB (a shared group's `[m·b, 128]` activations, 6 MiB each at
/// m = 12) had its memory mapped and faulted in afresh every round (`eamarl bench --quick` on
/// spread with `share_params = "all"`: N = 12 3,237 -> 0 page faults and 128 -> 110 ms per
/// round, N = 24 36,843 -> 0 and 406 -> 318 ms). Allocation only: no result changes. Call it
/// first thing, before a second thread allocates (glibc fixes its arena limit then).
pub fn keep_freed_buffers() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes glibc's allocation thresholds.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 1 << 30);
        libc::mallopt(libc::M_ARENA_MAX, 1);
    }
}

/// Minor page faults so far of `who` (`libc::RUSAGE_SELF`: this process; `RUSAGE_THREAD`:
/// the calling thread), NaN where getrusage(2) fails: memory faulted in again and again is what
/// [`keep_freed_buffers`] prevents, and `eamarl bench` counts it per update round.
pub fn minor_page_faults(who: libc::c_int) -> f64 {
    // SAFETY: getrusage writes the struct it is given.
    unsafe {
        let mut u: libc::rusage = std::mem::zeroed();
        if libc::getrusage(who, &mut u) == 0 {
            return u.ru_minflt as f64;
        }
    }
    f64::NAN
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Minor page faults of this thread so far.
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    fn minor_faults() -> i64 {
        minor_page_faults(libc::RUSAGE_THREAD) as i64
    }

    /// 100 times four fresh 512 KiB buffers written and freed, as a few ops' outputs: with
    /// glibc's own thresholds the freed 2 MiB is returned to the kernel each time and faulted in
    /// again (512 page faults per cycle); with the tuning the heap keeps it.
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    #[test]
    fn freed_buffers_are_reused_not_faulted_in_again() {
        keep_freed_buffers();
        let faults = buffer_cycle_faults(4, 512 << 10, 100);
        assert!(faults < 200, "{faults} page faults in 100 buffer cycles");
    }

    /// This thread's page faults over `cycles` rounds of `n` fresh `bytes`-sized buffers
    /// written (a byte per page) and freed, after one round to warm up.
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    fn buffer_cycle_faults(n: usize, bytes: usize, cycles: usize) -> i64 {
        let cycle = || {
            let mut bufs: Vec<Vec<u8>> = (0..n).map(|_| vec![0u8; bytes]).collect();
            for v in &mut bufs {
                v.iter_mut().step_by(4096).for_each(|b| *b = 1);
            }
            std::hint::black_box(&bufs);
        };
        cycle();
        let before = minor_faults();
        for _ in 0..cycles {
            cycle();
        }
        minor_faults() - before
    }

    /// A worker thread's update-sized buffers: 16 fresh 6 MiB buffers written and freed, 96 MiB
    /// in all (more than one glibc worker heap and than the old 64 MiB trim threshold), 10
    /// times. Checked in a fresh process of this test binary: the arena limit must be set
    /// before a second thread allocates, and this process's test threads have.
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    #[test]
    fn a_worker_threads_large_freed_buffers_are_reused_not_faulted_in_again() {
        let name = "device::tests::worker_buffers_in_a_fresh_process";
        let out = std::process::Command::new(std::env::current_exe().unwrap())
            .args([name, "--exact", "--include-ignored", "--test-threads=1"])
            .args(["--nocapture"])
            .env("EAMARL_WORKER_BUFFERS", "1")
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout) + String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{text}");
        let faults: i64 = text
            .split_once("worker buffers: ")
            .and_then(|(_, rest)| rest.split(' ').next()?.parse().ok())
            .unwrap_or_else(|| panic!("no fault count in {text}"));
        // 10 cycles faulting in 96 MiB each would be 245,760 faults
        assert!(faults < 1000, "{faults} page faults: {text}");
    }

    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    #[test]
    #[ignore = "run in a fresh process by a_worker_threads_large_freed_buffers_are_reused_…"]
    fn worker_buffers_in_a_fresh_process() {
        if std::env::var_os("EAMARL_WORKER_BUFFERS").is_none() {
            return;
        }
        keep_freed_buffers();
        let faults = std::thread::spawn(|| buffer_cycle_faults(16, 6 << 20, 10))
            .join()
            .unwrap();
        println!("worker buffers: {faults} page faults in 10 cycles of 96 MiB");
    }

    #[test]
    fn names_round_trip() {
        for d in [
            DeviceKind::Ndarray,
            DeviceKind::Flex,
            DeviceKind::Wgpu,
            DeviceKind::Cuda(0),
            DeviceKind::Cuda(3),
        ] {
            assert_eq!(d.to_string().parse::<DeviceKind>(), Ok(d));
        }
        assert_eq!("cuda:0".parse::<DeviceKind>(), Ok(DeviceKind::Cuda(0)));
        for bad in ["gpu", "cuda:", "cuda:x", "CUDA", ""] {
            let e = bad.parse::<DeviceKind>().unwrap_err();
            assert!(e.contains(DEVICE_NAMES), "{e}");
        }
    }
}
