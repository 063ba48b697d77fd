//! Writing `.fmu` archives: modelDescription.xml and the documentation from the model's
//! declaration, the shared library, and the FMU's presets (SSP parameter sets) as
//! `resources/presets/*.ssv`.

#![forbid(unsafe_code)]

use std::fs::File;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

use zip::write::SimpleFileOptions;
use zip::{CompressionMethod, DateTime, ZipWriter};

use robot_arm_fmu::fmi::model::{Causality, Model, Start, Variability, value_reference};

use crate::model_description::model_description;
use crate::ssp::{ParameterSet, ssv_files};

/// One preset shipped in the FMU: its file name and its content.
pub struct ShippedPreset {
    pub file: String,
    pub text: String,
    pub set: ParameterSet,
}

/// The `*.ssv` files of `dir` (sorted by name), each checked to parse.
pub fn read_presets(dir: &Path) -> io::Result<Vec<ShippedPreset>> {
    let mut out = Vec::new();
    for path in ssv_files(dir)
        .map_err(|e| io::Error::new(e.kind(), format!("presets folder {}: {e}", dir.display())))?
    {
        let text = std::fs::read_to_string(&path)?;
        let set = ParameterSet::parse(&text)
            .map_err(|e| io::Error::new(io::ErrorKind::InvalidData, format!("{}: {e}", path.display())))?;
        let file = path.file_name().unwrap_or_default().to_string_lossy().into_owned();
        out.push(ShippedPreset { file, text, set });
    }
    Ok(out)
}

/// A platform an FMU ships a binary for: its folder under `binaries/`, the Rust target that builds it
/// and the file cargo writes for a cdylib crate there.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Platform {
    /// FMI 2.0 platform folder (`aarch64-linux`: FMI 2.0 names no ARM platform; FMI 2.0.4 advises the
    /// FMI 3.0 platform tuple)
    pub folder: &'static str,
    /// FMI 3.0 platform tuple `<arch>-<os>`, its folder under `binaries/` in an FMI 3.0 package
    pub fmi3_folder: &'static str,
    pub rust_target: &'static str,
    /// cargo's file name of crate `name`'s cdylib is `{prefix}{name}{suffix}`
    pub prefix: &'static str,
    pub suffix: &'static str,
    /// an ELF library linked against glibc, held to [`MAX_GLIBC`]
    pub glibc: bool,
}

impl Platform {
    /// The name cargo gives crate `crate_name`'s cdylib for this platform.
    pub fn cargo_library(&self, crate_name: &str) -> String {
        format!("{}{crate_name}{}", self.prefix, self.suffix)
    }

    /// The library's path inside the FMU.
    pub fn fmu_entry(&self, model_identifier: &str) -> String {
        format!("binaries/{}/{model_identifier}{}", self.folder, self.suffix)
    }

    /// The library's path inside an FMI 3.0 package.
    pub fn fmu3_entry(&self, model_identifier: &str) -> String {
        format!("binaries/{}/{model_identifier}{}", self.fmi3_folder, self.suffix)
    }

    pub fn by_folder(folder: &str) -> Option<&'static Platform> {
        PLATFORMS.iter().find(|p| p.folder == folder)
    }
}

/// Every platform `tools/package` builds, in the order the archive lists them.
pub const PLATFORMS: [Platform; 3] = [
    Platform {
        folder: "linux64",
        fmi3_folder: "x86_64-linux",
        rust_target: "x86_64-unknown-linux-gnu",
        prefix: "lib",
        suffix: ".so",
        glibc: true,
    },
    Platform {
        folder: "win64",
        fmi3_folder: "x86_64-windows",
        rust_target: "x86_64-pc-windows-gnu",
        prefix: "",
        suffix: ".dll",
        glibc: false,
    },
    Platform {
        folder: "aarch64-linux",
        fmi3_folder: "aarch64-linux",
        rust_target: "aarch64-unknown-linux-gnu",
        prefix: "lib",
        suffix: ".so",
        glibc: true,
    },
];

/// The glibc baseline users need (manylinux2014): what `tools/package` builds against.
pub const MAX_GLIBC: (u32, u32) = (2, 17);

/// The newest `GLIBC_x.y` symbol version a shared library names (its dynamic string table
/// holds one string per version it needs), or None if it names none.
pub fn newest_glibc(library: &[u8]) -> Option<(u32, u32)> {
    let tag = b"GLIBC_";
    let mut newest = None;
    for i in 0..library.len().saturating_sub(tag.len()) {
        if &library[i..i + tag.len()] != tag {
            continue;
        }
        let rest = &library[i + tag.len()..];
        let end = rest.iter().position(|&b| !(b.is_ascii_digit() || b == b'.')).unwrap_or(rest.len());
        let mut parts = std::str::from_utf8(&rest[..end]).unwrap_or("").split('.').map(|x| x.parse::<u32>());
        if let (Some(Ok(major)), Some(Ok(minor))) = (parts.next(), parts.next()) {
            newest = newest.max(Some((major, minor)));
        }
    }
    newest
}

