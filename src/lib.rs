//! FMI 2.0 Co-Simulation FMUs of a planar 2-joint robot arm and its trajectory-tracking
//! controllers, after "Trajectory Tracking Control of Robot Based On High-Gain Observer".
//!
//! Where things are:
//! - [`dynamics`]: the arm, eq. (24), and its integrator (plain Rust, no FMI);
//! - [`control`]: sig, the high-gain observer eq. (22), OFTC eq. (23), FIDC eq. (25);
//! - [`models`]: the three FMUs as plain structs with one variable declaration each;
//! - [`fmi`]: the one generic FMI 2.0 CS layer (state machine, get/set, logging, C ABI, XML);
//! - [`packaging`]: writing the `.fmu` archives.

// No `unsafe` but in the C ABI (`fmi::ffi`) and the test importer (`importer`); each
// `unsafe` block there states its invariant in a `// SAFETY:` comment.
#![deny(unsafe_code)]

pub mod control;
pub mod dynamics;
pub mod fmi;
#[allow(unsafe_code)]
pub mod importer;
pub mod models;
pub mod packaging;
