//! FMI 2.0 Co-Simulation FMUs of a planar 2-joint robot arm and its trajectory-tracking
//! controllers, after "Trajectory Tracking Control of Robot Based On High-Gain Observer".
//!
//! Where things are:
//! - [`dynamics`]: the arm, eq. (24), and its integrator (plain Rust, no FMI);
//! - [`control`]: sig, the high-gain observer eq. (22), OFTC eq. (23), FIDC eq. (25);
//! - [`models`]: the three FMUs as plain structs with one variable declaration each;
//! - [`fmi`]: the one generic FMI 2.0 CS layer (state machine, get/set, logging, C ABI, XML);
//! - [`packaging`]: writing the `.fmu` archives.

pub mod control;
pub mod dynamics;
pub mod fmi;
pub mod models;
