//! Writes target/fmu/<modelIdentifier>.fmu for the four FMUs from release cdylibs, each with
//! one binary per platform and the presets of `fmu/<crate>/presets/` as `resources/presets/`.
//! Run through `tools/package`, which builds the libraries first.
//!
//! ```text
//! package-fmus [--lib-dir [PLATFORM=]DIR]... [--out target/fmu] [--presets <repo>/fmu] [--ssp-out DIR] [--any-glibc]
//!              [--interface-doc docs/interface.md] [--fmu3-out target/fmu3] [--reference-out DIR]
//! ```
//!
//! PLATFORM is a folder of `packaging::PLATFORMS` (`linux64`, `win64`, `aarch64-linux`); a bare DIR
//! is linux64's. Without `--lib-dir`, every platform from the builds of `tools/package`
//! (`target/<rust target>/release`). A Linux library that needs a glibc newer than 2.17 is refused
//! unless `--any-glibc` (for local profiling copies that never leave the machine).
//!
//! With `--ssp-out`, also the SSP packages of the closed loops, `DIR/{OftcArm,FidcArm}.ssp`
//! (`robot_arm_host::ssp_package`), from the FMUs just written. With `--interface-doc FILE`, also
//! the interface page of the four FMUs (`robot_arm_host::interface_doc`). With `--fmu3-out DIR`,
//! also the FMI 3.0 packages from the same libraries (`robot_arm_host::packaging3`):
//! `DIR/{TwoLinkArm,OftcController,FidcController,TrajectoryGenerator}.fmu` and the Scheduled
//! Execution variants `DIR/{OftcControllerSE,FidcControllerSE}.fmu`. With `--reference-out DIR`,
//! also the cross-check files of the four FMUs (`robot_arm_host::reference_result`):
//! `DIR/{2.0,3.0}/<modelIdentifier>/` with `_ref.csv`, `_ref.opt` and `_in.csv`.

#![forbid(unsafe_code)]

use std::path::PathBuf;
use std::process::ExitCode;

use robot_arm_fmu::fmi::Model;
use robot_arm_fmu::models::{FidcController, OftcController, TrajectoryGenerator, TwoLinkArm};
use robot_arm_host::interface_doc;
use robot_arm_host::model_description3::Fmi3Interface;
use robot_arm_host::packaging::{MAX_GLIBC, PLATFORMS, Platform, write_fmu};
use robot_arm_host::packaging3::write_fmu3;
use robot_arm_host::reference_result::write_reference_files;
use robot_arm_host::ssp::DEFAULT_PRESET_DIR;
use robot_arm_host::ssp_package;

type LibDirs = Vec<(&'static Platform, PathBuf)>;

/// Where to write and how to check: the library folders, the presets root, the glibc floor, and
/// the output folders of FMI 2.0 and (if asked) FMI 3.0.
struct Packaging {
    lib_dirs: LibDirs,
    presets: PathBuf,
    max_glibc: Option<(u32, u32)>,
    out: PathBuf,
    fmu3_out: Option<PathBuf>,
    reference_out: Option<PathBuf>,
}

impl Packaging {
    /// The FMI 2.0 `.fmu` of `M` and, with `--fmu3-out`, each of its FMI 3.0 packages.
    fn package<M: Model>(&self, crate_name: &str) -> std::io::Result<()> {
        let libraries: Vec<(&Platform, PathBuf)> =
            self.lib_dirs.iter().map(|(p, dir)| (*p, dir.join(p.cargo_library(crate_name)))).collect();
        let presets = self.presets.join(crate_name).join("presets");
        let fmu = write_fmu::<M>(&libraries, &presets, &self.out, self.max_glibc)?;
        println!("wrote {}", fmu.display());
        if let Some(out3) = &self.fmu3_out {
            for interface in Fmi3Interface::of::<M>() {
                let fmu = write_fmu3::<M>(&libraries, &presets, out3, self.max_glibc, interface)?;
                println!("wrote {}", fmu.display());
            }
        }
        if let Some(dir) = &self.reference_out {
            for folder in write_reference_files::<M>(dir)? {
                println!("wrote {}", folder.display());
            }
        }
        Ok(())
    }

    fn package_all(&self) -> std::io::Result<()> {
        self.package::<TwoLinkArm>("two_link_arm")?;
        self.package::<OftcController>("oftc_controller")?;
        self.package::<FidcController>("fidc_controller")?;
        self.package::<TrajectoryGenerator>("trajectory_generator")
    }
}

/// The `--lib-dir [PLATFORM=]DIR` options, or every platform's default build folder.
fn lib_dirs(args: &[String]) -> Result<LibDirs, String> {
    let given: Vec<&String> = args.windows(2).filter(|w| w[0] == "--lib-dir").map(|w| &w[1]).collect();
    if given.is_empty() {
        return Ok(PLATFORMS
            .iter()
            .map(|p| (p, PathBuf::from(format!("target/{}/release", p.rust_target))))
            .collect());
    }
    let mut dirs = LibDirs::new();
    for value in given {
        let (folder, dir) = value.split_once('=').unwrap_or(("linux64", value));
        let platform = Platform::by_folder(folder).ok_or_else(|| {
            let known: Vec<&str> = PLATFORMS.iter().map(|p| p.folder).collect();
            format!("--lib-dir {value}: unknown platform {folder:?} (known: {})", known.join(", "))
        })?;
        if dirs.iter().any(|(p, _)| *p == platform) {
            return Err(format!("--lib-dir: {folder} given twice"));
        }
        dirs.push((platform, dir.into()));
    }
    // archive order: as PLATFORMS lists them, whatever the order on the command line
    dirs.sort_by_key(|(p, _)| PLATFORMS.iter().position(|q| q == *p));
    Ok(dirs)
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let arg = |flag: &str, default: &str| -> PathBuf {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
            .map_or(default, |v| v.as_str())
            .into()
    };
    let lib_dirs = match lib_dirs(&args) {
        Ok(dirs) => dirs,
        Err(e) => {
            eprintln!("package-fmus: {e}");
            return ExitCode::from(1);
        }
    };
    if let Some(i) = args.iter().position(|a| a == "--interface-doc") {
        let path = args.get(i + 1).map_or(interface_doc::INTERFACE_DOC_PATH, |p| p.as_str());
        if let Err(e) = std::fs::write(path, interface_doc::interface_doc()) {
            eprintln!("package-fmus: {path}: {e}");
            return ExitCode::FAILURE;
        }
        println!("wrote {path}");
    }
    let optional =
        |flag: &str| args.iter().position(|a| a == flag).and_then(|i| args.get(i + 1)).map(PathBuf::from);
    let packaging = Packaging {
        lib_dirs,
        presets: arg("--presets", DEFAULT_PRESET_DIR),
        max_glibc: (!args.iter().any(|a| a == "--any-glibc")).then_some(MAX_GLIBC),
        out: arg("--out", "target/fmu"),
        fmu3_out: optional("--fmu3-out"),
        reference_out: optional("--reference-out"),
    };
    let result = packaging.package_all();
    let ssp_out = optional("--ssp-out");
    let result = result.and_then(|()| match &ssp_out {
        None => Ok(()),
        Some(dir) => ssp_package::write_all(&packaging.out, &packaging.presets, dir).map(|paths| {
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
