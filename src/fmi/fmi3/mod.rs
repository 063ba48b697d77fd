//! FMI 3.0 beside FMI 2.0: the same models and the same plain-Rust instance, another C ABI.
//!
//! - [`variables`]: the FMI 3.0 view of a declaration (arrays, value references).

pub mod variables;
