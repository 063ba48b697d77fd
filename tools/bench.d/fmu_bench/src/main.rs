//! `fmu_bench`: per-step cost of each packaged FMU through the FMI 2.0 C ABI.
//!
//! The FMUs are loaded the way any importer loads them (`robot_arm_host::importer`: unzip,
//! dlopen, the C ABI). First the paper's closed loops (OFTC + TwoLinkArm and FIDC +
//! TwoLinkArm with the TrajectoryGenerator, Gauss–Seidel, h = 50 µs, 10 s: the systems
//! `target/ssp/{OftcArm,FidcArm}.ssp` as packaged) are run once with the native master
//! (`robot_arm_host::system`) and their signals recorded by column name; then each FMU is driven alone by replaying its recorded inputs, so it
//! walks exactly the paper's trajectory (checked bit for bit on the first repetition) while
//! only its own `fmi2SetReal` + `fmi2DoStep` + `fmi2GetReal` are timed:
//!
//! - OftcController: SetReal(8 inputs), DoStep, GetReal(6 outputs), inputs from the OFTC loop;
//! - FidcController: SetReal(10 inputs), DoStep, GetReal(2 outputs), from the FIDC loop;
//! - TwoLinkArm: SetReal(tau), DoStep, GetReal(q, qd), the torques of the OFTC loop.
//!
//! Reported per FMU: ns per step (each repetition is one full 10 s run; median, min, max and
//! quartiles over repetitions, plus the quartiles of 1000-step batches), heap allocations
//! per step during the stepping loop, and the cost of the set/get calls alone.
//!
//! Allocations are counted twice: by a counting `#[global_allocator]` (allocations made by
//! this process's Rust code: the master and the importer) and by counting `malloc`-family
//! wrappers that this binary defines (process-wide, including the FMU libraries, each of
//! which has its own Rust allocator on top of malloc). Because the C library refers to
//! `malloc`, `calloc`, `realloc` and `free`, the linker exports this binary's definitions
//! dynamically and the FMU libraries' calls bind to them (glibc supports replacing malloc);
//! the bench checks that at run time (an `fmi2Instantiate` must be seen allocating) and says
//! so otherwise. Over-aligned allocations of the FMUs (`posix_memalign`) would not be seen;
//! `tools/bench` therefore also counts every heap allocation with Valgrind memcheck.
//!
//! `--fmu3-dir DIR`: each FMU is also replayed from its FMI 3.0 package in DIR (the same
//! binary through `fmi3SetFloat64` + `fmi3DoStep` + `fmi3GetFloat64`, arrays moved whole; the
//! replay checked bit for bit against the same FMI 2.0 closed loop), its runs alternating with
//! the FMI 2.0 runs; the JSON's `fmi3` object has per FMU the FMI 3.0 figures and the ratios
//! FMI 3.0 / FMI 2.0 of the paired runs. Both versions go through the master's
//! `robot_arm_host::system::Slave`, so the comparison is of the two C ABIs only.
//!
//! `--callgrind`: one repetition per FMU with Valgrind client requests around the stepping
//! loop (`--collect-atstart=no`; toggle on/off, then `CALLGRIND_DUMP_STATS_AT(<model>)`), so
//! that `valgrind --tool=callgrind --collect-atstart=no fmu_bench --callgrind` writes one
//! profile part per FMU holding exactly the instructions of its stepping loop. Outside
//! Valgrind the client requests are no-ops.
//!
//! ```text
//! fmu_bench [--fmu-dir target/fmu] [--fmu3-dir target/fmu3] [--ssp-dir target/ssp] [--reps 11]
//!           [--stop 10] [--json FILE] [--callgrind] [--only TwoLinkArm|OftcController|FidcController]
//! ```
//!
//! It is a workspace member of its own (`tools/bench.d/fmu_bench`, no test targets) because
//! it replaces `malloc` for its whole process: `cargo build --release -p fmu_bench`.

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use robot_arm_host::importer::Error;
use robot_arm_host::system::json::num;
use robot_arm_host::system::record::Recorder as RowRecorder;
use robot_arm_host::system::{self, Grid, Options, Unit};

