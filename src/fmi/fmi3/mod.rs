//! FMI 3.0 beside FMI 2.0: the same models and the same plain-Rust instance, another C ABI.
//!
//! - [`variables`]: the FMI 3.0 view of a declaration (arrays, value references);
//! - [`function`]: the FMI 3.0 functions (names, interfaces, allowed states);
//! - [`abi`]: the FMI 3.0 C types, shared with host-side importers;
//! - [`ffi`]: the C ABI that [`export_fmi3!`](crate::export_fmi3) exports.

pub mod abi;
#[allow(unsafe_code)]
pub mod ffi;
pub mod function;
pub mod variables;
