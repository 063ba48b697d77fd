//! An `.ssp` unzipped into a temporary folder, every entry name checked ("zip slip").

use std::io::Read;
use std::path::{Component as PathPart, Path, PathBuf};

use crate::ssp::ParameterSet;

/// An unzipped `.ssp`; the folder is removed on drop.
pub struct Archive {
    pub dir: PathBuf,
}

impl Drop for Archive {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn temp_dir() -> std::io::Result<PathBuf> {
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    loop {
        let n = COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("robot-arm-ssp-{}-{n}", std::process::id()));
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    }
}

/// A relative path that stays inside its base (no `..`, not absolute, no URI scheme).
fn contained(name: &str) -> Option<PathBuf> {
    if name.contains(':') || name.contains('\\') {
        return None;
    }
    let p = Path::new(name);
    let mut out = PathBuf::new();
    for part in p.components() {
        match part {
            PathPart::Normal(x) => out.push(x),
            PathPart::CurDir => {}
            _ => return None,
        }
    }
    (!out.as_os_str().is_empty()).then_some(out)
}

impl Archive {
    /// Unzips `path` (checking every entry name) into a new temporary folder.
    pub fn open(path: &Path) -> Result<Archive, String> {
        let what = path.display();
        let file = std::fs::File::open(path).map_err(|e| format!("{what}: {e}"))?;
        let mut zip = zip::ZipArchive::new(file)
            .map_err(|e| format!("{what}: not a readable zip archive (truncated or corrupt?): {e}"))?;
        let archive = Archive { dir: temp_dir().map_err(|e| format!("temporary folder: {e}"))? };
        for i in 0..zip.len() {
            let mut entry = zip
                .by_index(i)
                .map_err(|e| format!("{what}: entry {i}: {e} (truncated or corrupt archive?)"))?;
            let name = entry.name().map_err(|e| format!("{what}: entry {i}: {e}"))?.into_owned();
            let rel = contained(&name).ok_or_else(|| format!("{what}: entry {name:?} would be written outside the archive's folder (zip slip); refusing it"))?;
            let target = archive.dir.join(&rel);
            if entry.is_dir() {
                std::fs::create_dir_all(&target).map_err(|e| format!("{}: {e}", target.display()))?;
                continue;
            }
            if let Some(parent) = target.parent() {
                std::fs::create_dir_all(parent).map_err(|e| format!("{}: {e}", parent.display()))?;
            }
            let mut out = std::fs::File::create(&target).map_err(|e| format!("{}: {e}", target.display()))?;
            std::io::copy(&mut entry, &mut out)
                .map_err(|e| format!("{what}: entry {name:?}: {e} (truncated or corrupt archive?)"))?;
        }
        Ok(archive)
    }

    pub fn ssd(&self) -> Result<super::ssd::Ssd, String> {
        let p = self.dir.join("SystemStructure.ssd");
        let xml =
            std::fs::read_to_string(&p).map_err(|e| format!("SystemStructure.ssd: {e} (not an SSP?)"))?;
        super::ssd::Ssd::parse(&xml)
    }

    /// A file named by the `.ssd` (`source` attributes), inside the archive.
    pub fn file(&self, source: &str, what: &str) -> Result<PathBuf, String> {
        let rel = contained(source)
            .ok_or_else(|| format!("{what}: source {source:?} is not a path inside the SSP"))?;
        let p = self.dir.join(rel);
        if !p.is_file() {
            return Err(format!("{what}: {source} is not in the SSP"));
        }
        Ok(p)
    }

    /// Every `.ssv` in the archive, parsed (file, set).
    pub fn parameter_sets(&self) -> Result<Vec<(String, ParameterSet)>, String> {
        let mut out = Vec::new();
        let mut dirs = vec![self.dir.clone()];
        while let Some(d) = dirs.pop() {
            let mut entries: Vec<PathBuf> = std::fs::read_dir(&d)
                .map_err(|e| e.to_string())?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .collect();
            entries.sort();
            for p in entries {
                if p.is_dir() {
                    dirs.push(p);
                } else if p.extension().is_some_and(|x| x == "ssv") {
                    let rel = p.strip_prefix(&self.dir).unwrap_or(&p).display().to_string();
                    let text = std::fs::read_to_string(&p).map_err(|e| format!("{rel}: {e}"))?;
                    out.push((rel.clone(), ParameterSet::parse(&text).map_err(|e| format!("{rel}: {e}"))?));
                }
            }
        }
        out.sort_by(|a, b| a.0.cmp(&b.0));
        Ok(out)
    }
}

/// The parameter sets of an `.ssp` (entry name, set), read from the zip without unzipping it.
pub fn parameter_sets_in(path: &Path) -> Result<Vec<(String, ParameterSet)>, String> {
    let what = path.display();
    let file = std::fs::File::open(path).map_err(|e| format!("{what}: {e}"))?;
    let mut zip =
        zip::ZipArchive::new(file).map_err(|e| format!("{what}: not a readable zip archive: {e}"))?;
    let mut out = Vec::new();
    for i in 0..zip.len() {
        let mut entry = zip.by_index(i).map_err(|e| format!("{what}: entry {i}: {e}"))?;
        let name = entry.name().map_err(|e| format!("{what}: entry {i}: {e}"))?.into_owned();
        if !name.ends_with(".ssv") {
            continue;
        }
        let mut text = String::new();
        entry.read_to_string(&mut text).map_err(|e| format!("{what}: {name}: {e}"))?;
        out.push((name.clone(), ParameterSet::parse(&text).map_err(|e| format!("{what}: {name}: {e}"))?));
    }
    out.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_stay_inside() {
        assert_eq!(contained("resources/a.fmu"), Some(PathBuf::from("resources/a.fmu")));
        assert_eq!(contained("./resources/a.fmu"), Some(PathBuf::from("resources/a.fmu")));
        for bad in ["../x", "resources/../../x", "/etc/passwd", "file:///etc/passwd", "a\\..\\b", ""] {
            assert_eq!(contained(bad), None, "{bad}");
        }
    }
}