/// The variables each FMU is replayed with (inputs, outputs), as the closed loop feeds them.
const PLANT_OUT: [&str; 4] = ["qd[1]", "qd[2]", "q[1]", "q[2]"];
const TAU: [&str; 2] = ["tau[1]", "tau[2]"];
const OFTC_IN: [&str; 8] =
    ["q[1]", "q[2]", "q_ref[1]", "q_ref[2]", "qd_ref[1]", "qd_ref[2]", "qdd_ref[1]", "qdd_ref[2]"];
const FIDC_IN: [&str; 10] = [
    "qd[1]",
    "qd[2]",
    "q[1]",
    "q[2]",
    "q_ref[1]",
    "q_ref[2]",
    "qd_ref[1]",
    "qd_ref[2]",
    "qdd_ref[1]",
    "qdd_ref[2]",
];
const OFTC_OUT: [&str; 6] = ["tau[1]", "tau[2]", "q_hat[1]", "q_hat[2]", "qd_hat[1]", "qd_hat[2]"];
const FIDC_OUT: [&str; 2] = ["tau[1]", "tau[2]"];

/// The recorded columns of a row: arm qd, q; the reference; the arm's torque input; the estimate.
const REC: [&str; 10] = [
    "arm.qd[1]",
    "arm.qd[2]",
    "arm.q[1]",
    "arm.q[2]",
    "trajectory.q_ref[1]",
    "trajectory.q_ref[2]",
    "trajectory.qd_ref[1]",
    "trajectory.qd_ref[2]",
    "trajectory.qdd_ref[1]",
    "trajectory.qdd_ref[2]",
];
const ARM_TAU: [&str; 2] = ["arm.tau[1]", "arm.tau[2]"];
const HAT: [&str; 4] =
    ["controller.q_hat[1]", "controller.q_hat[2]", "controller.qd_hat[1]", "controller.qd_hat[2]"];

// ---- allocation counting -----------------------------------------------------------------

static HOST_ALLOCS: AtomicU64 = AtomicU64::new(0);
static PROCESS_ALLOCS: AtomicU64 = AtomicU64::new(0);

/// Counts every allocation of this binary's Rust code, then delegates to the system allocator.
struct CountingAllocator;

// SAFETY: every method forwards to `System` with the same arguments (upholding its contract)
// and only increments an atomic counter besides.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        HOST_ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded unchanged.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        HOST_ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded unchanged.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        HOST_ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

/// Counting replacements of the C allocation functions (glibc supports replacing malloc);
/// they forward to glibc's own `__libc_*` entry points and allocate nothing themselves.
mod c_alloc {
    use std::ffi::{c_int, c_void};
    use std::sync::atomic::Ordering;

    use super::PROCESS_ALLOCS;

    unsafe extern "C" {
        fn __libc_malloc(size: usize) -> *mut c_void;
        fn __libc_calloc(n: usize, size: usize) -> *mut c_void;
        fn __libc_realloc(p: *mut c_void, size: usize) -> *mut c_void;
        fn __libc_free(p: *mut c_void);
        fn __libc_memalign(align: usize, size: usize) -> *mut c_void;
        fn __libc_valloc(size: usize) -> *mut c_void;
        fn __libc_pvalloc(size: usize) -> *mut c_void;
    }

    #[inline]
    fn count() {
        PROCESS_ALLOCS.fetch_add(1, Ordering::Relaxed);
    }

    /// # Safety
    /// The C `malloc` contract.
    #[unsafe(no_mangle)]
    pub unsafe extern "C" fn malloc(size: usize) -> *mut c_void {
        count();
        // SAFETY: glibc's malloc, same contract.
        unsafe { __libc_malloc(size) }
    }

    /// # Safety
    /// The C `calloc` contract.
    #[unsafe(no_mangle)]
    pub unsafe extern "C" fn calloc(n: usize, size: usize) -> *mut c_void {
        count();
        // SAFETY: glibc's calloc, same contract.
        unsafe { __libc_calloc(n, size) }
    }

    /// # Safety
    /// The C `realloc` contract.
    #[unsafe(no_mangle)]
    pub unsafe extern "C" fn realloc(p: *mut c_void, size: usize) -> *mut c_void {
        count();
        // SAFETY: glibc's realloc, same contract.
        unsafe { __libc_realloc(p, size) }
    }

    /// # Safety
    /// The C `free` contract.
    #[unsafe(no_mangle)]
    pub unsafe extern "C" fn free(p: *mut c_void) {
        // SAFETY: glibc's free, same contract (every block came from glibc's allocator).
        unsafe { __libc_free(p) }
    }

