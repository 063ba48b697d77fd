//! docs/interface.md is the committed copy of the page generated from the declarations.

#![forbid(unsafe_code)]

use robot_arm_host::interface_doc::{INTERFACE_DOC_PATH, interface_doc};

/// `UPDATE_SNAPSHOTS=1 cargo test -p robot_arm_host --test interface_doc` rewrites it.
#[test]
fn committed_interface_doc_is_current() {
    let path = format!("{}/../../{INTERFACE_DOC_PATH}", env!("CARGO_MANIFEST_DIR"));
    let generated = interface_doc();
    if std::env::var_os("UPDATE_SNAPSHOTS").is_some() {
        std::fs::write(&path, &generated).unwrap();
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == generated,
        "{path} is stale: run `UPDATE_SNAPSHOTS=1 cargo test -p robot_arm_host --test interface_doc` \
         (or tools/package)"
    );
}

#[test]
fn every_fmu_has_a_section() {
    let page = interface_doc();
    for id in ["TwoLinkArm", "OftcController", "FidcController", "TrajectoryGenerator"] {
        assert!(page.contains(&format!("\n## {id}\n")), "no section for {id}");
    }
}

#[test]
fn every_fmi3_package_has_its_capabilities() {
    let page = interface_doc();
    for (stem, interface) in [
        ("TwoLinkArm", "ModelExchange"),
        ("TwoLinkArm", "CoSimulation"),
        ("OftcController", "CoSimulation"),
        ("OftcControllerSE", "ScheduledExecution"),
        ("FidcController", "CoSimulation"),
        ("FidcControllerSE", "ScheduledExecution"),
        ("TrajectoryGenerator", "CoSimulation"),
    ] {
        assert!(
            page.contains(&format!("- **FMI 3.0 `{stem}.fmu` {interface}**: ")),
            "no {interface} line for {stem}"
        );
    }
}
