//! FMI 2.0 Co-Simulation FMUs of a planar 2-joint robot arm and its trajectory-tracking
//! controllers, after "Trajectory Tracking Control of Robot Based On High-Gain Observer".
//!
//! Where things are:
//! - [`dynamics`]: the arm, eq. (24), and its integrator (plain Rust, no FMI);
//! - [`control`]: sig, the high-gain observer eq. (22), OFTC eq. (23), FIDC eq. (25);
//! - [`models`]: the three FMUs as plain structs with one variable declaration each;
//! - [`math`]: sin, exp, pow… from the `libm` crate, the same bits on every platform;
//! - [`fmi`]: the one generic FMI 2.0 CS layer (state machine, get/set, logging, C ABI).
//!
//! Nothing here is host-side: modelDescription.xml, the `.fmu` archives, the importer and the
//! native runner are in `tools/host` (crate `robot_arm_host`).

// No `unsafe` but in the C ABI (`fmi::ffi`); each `unsafe` block there states its invariant
// in a `// SAFETY:` comment.
#![deny(unsafe_code)]

pub mod control;
pub mod dynamics;
pub mod fmi;
pub mod math;
pub mod models;