    /// # Safety
    /// The C `memalign` contract.
    #[unsafe(no_mangle)]
    pub unsafe extern "C" fn memalign(align: usize, size: usize) -> *mut c_void {
        count();
        // SAFETY: glibc's memalign, same contract.
        unsafe { __libc_memalign(align, size) }
    }

    /// # Safety
    /// The C `aligned_alloc` contract.
    #[unsafe(no_mangle)]
    pub unsafe extern "C" fn aligned_alloc(align: usize, size: usize) -> *mut c_void {
        count();
        // SAFETY: glibc implements aligned_alloc as memalign.
        unsafe { __libc_memalign(align, size) }
    }

    /// # Safety
    /// The C `posix_memalign` contract: `out` is writable.
    #[unsafe(no_mangle)]
    pub unsafe extern "C" fn posix_memalign(out: *mut *mut c_void, align: usize, size: usize) -> c_int {
        count();
        if !align.is_power_of_two() || !align.is_multiple_of(size_of::<*mut c_void>()) {
            return libc::EINVAL;
        }
        // SAFETY: glibc's memalign with a valid alignment.
        let p = unsafe { __libc_memalign(align, size) };
        if p.is_null() && size != 0 {
            return libc::ENOMEM;
        }
        // SAFETY: `out` is writable by the caller's contract.
        unsafe { *out = p };
        0
    }

    /// # Safety
    /// The C `valloc` contract.
    #[unsafe(no_mangle)]
    pub unsafe extern "C" fn valloc(size: usize) -> *mut c_void {
        count();
        // SAFETY: glibc's valloc.
        unsafe { __libc_valloc(size) }
    }

    /// # Safety
    /// The C `pvalloc` contract.
    #[unsafe(no_mangle)]
    pub unsafe extern "C" fn pvalloc(size: usize) -> *mut c_void {
        count();
        // SAFETY: glibc's pvalloc.
        unsafe { __libc_pvalloc(size) }
    }
}

fn allocs() -> (u64, u64) {
    (HOST_ALLOCS.load(Ordering::Relaxed), PROCESS_ALLOCS.load(Ordering::Relaxed))
}

// ---- Valgrind client requests --------------------------------------------------------------

mod valgrind {
    //! Callgrind client requests, from Valgrind's `callgrind.h` (`src/valgrind.c`).
    use std::ffi::{CStr, c_char, c_int};

    unsafe extern "C" {
        static fmu_bench_have_callgrind: c_int;
        fn fmu_bench_callgrind_zero_stats();
        fn fmu_bench_callgrind_toggle_collect();
        fn fmu_bench_callgrind_dump_stats_at(name: *const c_char);
    }

    /// Whether the client requests were compiled in (`<valgrind/callgrind.h>` was found).
    pub fn available() -> bool {
        // SAFETY: a constant int defined in valgrind.c, never written.
        unsafe { fmu_bench_have_callgrind != 0 }
    }
    pub fn zero_stats() {
        // SAFETY: no arguments; outside Valgrind the request is a no-op.
        unsafe { fmu_bench_callgrind_zero_stats() }
    }
    pub fn toggle_collect() {
        // SAFETY: as for zero_stats.
        unsafe { fmu_bench_callgrind_toggle_collect() }
    }
    pub fn dump_stats_at(name: &CStr) {
        // SAFETY: a NUL-terminated string valid during the call (Valgrind copies it).
        unsafe { fmu_bench_callgrind_dump_stats_at(name.as_ptr()) }
    }
}

// ---- the recorded paper trajectories -------------------------------------------------------

/// One recorded closed loop: per communication point the record row and the held torque.
struct Trajectory {
    t: Vec<f64>,
    rec: Vec<[f64; 10]>,
    tau: Vec<[f64; 2]>,
    /// Controller outputs after each step: tau + (OFTC) q_hat, qd_hat at t_k+1.
    hat: Vec<[f64; 4]>,
    /// Controller outputs in Initialization Mode (tau(t0), hat(t0)).
    init_out: [f64; 6],
}

/// Collects a [`Trajectory`] from the rows by column name.
struct Recorder {
    tr: Trajectory,
    rec: Vec<usize>,
    tau: Vec<usize>,
    hat: Option<Vec<usize>>,
}

