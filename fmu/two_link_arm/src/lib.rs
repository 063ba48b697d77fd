//! The TwoLinkArm FMU: all of it is in `robot_arm_fmu`; this crate only exports the C ABI.
robot_arm_fmu::export_fmi2!(robot_arm_fmu::models::TwoLinkArm, model_exchange);