/// Each platform's library, read and held to `max_glibc` (`None`: any), as the archive entry
/// `entry(platform)`.
pub(crate) fn read_libraries(
    libraries: &[(&Platform, PathBuf)],
    max_glibc: Option<(u32, u32)>,
    entry: impl Fn(&Platform) -> String,
) -> io::Result<Vec<(String, Vec<u8>)>> {
    let mut binaries = Vec::new();
    for (platform, shared_library) in libraries {
        let library = std::fs::read(shared_library)
            .map_err(|e| io::Error::new(e.kind(), format!("{}: {e}", shared_library.display())))?;
        if let (true, Some(max), Some(needs)) = (platform.glibc, max_glibc, newest_glibc(&library)) {
            if needs > max {
                return Err(io::Error::other(format!(
                    "{} needs glibc {}.{}, newer than the {}.{} baseline users have: build it with tools/package (cargo zigbuild --target {}.2.17)",
                    shared_library.display(),
                    needs.0,
                    needs.1,
                    max.0,
                    max.1,
                    platform.rust_target
                )));
            }
        }
        binaries.push((entry(platform), library));
    }
    Ok(binaries)
}

/// Writes the entries, in order, to the zip archive `path`. Entries carry a fixed date and
/// mode so that the same build gives the same archive.
pub(crate) fn write_archive(path: &Path, entries: Vec<(String, Vec<u8>)>) -> io::Result<()> {
    let mut zip = ZipWriter::new(File::create(path)?);
    let options = SimpleFileOptions::default()
        .compression_method(CompressionMethod::Deflated)
        .last_modified_time(DateTime::default())
        .unix_permissions(0o644);
    for (name, bytes) in entries {
        zip.start_file(name, options).map_err(io::Error::other)?;
        zip.write_all(&bytes)?;
    }
    zip.finish().map_err(io::Error::other)?;
    Ok(())
}

/// Writes `<out_dir>/<modelIdentifier>.fmu` with one shared library per platform (`libraries`,
/// in archive order) and the `*.ssv` files of `presets_dir` as `resources/presets/`. Entries carry
/// a fixed date so that the same build gives the same archive. `max_glibc`: refuse an ELF library
/// that needs a newer glibc (a host build instead of the baseline build), `None` to accept any
/// (local profiling).
pub fn write_fmu<M: Model>(
    libraries: &[(&Platform, PathBuf)],
    presets_dir: &Path,
    out_dir: &Path,
    max_glibc: Option<(u32, u32)>,
) -> io::Result<PathBuf> {
    if libraries.is_empty() {
        return Err(io::Error::other(format!("{}: no platform library given", M::MODEL_IDENTIFIER)));
    }
    let binaries = read_libraries(libraries, max_glibc, |p| p.fmu_entry(M::MODEL_IDENTIFIER))?;
    let folders: Vec<&str> = libraries.iter().map(|(p, _)| p.folder).collect();
    std::fs::create_dir_all(out_dir)?;
    let path = out_dir.join(format!("{}.fmu", M::MODEL_IDENTIFIER));
    let presets = read_presets(presets_dir)?;
    let mut entries: Vec<(String, Vec<u8>)> =
        vec![("modelDescription.xml".into(), model_description::<M>().into_bytes())];
    entries.extend(binaries);
    entries.push(("documentation/index.html".into(), documentation::<M>(&presets, &folders).into_bytes()));
    for p in &presets {
        entries.push((format!("resources/presets/{}", p.file), p.text.clone().into_bytes()));
    }
    write_archive(&path, entries)?;
    Ok(path)
}

pub(crate) fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// The presets section of documentation/index.html; `before` is the call the parameters are set
/// before, `note` a sentence on how element names map (empty for FMI 2.0).
pub(crate) fn presets_html(presets: &[ShippedPreset], before: &str, note: &str) -> String {
    if presets.is_empty() {
        return String::new();
    }
    let mut html = format!(
        "<h2>Presets</h2>\n<p>SSP 1.0 parameter sets shipped in <code>resources/presets/</code>; an importer that \
         reads SSP (or any script) applies one by setting its parameters, in order, before \
         <code>{before}</code>.{note}</p>\n\
         <table><tr><th>file</th><th>name</th><th>description</th><th>parameters</th></tr>\n",
    );
    for p in presets {
        let params: Vec<String> = p
            .set
            .parameters
            .iter()
            .map(|x| format!("<code>{}</code>&nbsp;=&nbsp;{}", escape(&x.name), x.value))
            .collect();
        html.push_str(&format!(
            "<tr><td><code>resources/presets/{}</code></td><td><code>{}</code></td><td>{}</td><td>{}</td></tr>\n",
            escape(&p.file),
            escape(&p.set.name),
            escape(&p.set.description),
            params.join(", ")
        ));
    }
    html.push_str("</table>\n");
    html
}