impl RowRecorder for Recorder {
    fn begin(&mut self, columns: &[String], _grid: &Grid) -> Result<(), String> {
        let find = |names: &[&str]| -> Option<Vec<usize>> {
            names.iter().map(|n| columns.iter().position(|c| c == n)).collect()
        };
        self.rec = find(&REC).ok_or("the system lacks the arm's or the trajectory's columns")?;
        self.tau = find(&ARM_TAU).ok_or("the system lacks arm.tau")?;
        self.hat = find(&HAT);
        Ok(())
    }

    fn row(&mut self, v: &[f64]) -> std::io::Result<()> {
        let tr = &mut self.tr;
        let mut rec = [0.0; 10];
        rec.iter_mut().zip(&self.rec).for_each(|(r, &i)| *r = v[i]);
        let k = tr.t.len();
        tr.t.push(v[0]);
        tr.rec.push(rec);
        if !v[self.tau[0]].is_nan() {
            tr.tau.push([v[self.tau[0]], v[self.tau[1]]]);
        }
        if let Some(h) = &self.hat {
            let h = [v[h[0]], v[h[1]], v[h[2]], v[h[3]]];
            if k == 0 {
                tr.init_out[2..6].copy_from_slice(&h);
            } else {
                tr.hat.push(h);
            }
        }
        Ok(())
    }

    fn finish(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

fn record(ssp_dir: &std::path::Path, system: &str, stop: f64) -> Result<Trajectory, String> {
    let n = (stop / 5e-5).round() as usize;
    let tr = Trajectory {
        t: Vec::with_capacity(n + 1),
        rec: Vec::with_capacity(n + 1),
        tau: Vec::with_capacity(n),
        hat: Vec::with_capacity(n),
        init_out: [0.0; 6],
    };
    let mut r = Recorder { tr, rec: vec![], tau: vec![], hat: None };
    let opts = Options { step: Some(5e-5), stop: Some(stop), ..Default::default() };
    let path = ssp_dir.join(format!("{system}.ssp"));
    let o = system::run_ssp(&path, &opts, &mut r).map_err(|e| format!("{}: {e}", path.display()))?;
    if let Some(f) = o.failure {
        return Err(format!("recording the {system} loop: {f}"));
    }
    let mut tr = r.tr;
    tr.init_out[0..2].copy_from_slice(&tr.tau[0]);
    Ok(tr)
}

// ---- one FMU, replayed -----------------------------------------------------------------------

#[derive(Clone, Copy, PartialEq, Eq)]
enum Role {
    Plant,
    Oftc,
    Fidc,
}

impl Role {
    fn model(self) -> &'static str {
        match self {
            Role::Plant => "TwoLinkArm",
            Role::Oftc => "OftcController",
            Role::Fidc => "FidcController",
        }
    }
}

struct FmuResult {
    model: &'static str,
    /// "2.0" or "3.0".
    fmi_version: String,
    /// The calls of one step: "set 4 variables (8 values), step, get 3 variables (6 values)".
    calls: String,
    steps: usize,
    reps: Vec<f64>,    // ns/step of each full run
    batches: Vec<f64>, // ns/step of each 1000-step batch, all runs
    setget_ns: Vec<f64>,
    host_allocs_per_step: f64,
    process_allocs_per_step: f64,
    host_allocs_init: u64,
    process_allocs_init: u64,
    verified: bool,
}

impl FmuResult {
    /// The model, and "-fmi3" for its FMI 3.0 replay (the FMI 2.0 labels are the models').
    fn label(&self) -> String {
        if self.fmi_version.starts_with('3') {
            format!("{}-fmi3", self.model)
        } else {
            self.model.to_string()
        }
    }
}

const BATCH: usize = 1000;

/// One FMU with its replay prepared: value references, the inputs of every step laid out
/// as the set call takes them, and room for the outputs.
struct Replay<'a> {
    role: Role,
    fmu: &'a Unit,
    tr: &'a Trajectory,
    in_vr: Vec<u32>,
    out_vr: Vec<u32>,
    inputs: Vec<f64>,
    init_in: Vec<f64>,
    h: Vec<f64>,
    outputs: Vec<f64>,
    batch_times: Vec<f64>,
    max_host: u64,
    max_proc: u64,
    runs: usize,
    res: FmuResult,
}

