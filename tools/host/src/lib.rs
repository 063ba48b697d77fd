//! Host-side tools for the robot-arm FMUs; none of this runs inside an FMU (the product
//! crate `robot_arm_fmu` has physics, control, the models and the FMI export layer only).
//!
//! - [`importer`]: a small FMI 2.0 Co-Simulation importer (unzip, `libloading`, the C ABI of
//!   [`robot_arm_fmu::fmi::abi`]) and its FMI 3.0 sibling [`importer::fmi3`] (Co-Simulation
//!   and Scheduled Execution, arrays, clocks); the only module with `unsafe` (and `src/logger.c`);
//! - [`ssp`]: SSP 1.0 parameter sets (`.ssv`), the presets and plant scenarios committed
//!   under `fmu/<crate>/presets/`;
//! - [`model_description`]: modelDescription.xml written from a model's declaration;
//! - [`model_description3`]: the FMI 3.0 modelDescription.xml of the same declaration (arrays,
//!   Model Exchange's event indicators, Scheduled Execution's clock);
//! - [`interface_doc`]: docs/interface.md written from the declarations (`package-fmus --interface-doc`);
//! - [`packaging`]: writing the `.fmu` archives (`package-fmus`);
//! - [`packaging3`]: writing the FMI 3.0 packages from the same libraries (`package-fmus --fmu3-out`);
//! - [`reference_result`]: the reference results of the cross-check and of the FMI 3.0 packages;
//! - [`ssp_package`]: writing the SSP packages of the closed loops (`target/ssp/*.ssp`);
//! - [`system`]: the native master: reading and running any SSP of FMI 2.0 or FMI 3.0 FMUs (`cosim`),
//!   recording by connector name, the arm metrics.

pub mod importer;
pub mod interface_doc;
pub mod model_description;
pub mod model_description3;
pub mod packaging;
pub mod packaging3;
pub mod reference_result;
pub mod ssp;
pub mod ssp_package;
pub mod system;
