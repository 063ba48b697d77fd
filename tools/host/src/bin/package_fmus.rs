//! Writes target/fmu/<modelIdentifier>.fmu for the three FMUs from release cdylibs, each
//! with the presets of `fmu/<crate>/presets/` as `resources/presets/`.
//! Run through `tools/package`, which builds the libraries first.
//!
//! ```text
//! package-fmus [--lib-dir DIR] [--out target/fmu] [--presets <repo>/fmu] [--ssp-out DIR] [--any-glibc]
//! ```
//!
//! `--lib-dir` defaults to the glibc 2.17 baseline build of `tools/package`
//! (`target/x86_64-unknown-linux-gnu/release`); a library that needs a newer glibc is refused
//! unless `--any-glibc` (for local profiling copies that never leave the machine).
//!
//! With `--ssp-out`, also the SSP packages of the closed loops, `DIR/{OftcArm,FidcArm}.ssp`
//! (`robot_arm_host::ssp_package`), from the FMUs just written.

#![forbid(unsafe_code)]

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use robot_arm_fmu::fmi::Model;
use robot_arm_fmu::models::{FidcController, OftcController, TrajectoryGenerator, TwoLinkArm};
use robot_arm_host::packaging::{MAX_GLIBC, write_fmu};
use robot_arm_host::ssp_package;
use robot_arm_host::ssp::DEFAULT_PRESET_DIR;

fn package<M: Model>(lib_dir: &Path, crate_name: &str, presets: &Path, out: &Path, max_glibc: Option<(u32, u32)>) -> std::io::Result<()> {
    let library = lib_dir.join(format!("lib{crate_name}.so"));
    let fmu = write_fmu::<M>(&library, &presets.join(crate_name).join("presets"), out, max_glibc)?;
    println!("wrote {}", fmu.display());
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let arg = |flag: &str, default: &str| -> PathBuf {
        args.iter().position(|a| a == flag).and_then(|i| args.get(i + 1)).map_or(default, |v| v.as_str()).into()
    };
    let (lib_dir, out) = (arg("--lib-dir", "target/x86_64-unknown-linux-gnu/release"), arg("--out", "target/fmu"));
    let presets = arg("--presets", DEFAULT_PRESET_DIR);
    let glibc = (!args.iter().any(|a| a == "--any-glibc")).then_some(MAX_GLIBC);
    let result = package::<TwoLinkArm>(&lib_dir, "two_link_arm", &presets, &out, glibc)
        .and_then(|()| package::<OftcController>(&lib_dir, "oftc_controller", &presets, &out, glibc))
        .and_then(|()| package::<FidcController>(&lib_dir, "fidc_controller", &presets, &out, glibc))
        .and_then(|()| package::<TrajectoryGenerator>(&lib_dir, "trajectory_generator", &presets, &out, glibc));
    let ssp_out = args.iter().position(|a| a == "--ssp-out").and_then(|i| args.get(i + 1)).map(PathBuf::from);
    let result = result.and_then(|()| match &ssp_out {
        None => Ok(()),
        Some(dir) => ssp_package::write_all(&out, &presets, dir).map(|paths| {
            for p in paths {
                println!("wrote {}", p.display());
            }
        }),
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("package-fmus: {e}");
            ExitCode::FAILURE
        }
    }
}