impl<'a> Replay<'a> {
    fn new(role: Role, fmu: &'a Unit, tr: &'a Trajectory) -> Result<Replay<'a>, String> {
        let (in_names, out_names): (&[&str], &[&str]) = match role {
            Role::Plant => (&TAU, &PLANT_OUT),
            Role::Oftc => (&OFTC_IN, &OFTC_OUT),
            Role::Fidc => (&FIDC_IN, &FIDC_OUT),
        };
        let in_vr = fmu.call_value_references(in_names)?;
        let out_vr = fmu.call_value_references(out_names)?;
        let n = tr.tau.len();
        let mut inputs: Vec<f64> = Vec::with_capacity(n * in_vr.len());
        for k in 0..n {
            match role {
                Role::Plant => inputs.extend_from_slice(&tr.tau[k]),
                Role::Oftc => inputs.extend_from_slice(&tr.rec[k][2..10]),
                Role::Fidc => inputs.extend_from_slice(&tr.rec[k][0..10]),
            }
        }
        let init_in: Vec<f64> = match role {
            Role::Plant => tr.init_out[0..2].to_vec(),
            Role::Oftc => tr.rec[0][2..10].to_vec(),
            Role::Fidc => tr.rec[0][0..10].to_vec(),
        };
        let h: Vec<f64> = (0..n).map(|k| tr.t[k + 1] - tr.t[k]).collect();
        let outputs = vec![0.0; n * out_names.len()];
        let variables = |n: usize| if n == 1 { "1 variable".to_string() } else { format!("{n} variables") };
        let calls = format!(
            "set {} ({} values), step, get {} ({} values)",
            variables(in_vr.len()),
            in_names.len(),
            variables(out_vr.len()),
            out_names.len()
        );
        Ok(Replay {
            role,
            fmu,
            tr,
            in_vr,
            out_vr,
            inputs,
            init_in,
            h,
            outputs,
            batch_times: Vec::with_capacity(n / BATCH + 1),
            max_host: 0,
            max_proc: 0,
            runs: 0,
            res: FmuResult {
                model: role.model(),
                fmi_version: fmu.fmi_version().to_string(),
                calls,
                steps: n,
                reps: vec![],
                batches: vec![],
                setget_ns: vec![],
                host_allocs_per_step: 0.0,
                process_allocs_per_step: 0.0,
                host_allocs_init: 0,
                process_allocs_init: 0,
                verified: false,
            },
        })
    }

    /// One full run (instantiate, initialize, every step, terminate, free). `record`: keep
    /// its timings (false for the warm-up); `callgrind`: bracket the loop with client requests.
    fn run(&mut self, record: bool, callgrind: bool) -> Result<(), Error> {
        let (n, n_in, n_out) = (self.res.steps, self.init_in.len(), self.outputs.len() / self.res.steps);
        let tr = self.tr;
        let a_init = allocs();
        let mut inst = self.fmu.instantiate(self.role.model())?;
        inst.setup_experiment(tr.t[0], tr.t[n])?;
        inst.enter_initialization_mode(tr.t[0], tr.t[n])?;
        let mut init_out = [0.0f64; 6];
        match self.role {
            Role::Plant => {
                let mut o = [0.0; 4];
                inst.get_real(&self.out_vr, &mut o)?;
                inst.set_real(&self.in_vr, &self.init_in)?;
            }
            _ => {
                inst.set_real(&self.in_vr, &self.init_in)?;
                inst.get_real(&self.out_vr, &mut init_out[..n_out])?;
            }
        }
        inst.exit_initialization_mode()?;
        let a0 = allocs();
        if self.runs == 0 {
            self.res.host_allocs_init = a0.0 - a_init.0;
            self.res.process_allocs_init = a0.1 - a_init.1;
        }
        self.batch_times.clear();
        if callgrind {
            valgrind::zero_stats();
            valgrind::toggle_collect();
        }
        let (inputs, outputs, h, in_vr, out_vr) =
            (&self.inputs, &mut self.outputs, &self.h, &self.in_vr, &self.out_vr);
        let start = Instant::now();
        let mut mark = start;
        let mut k = 0;
        while k < n {
            let end = (k + BATCH).min(n);
            for j in k..end {
                inst.set_real(in_vr, &inputs[j * n_in..(j + 1) * n_in])?;
                inst.do_step(tr.t[j], h[j])?;
                inst.get_real(out_vr, &mut outputs[j * n_out..(j + 1) * n_out])?;
            }
            if !callgrind {
                let now = Instant::now();
                self.batch_times.push((now - mark).as_secs_f64() * 1e9 / (end - k) as f64);
                mark = now;
            }
            k = end;
        }
        let elapsed = start.elapsed().as_secs_f64();
        if callgrind {
            valgrind::toggle_collect();
            let name = std::ffi::CString::new(self.res.label()).unwrap();
            valgrind::dump_stats_at(&name);
        }
        let a1 = allocs();
        self.max_host = self.max_host.max(a1.0 - a0.0);
        self.max_proc = self.max_proc.max(a1.1 - a0.1);
        if self.runs == 0 {
            self.res.verified = verify(self.role, tr, outputs, n_out, &init_out);
        }
        if record {
            self.res.reps.push(elapsed * 1e9 / n as f64);
            self.res.batches.extend_from_slice(&self.batch_times);
            // the set/get calls alone, at the final state (a lenient but legal sequence)
            let m = 20_000usize.min(n);
            let s0 = Instant::now();
            for j in 0..m {
                inst.set_real(in_vr, &inputs[j * n_in..(j + 1) * n_in])?;
                inst.get_real(out_vr, &mut outputs[j * n_out..(j + 1) * n_out])?;
            }
            self.res.setget_ns.push(s0.elapsed().as_secs_f64() * 1e9 / m as f64);
        }
        let _ = inst.terminate();
        self.runs += 1;
        self.res.host_allocs_per_step = self.max_host as f64 / n as f64;
        self.res.process_allocs_per_step = self.max_proc as f64 / n as f64;
        Ok(())
    }
}

