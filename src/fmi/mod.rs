//! The one generic FMI 2.0 Co-Simulation layer shared by all FMUs.
//!
//! - [`abi`]: the C types of the FMI 2.0 API, shared with host-side importers;
//! - [`model`]: what a model declares (variables, units, start values) — no C, no states;
//! - [`instance`]: the state machine, get/set dispatch and logging of one instance;
//! - [`ffi`]: the C ABI — the 34 exported functions via [`export_fmi2!`](crate::export_fmi2),
//!   the logger callback, panic containment; the only place with `unsafe`;
//! - [`fmu_state`]: FMU-state snapshots and their serialized byte format;
//! - [`xml`]: modelDescription.xml written from the declaration;
//! - [`uri`]: the resource-location URIs importers pass.

pub mod abi;
pub mod ffi;
pub mod fmu_state;
pub mod instance;
pub mod model;
pub mod status;
pub mod uri;

pub use model::{Causality, Model, Unit, Variability, Variable};
pub use instance::LOG_CATEGORIES;
pub use status::Status;
