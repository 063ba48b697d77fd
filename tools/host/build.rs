//! Compiles the variadic FMI logger callback (`src/logger.c`; see `importer.rs`) with the C
//! compiler of the target (the `cc` crate: gcc on x86-64 Linux, x86_64-w64-mingw32-gcc for
//! x86_64-pc-windows-gnu, zig cc under cargo-zigbuild or aarch64-linux-gnu-gcc for aarch64).

fn main() {
    println!("cargo::rerun-if-changed=src/logger.c");
    // Windows: the linker of .cargo/config.toml (tools/package.d/mingw-gcc) leaves the link time out
    // of the PE header, so two builds of cosim.exe give the same bytes.
    cc::Build::new()
        .file("src/logger.c")
        .warnings(true)
        .extra_warnings(true)
        .compile("robot_arm_host_logger");
}
