//! Compiles the Callgrind client requests (`src/valgrind.c`) against Valgrind's header.

fn main() {
    println!("cargo::rerun-if-changed=src/valgrind.c");
    let mut build = cc::Build::new();
    build.file("src/valgrind.c").warnings(true);
    // the header the client-request macros come from (Debian: package valgrind)
    if has_callgrind_h(&build) {
        build.define("FMU_BENCH_HAVE_CALLGRIND_H", None);
    } else {
        println!(
            "cargo::warning=<valgrind/callgrind.h> not found: fmu_bench --callgrind is unavailable (install valgrind)"
        );
    }
    build.compile("fmu_bench_valgrind");
}

/// Whether the C compiler finds `<valgrind/callgrind.h>`.
fn has_callgrind_h(build: &cc::Build) -> bool {
    use std::io::Write;
    let Ok(compiler) = build.try_get_compiler() else { return false };
    let mut cmd = compiler.to_command();
    cmd.args(["-E", "-x", "c", "-", "-o"]).arg(if cfg!(windows) { "NUL" } else { "/dev/null" });
    cmd.stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null());
    let Ok(mut child) = cmd.spawn() else { return false };
    if let Some(mut stdin) = child.stdin.take() {
        let _ = stdin.write_all(b"#include <valgrind/callgrind.h>\n");
    }
    child.wait().is_ok_and(|s| s.success())
}