/// The replay walked the recorded closed-loop trajectory, bit for bit.
fn verify(role: Role, tr: &Trajectory, outputs: &[f64], n_out: usize, init_out: &[f64; 6]) -> bool {
    let n = tr.tau.len();
    let same = |a: f64, b: f64| a.to_bits() == b.to_bits();
    (0..n).all(|k| {
        let o = &outputs[k * n_out..(k + 1) * n_out];
        match role {
            Role::Plant => (0..4).all(|i| same(o[i], tr.rec[k + 1][i])),
            Role::Oftc => {
                same(o[0], tr.tau[k][0])
                    && same(o[1], tr.tau[k][1])
                    && (0..4).all(|i| same(o[2 + i], tr.hat[k][i]))
            }
            Role::Fidc => same(o[0], tr.tau[k][0]) && same(o[1], tr.tau[k][1]),
        }
    }) && match role {
        Role::Oftc => (0..4).all(|i| same(init_out[2 + i], tr.init_out[2 + i])),
        _ => true,
    }
}

// ---- statistics and output -------------------------------------------------------------------

fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let pos = q * (sorted.len() - 1) as f64;
    let (i, f) = (pos.floor() as usize, pos - pos.floor());
    if i + 1 < sorted.len() { sorted[i] * (1.0 - f) + sorted[i + 1] * f } else { sorted[i] }
}

fn stats_json(v: &[f64]) -> String {
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    format!(
        "{{\"median\": {:.3}, \"min\": {:.3}, \"max\": {:.3}, \"q1\": {:.3}, \"q3\": {:.3}, \"n\": {}}}",
        quantile(&s, 0.5),
        s.first().copied().unwrap_or(f64::NAN),
        s.last().copied().unwrap_or(f64::NAN),
        quantile(&s, 0.25),
        quantile(&s, 0.75),
        s.len()
    )
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    quantile(&s, 0.5)
}

struct Args {
    fmu_dir: PathBuf,
    /// `--fmu3-dir`: also replay the FMI 3.0 packages of the same FMUs, interleaved.
    fmu3_dir: Option<PathBuf>,
    ssp_dir: PathBuf,
    reps: usize,
    stop: f64,
    json: Option<PathBuf>,
    callgrind: bool,
    only: Option<String>,
}

