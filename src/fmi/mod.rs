//! The one generic FMI layer shared by all FMUs: FMI 2.0, and FMI 3.0 ([`fmi3`]) on the same
//! plain-Rust instance and state machine.
//!
//! Imports run one way, from the C ABI down to the leaves:
//!
//! - [`ffi`]: the C ABI — the 34 exported functions via [`export_fmi2!`](crate::export_fmi2),
//!   the logger callback, the FMU-state handles, panic containment; the only place with
//!   `unsafe`; imported by nothing here;
//! - [`instance`]: the state machine, get/set dispatch and logging of one instance, plain
//!   Rust (its logger is a closure), so Rust tests drive it directly;
//! - [`fmu_state`]: FMU-state snapshots and their serialized byte format;
//! - [`fmi3`]: FMI 3.0's C ABI ([`export_fmi3!`](crate::export_fmi3)), its function table and
//!   its view of the declaration (arrays, value references);
//! - leaves: [`function`] (the FMI functions: names, interfaces, allowed states),
//!   [`model`] (what a model declares — no C, no states), [`status`] (fmi2Status,
//!   fmi2StatusKind, the FMI states), [`abi`] (the C types, shared with host-side importers),
//!   [`uri`] (the resource-location URIs importers pass).

pub mod abi;
#[allow(unsafe_code)]
pub mod ffi;
pub mod fmi3;
pub mod fmu_state;
pub mod function;
pub mod instance;
pub mod model;
pub mod status;
pub mod uri;

pub use instance::LOG_CATEGORIES;
pub use model::{Causality, Model, Unit, Variability, Variable};
pub use status::Status;
