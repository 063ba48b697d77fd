//! The OftcController FMU: all of it is in `robot_arm_fmu`; this crate only exports the C ABIs of FMI 2.0 and FMI 3.0 (one binary serves both packages).
robot_arm_fmu::export_fmi2!(robot_arm_fmu::models::OftcController);
robot_arm_fmu::export_fmi3!(robot_arm_fmu::models::OftcController);