fn parse_args() -> Result<Args, String> {
    let mut a = Args {
        fmu_dir: "target/fmu".into(),
        fmu3_dir: None,
        ssp_dir: "target/ssp".into(),
        reps: 11,
        stop: 10.0,
        json: None,
        callgrind: false,
        only: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or_else(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--fmu-dir" => a.fmu_dir = value()?.into(),
            "--fmu3-dir" => a.fmu3_dir = Some(value()?.into()),
            "--ssp-dir" => a.ssp_dir = value()?.into(),
            "--reps" => a.reps = value()?.parse().map_err(|_| "--reps: not a number")?,
            "--stop" => a.stop = value()?.parse().map_err(|_| "--stop: not a number")?,
            "--json" => a.json = Some(value()?.into()),
            "--only" => a.only = Some(value()?),
            "--callgrind" => a.callgrind = true,
            "-h" | "--help" => {
                println!(
                    "usage: fmu_bench [--fmu-dir DIR] [--fmu3-dir DIR] [--ssp-dir DIR] [--reps N] [--stop T] [--json FILE] [--callgrind] [--only MODEL]"
                );
                std::process::exit(0);
            }
            other => return Err(format!("unknown argument {other:?}")),
        }
    }
    if a.reps == 0 {
        return Err("--reps must be >= 1".into());
    }
    if a.callgrind && !valgrind::available() {
        return Err("--callgrind: built without <valgrind/callgrind.h> (install valgrind, rebuild)".into());
    }
    Ok(a)
}

/// Whether the FMU libraries' malloc calls reach this binary's counting wrappers.
fn fmu_allocs_visible(fmu: &Unit) -> bool {
    let before = allocs();
    let inst = fmu.instantiate(fmu.model_identifier());
    let after = allocs();
    drop(inst);
    after.1 - before.1 > after.0 - before.0
}

/// The FMUs to replay, each with its trajectory: per role the FMI 2.0 package, then (with
/// `--fmu3-dir`) the FMI 3.0 one, so that the runs of one FMU alternate between them.
fn load_fmus<'t>(args: &Args, roles: &[(Role, &'t Trajectory)]) -> Vec<(Role, &'t Trajectory, Unit)> {
    let mut out = Vec::new();
    for &(role, tr) in roles {
        let dirs = std::iter::once(&args.fmu_dir).chain(&args.fmu3_dir);
        for dir in dirs {
            let path = dir.join(format!("{}.fmu", role.model()));
            let unit = Unit::load(&path).unwrap_or_else(|e| die(&format!("{}: {e}", path.display())));
            out.push((role, tr, unit));
        }
    }
    out
}

/// A warm-up run each, then the runs interleaved FMU by FMU (and FMI version by version),
/// so that a slow phase of the machine does not fall on one of them only.
fn run_all(replays: &mut [Replay<'_>], args: &Args) {
    let run = |r: &mut Replay<'_>, record: bool, callgrind: bool| {
        r.run(record, callgrind).unwrap_or_else(|e: Error| die(&e.to_string()))
    };
    if args.callgrind {
        replays.iter_mut().for_each(|r| run(r, false, true));
        return;
    }
    replays.iter_mut().for_each(|r| run(r, false, false));
    for _ in 0..args.reps {
        replays.iter_mut().for_each(|r| run(r, true, false));
    }
}

fn print_summary(results: &[FmuResult], visible: bool) {
    for r in results {
        eprintln!(
            "{:<20} {:>8.1} ns/step (median of {} runs of {} steps; min {:.1}, max {:.1}); set+get alone {:.1} ns; \
             allocations/step: host {}, process {}{}; replay {}",
            r.label(),
            median(&r.reps),
            r.reps.len(),
            r.steps,
            r.reps.iter().cloned().fold(f64::INFINITY, f64::min),
            r.reps.iter().cloned().fold(0.0, f64::max),
            median(&r.setget_ns),
            r.host_allocs_per_step,
            r.process_allocs_per_step,
            if visible { "" } else { " (FMU mallocs NOT visible)" },
            if r.verified { "bit-identical to the closed loop" } else { "DIFFERS from the closed loop" }
        );
    }
}

fn fmu_json(r: &FmuResult) -> String {
    format!(
        "{{\"steps\": {}, \"calls\": \"{}\", \"ns_per_step\": {}, \"ns_per_step_batches\": {}, \"setget_ns\": {}, \
         \"host_allocs_per_step\": {}, \"process_allocs_per_step\": {}, \"host_allocs_init\": {}, \
         \"process_allocs_init\": {}, \"replay_bitwise\": {}}}",
        r.steps,
        r.calls,
        stats_json(&r.reps),
        stats_json(&r.batches),
        stats_json(&r.setget_ns),
        r.host_allocs_per_step,
        r.process_allocs_per_step,
        r.host_allocs_init,
        r.process_allocs_init,
        r.verified,
    )
}

