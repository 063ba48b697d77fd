//! The FMUs' maths is the same on every platform: no source file of the product crate but
//! `src/math.rs` calls a transcendental `f64` method (they go to the platform's C library, whose
//! results differ by platform and CPU) or `mul_add` (mingw's `fma` is not correctly rounded).

use std::path::Path;

/// `f64` methods whose results depend on the platform (exact ones such as sqrt, abs, floor are fine;
/// `log(base)` is left out: loggers have a `log` method too, and `ln` covers what the models use).
const PLATFORM_DEPENDENT: &[&str] = &[
    "sin", "cos", "tan", "sin_cos", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh", "asinh",
    "acosh", "atanh", "exp", "exp2", "exp_m1", "ln", "log2", "log10", "ln_1p", "powf", "cbrt", "hypot",
    "mul_add", "gamma", "ln_gamma",
];

/// The calls of `name` in `code` as a method (`.name(`) or a path (`f64::name`).
fn calls(code: &str, name: &str) -> usize {
    let bytes = code.as_bytes();
    let mut count = 0;
    for (i, _) in code.match_indices(name) {
        let end = i + name.len();
        let before_dot = i > 0 && bytes[i - 1] == b'.';
        let before_path = code[..i].ends_with("f64::") || code[..i].ends_with("f32::");
        let word_end = bytes.get(end).is_none_or(|b| !(b.is_ascii_alphanumeric() || *b == b'_'));
        let call = bytes.get(end) == Some(&b'(');
        if word_end && ((before_dot && call) || before_path) {
            count += 1;
        }
    }
    count
}

fn rust_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

#[test]
fn only_src_math_calls_platform_maths() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    rust_files(&root.join("src"), &mut files);
    for dir in std::fs::read_dir(root.join("fmu")).unwrap() {
        let src = dir.unwrap().path().join("src");
        if src.is_dir() {
            rust_files(&src, &mut files);
        }
    }
    assert!(files.len() > 10, "{files:?}");
    let mut offenders = Vec::new();
    for file in files.iter().filter(|f| !f.ends_with("src/math.rs")) {
        let code = std::fs::read_to_string(file).unwrap();
        for line in code.lines().filter(|l| !l.trim_start().starts_with("//")) {
            for name in PLATFORM_DEPENDENT {
                if calls(line, name) > 0 {
                    offenders.push(format!(
                        "{}: {name}: {}",
                        file.strip_prefix(root).unwrap().display(),
                        line.trim()
                    ));
                }
            }
        }
    }
    assert!(offenders.is_empty(), "use robot_arm_fmu::math instead:\n{}", offenders.join("\n"));
}

#[test]
fn the_scan_finds_what_it_looks_for() {
    assert_eq!(calls("let (s, c) = q2.sin_cos();", "sin_cos"), 1);
    assert_eq!(calls("x.abs().powf(alpha)", "powf"), 1);
    assert_eq!(calls("[|h| h, f64::sqrt, f64::cbrt]", "cbrt"), 1);
    assert_eq!(calls("a.mul_add(b, c)", "mul_add"), 1);
    assert_eq!(calls("math::sin_cos(q2); math::exp(x); x.sinh_like()", "sin"), 0);
    assert_eq!(calls("x.sinh()", "sin"), 0);
    assert_eq!(calls("x.sinh()", "sinh"), 1);
}
