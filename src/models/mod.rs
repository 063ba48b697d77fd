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

pub(crate) use crate::dynamics::nonfinite;