/// FMI 3.0 against FMI 2.0 per FMU: the FMI 3.0 replay's figures and the ratios of its
/// runs to the FMI 2.0 runs they alternated with (repetition i with repetition i).
fn fmi3_json(results: &[FmuResult]) -> Option<String> {
    let pairs: Vec<(&FmuResult, &FmuResult)> = results
        .iter()
        .filter(|r| r.fmi_version.starts_with('3'))
        .filter_map(|r3| {
            results
                .iter()
                .find(|r2| r2.model == r3.model && !r2.fmi_version.starts_with('3'))
                .map(|r2| (r2, r3))
        })
        .collect();
    if pairs.is_empty() {
        return None;
    }
    let entries: Vec<String> = pairs
        .iter()
        .map(|(r2, r3)| {
            let ratios: Vec<f64> = r3.reps.iter().zip(&r2.reps).map(|(a, b)| a / b).collect();
            let setget: Vec<f64> = r3.setget_ns.iter().zip(&r2.setget_ns).map(|(a, b)| a / b).collect();
            format!(
                "    \"{}\": {{\"fmi3\": {}, \"ratio_ns_per_step\": {}, \"ratio_setget\": {}}}",
                r3.model,
                fmu_json(r3),
                stats_json(&ratios),
                stats_json(&setget)
            )
        })
        .collect();
    Some(format!("  \"fmi3\": {{\n{}\n  }},\n", entries.join(",\n")))
}

fn write_json(args: &Args, results: &[FmuResult], visible: bool) {
    let mut json = String::from("{\n  \"h_s\": 5e-5,\n");
    json.push_str(&format!("  \"stop_s\": {},\n", num(args.stop)));
    json.push_str(&format!("  \"fmu_dir\": \"{}\",\n", args.fmu_dir.display()));
    if let Some(d) = &args.fmu3_dir {
        json.push_str(&format!("  \"fmu3_dir\": \"{}\",\n", d.display()));
    }
    json.push_str(&fmi3_json(results).unwrap_or_default());
    json.push_str(&format!("  \"fmu_malloc_counting\": {visible},\n  \"fmus\": {{\n"));
    let fmi2: Vec<&FmuResult> = results.iter().filter(|r| !r.fmi_version.starts_with('3')).collect();
    for (i, r) in fmi2.iter().enumerate() {
        let comma = if i + 1 < fmi2.len() { "," } else { "" };
        json.push_str(&format!("    \"{}\": {}{comma}\n", r.model, fmu_json(r)));
    }
    json.push_str("  }\n}\n");
    match &args.json {
        Some(p) => std::fs::write(p, &json).unwrap_or_else(|e| die(&format!("{}: {e}", p.display()))),
        None => print!("{json}"),
    }
}

fn main() {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("fmu_bench: {e}");
            std::process::exit(1);
        }
    };
    let oftc_tr = record(&args.ssp_dir, "OftcArm", args.stop).unwrap_or_else(|e| die(&e));
    let fidc_tr = record(&args.ssp_dir, "FidcArm", args.stop).unwrap_or_else(|e| die(&e));
    let roles = [(Role::Oftc, &oftc_tr), (Role::Fidc, &fidc_tr), (Role::Plant, &oftc_tr)];
    let roles: Vec<_> =
        roles.into_iter().filter(|(r, _)| args.only.as_deref().is_none_or(|o| o == r.model())).collect();
    let fmus = load_fmus(&args, &roles);
    let visible = fmus.iter().all(|(_, _, unit)| fmu_allocs_visible(unit));
    let mut replays: Vec<Replay<'_>> = fmus
        .iter()
        .map(|(role, tr, unit)| Replay::new(*role, unit, tr).unwrap_or_else(|e| die(&e)))
        .collect();
    run_all(&mut replays, &args);
    let results: Vec<FmuResult> = replays.into_iter().map(|r| r.res).collect();
    if args.callgrind {
        eprintln!("fmu_bench: callgrind parts dumped for {} FMU(s)", results.len());
        return;
    }
    print_summary(&results, visible);
    write_json(&args, &results, visible);
    if results.iter().any(|r| !r.verified) {
        std::process::exit(3);
    }
}

fn die(msg: &str) -> ! {
    eprintln!("fmu_bench: {msg}");
    std::process::exit(2);
}
