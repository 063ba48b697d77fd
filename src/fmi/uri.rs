//! `fmuResourceLocation`: an RFC 3986 `file` URI of the unzipped `resources/` folder.
//!
//! Forms seen from real importers (all accepted): `file:///abs/resources`,
//! `file:///abs/resources/`, `file:/abs/resources`, `file://localhost/abs/resources`,
//! `file:////abs/resources` (four slashes), with percent-encoding (`%20`).

use std::path::PathBuf;

/// The local folder a resource URI names, or why it names none.
pub fn resource_path(uri: &str) -> Result<PathBuf, String> {
    let Some(scheme_end) = uri.find(':') else {
        return Err(format!("\"{uri}\" is not a URI (no scheme)"));
    };
    let (scheme, rest) = (&uri[..scheme_end], &uri[scheme_end + 1..]);
    if !scheme.eq_ignore_ascii_case("file") {
        return Err(format!("scheme \"{scheme}\" is not supported (only file:)"));
    }
    let path = if let Some(after) = rest.strip_prefix("//") {
        // An authority follows: empty or "localhost" is this machine.
        let slash = after.find('/').unwrap_or(after.len());
        let authority = &after[..slash];
        if !(authority.is_empty() || authority.eq_ignore_ascii_case("localhost")) {
            return Err(format!("remote host \"{authority}\" is not supported"));
        }
        &after[slash..]
    } else {
        rest
    };
    if !path.starts_with('/') {
        return Err(format!("\"{uri}\" has no absolute path"));
    }
    let decoded = percent_decode(path)?;
    // Collapse repeated slashes ("file:////abs" gives "//abs") and drop a trailing one.
    let mut normal = String::with_capacity(decoded.len());
    for part in decoded.split('/').filter(|p| !p.is_empty()) {
        normal.push('/');
        normal.push_str(part);
    }
    if normal.is_empty() {
        normal.push('/');
    }
    Ok(PathBuf::from(normal))
}

fn percent_decode(s: &str) -> Result<String, String> {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = bytes.get(i + 1..i + 3).and_then(|h| std::str::from_utf8(h).ok());
            let byte = hex.and_then(|h| u8::from_str_radix(h, 16).ok());
            out.push(byte.ok_or_else(|| format!("bad percent-encoding in \"{s}\""))?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    String::from_utf8(out).map_err(|_| format!("\"{s}\" does not decode to UTF-8"))
}

#[cfg(test)]
mod tests {
    use super::resource_path;
    use std::path::Path;

    #[test]
    fn every_form_importers_pass() {
        let expected = Path::new("/tmp/my fmu/resources");
        for uri in [
            "file:///tmp/my%20fmu/resources",
            "file:///tmp/my%20fmu/resources/",
            "file:/tmp/my%20fmu/resources",
            "file://localhost/tmp/my%20fmu/resources",
            "file:////tmp/my%20fmu/resources",
            "FILE:///tmp/my fmu/resources",
        ] {
            assert_eq!(resource_path(uri).unwrap(), expected, "{uri}");
        }
    }

    #[test]
    fn rejects_what_is_not_a_local_file() {
        for uri in ["http://x/resources", "file://server/share", "resources", "file:rel/path", "file:///a%2"]
        {
            assert!(resource_path(uri).is_err(), "{uri}");
        }
    }
}