/// documentation/index.html: the model's equations, the common sampling semantics, the
/// variable table of the declaration and the shipped presets.
pub fn documentation<M: Model>(presets: &[ShippedPreset], platforms: &[&str]) -> String {
    let mut rows = String::new();
    for (i, v) in M::VARIABLES.iter().enumerate() {
        let kind = v.base_type().name();
        let start = match v.start {
            Some(Start::Real(x)) => format!("{x:?}"),
            Some(Start::Integer(i)) => i.to_string(),
            Some(Start::Boolean(b)) => b.to_string(),
            None => "(calculated)".into(),
        };
        let causality = match (v.causality, v.variability) {
            (Causality::Parameter, Variability::Tunable) => "parameter (tunable)",
            (Causality::Parameter, _) => "parameter (fixed)",
            (Causality::Input, _) => "input",
            (Causality::Output, _) => "output",
            (Causality::Local, _) => "local (state derivative, Model Exchange)",
        };
        rows.push_str(&format!(
            "<tr><td><code>{}</code></td><td>{}</td><td>{kind}</td><td>{causality}</td><td>{}</td><td>{start}</td><td>{}</td></tr>\n",
            escape(v.name),
            value_reference(M::VARIABLES, i),
            v.unit.map_or("", |u| u.name()),
            escape(v.description),
        ));
    }
    format!(
        r#"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{id}</title>
<style>body{{font-family:sans-serif;max-width:60em;margin:2em auto;line-height:1.45}}
table{{border-collapse:collapse}}td,th{{border:1px solid #bbb;padding:.2em .5em;text-align:left;vertical-align:top}}
code{{background:#f4f4f4}}</style></head><body>
<h1>{id}</h1>
<p>{description}. FMI 2.0 Co-Simulation, binaries for {platform} (the same results bit for bit on each), generated by robot_arm_fmu {version}.</p>
{model}
<h2>Sampling semantics</h2>
<ul>
<li>A controller's <code>fmi2DoStep(t, h)</code> samples its inputs as set for time t, computes &tau;(t), holds it
over [t, t+h] and, after the step, outputs that held &tau; (and, for OftcController, the observer's estimate at t+h,
integrated across the step with the sampled q and the held &tau;). In Initialization Mode &tau;(t0) is computed from
the inputs set there (ModelStructure/InitialUnknowns lists those dependencies). After initialization no output depends
on an input set at the same communication point (<code>dependencies=""</code>): there is no algebraic loop.</li>
<li>The plant integrates [t, t+h] with &tau; held and the disturbance evaluated in continuous time and outputs its
state at t+h.</li>
<li>Stepping the controller first and then the plant at each communication point (Gauss&ndash;Seidel) is an exact
sampled-data loop with no delay. A Jacobi master (both FMUs step with the other's previous outputs) adds one step of
delay.</li>
<li>The loops are stiff through the held torque: use communication steps of about 50&nbsp;&micro;s (FIDC) to
100&nbsp;&micro;s (OFTC, laws 0 and 1) or smaller; at 1&nbsp;ms those loops go unstable. OftcController's law 2 (preset <code>sampled_1ms</code>) is designed for 1&nbsp;ms steps.</li>
<li>A step whose result would be non-finite or absurd returns <code>fmi2Error</code> with the reason in the log and
leaves the outputs of the last good step in place.</li>
</ul>
<h2>FMI behaviour</h2>
<ul>
<li>Calls in a state the FMI 2.0 state machine does not allow return <code>fmi2Error</code> with a logged reason,
except that inputs may also be set in Instantiated, and <code>fmi2GetReal</code> right after <code>fmi2SetReal</code>
returns the values of the last step.</li>
<li>Values that are not finite or lie outside a variable's <code>min</code>/<code>max</code>, unknown value references
and NULL arrays are rejected with <code>fmi2Error</code>; a rejected call changes nothing.</li>
<li>Log categories: <code>logEvents</code>, <code>logStatusWarning</code>, <code>logStatusError</code>,
<code>logAll</code>. Errors are logged unless switched off with <code>fmi2SetDebugLogging</code>.</li>
</ul>
<h2>Variables</h2>
<table><tr><th>name</th><th>value reference</th><th>type</th><th>causality</th><th>unit</th><th>start</th><th>description</th></tr>
{rows}</table>
{presets}</body></html>
"#,
        id = M::MODEL_IDENTIFIER,
        description = escape(M::DESCRIPTION),
        platform = platforms.iter().map(|p| format!("<code>{p}</code>")).collect::<Vec<_>>().join(", "),
        version = env!("CARGO_PKG_VERSION"),
        model = M::DOCUMENTATION_HTML,
        presets = presets_html(presets, "fmi2EnterInitializationMode", ""),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use robot_arm_fmu::models::OftcController;
    use std::io::Read;

    #[test]
    fn the_fmu_ships_its_presets() {
        let dir = std::env::temp_dir().join(format!("robot-arm-host-packaging-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let lib = dir.join("libfake.so");
        std::fs::write(&lib, b"not a library").unwrap();
        let presets = Path::new(crate::ssp::DEFAULT_PRESET_DIR).join("oftc_controller/presets");
        let dll = dir.join("fake.dll");
        std::fs::write(&dll, b"not a DLL either").unwrap();
        let libraries = [(&PLATFORMS[0], lib.clone()), (&PLATFORMS[1], dll)];
        let fmu = write_fmu::<OftcController>(&libraries, &presets, &dir, Some(MAX_GLIBC)).unwrap();
        let mut zip = zip::ZipArchive::new(File::open(&fmu).unwrap()).unwrap();
        let names: Vec<String> = zip.file_names().map(|n| n.unwrap().into_owned()).collect();
        for f in ["beyond", "extended", "observer_friction", "paper", "tuned"] {
            let entry = format!("resources/presets/{f}.ssv");
            assert!(names.contains(&entry), "{entry} missing from {names:?}");
            let mut shipped = String::new();
            zip.by_name(&entry).unwrap().read_to_string(&mut shipped).unwrap();
            assert_eq!(shipped, std::fs::read_to_string(presets.join(format!("{f}.ssv"))).unwrap());
        }
        assert!(names.contains(&"binaries/linux64/OftcController.so".to_string()), "{names:?}");
        assert!(names.contains(&"binaries/win64/OftcController.dll".to_string()), "{names:?}");
        assert!(!names.iter().any(|n| n.starts_with("binaries/aarch64-linux")), "{names:?}");
        let mut html = String::new();
        zip.by_name("documentation/index.html").unwrap().read_to_string(&mut html).unwrap();
        assert!(html.contains("<code>resources/presets/paper.ssv</code></td><td><code>oftc</code>"));
        assert!(html.contains("binaries for <code>linux64</code>, <code>win64</code>"), "{html}");
        assert!(write_fmu::<OftcController>(&libraries, &dir.join("nope"), &dir, Some(MAX_GLIBC)).is_err());
        assert!(write_fmu::<OftcController>(&[], &presets, &dir, Some(MAX_GLIBC)).is_err());
        drop(zip); // Windows removes no folder with a file still open in it
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_library_above_the_glibc_baseline_is_refused() {
        assert_eq!(newest_glibc(b"\0GLIBC_2.2.5\0GLIBC_2.14\0GLIBC_PRIVATE\0"), Some((2, 14)));
        assert_eq!(newest_glibc(b"no versions"), None);
        let dir = std::env::temp_dir().join(format!("robot-arm-host-glibc-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let lib = dir.join("libnew.so");
        std::fs::write(&lib, b"\0GLIBC_2.2.5\0GLIBC_2.33\0").unwrap();
        let presets = Path::new(crate::ssp::DEFAULT_PRESET_DIR).join("oftc_controller/presets");
        for platform in PLATFORMS.iter().filter(|p| p.glibc) {
            let refused =
                write_fmu::<OftcController>(&[(platform, lib.clone())], &presets, &dir, Some(MAX_GLIBC))
                    .unwrap_err();
            assert!(refused.to_string().contains("needs glibc 2.33"), "{refused}");
            assert!(refused.to_string().contains(platform.rust_target), "{refused}");
        }
        // a DLL does not link glibc: the strings mean nothing there
        assert!(
            write_fmu::<OftcController>(&[(&PLATFORMS[1], lib.clone())], &presets, &dir, Some(MAX_GLIBC))
                .is_ok()
        );
        assert!(write_fmu::<OftcController>(&[(&PLATFORMS[0], lib.clone())], &presets, &dir, None).is_ok()); // local profiling copies
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
