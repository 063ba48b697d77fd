//! Compiles the variadic FMI logger callback (`src/logger.c`; see `importer.rs`) with the C
//! compiler of the target (the `cc` crate: gcc on x86-64 Linux, x86_64-w64-mingw32-gcc for
//! x86_64-pc-windows-gnu, zig cc under cargo-zigbuild or aarch64-linux-gnu-gcc for aarch64).

fn main() {
    println!("cargo::rerun-if-changed=src/logger.c");
    let os = std::env::var("CARGO_CFG_TARGET_OS").unwrap_or_default();
    let env = std::env::var("CARGO_CFG_TARGET_ENV").unwrap_or_default();
    if os == "windows" && env == "gnu" {
        // GNU ld writes the link time into the PE header (TimeDateStamp); without it two
        // builds of cosim.exe give the same bytes.
        println!("cargo::rustc-link-arg-bins=-Wl,--no-insert-timestamp");
    }
    cc::Build::new().file("src/logger.c").warnings(true).extra_warnings(true).compile("robot_arm_host_logger");
}
