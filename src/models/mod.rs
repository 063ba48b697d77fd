//! The three FMUs as plain models: state, equations, and one variable declaration each.
//! They know nothing about FMI states or C; [`crate::fmi`] does the rest.

pub mod fidc_controller;
pub mod oftc_controller;
pub mod trajectory_generator;
pub mod two_link_arm;
mod two_link_arm_me;

pub use fidc_controller::FidcController;
pub use oftc_controller::OftcController;
pub use trajectory_generator::TrajectoryGenerator;
pub use two_link_arm::TwoLinkArm;

use crate::dynamics::Vec2;

/// Err naming the first non-finite component of `value`.
pub(crate) fn nonfinite(name: &str, value: &Vec2) -> Result<(), String> {
    match value.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(i) => Err(format!("{name}[{}] = {} is not finite (the closed loop diverged)", i + 1, value[i])),
    }
}
