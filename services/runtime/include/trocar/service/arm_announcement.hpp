#pragma once

// The arm model as its owner announces it on TROCAR_ARM_MODEL (arm_model_t), and back: what
// trocar-arm-sim and trocar-hardware-bridge publish at 1 Hz so that `trocar view` draws the arm
// they really run, whatever arm file they were given.

#include "trocar/arm_model.hpp"
#include "trocar/arm_model_t.hpp"

namespace trocar::service {

//! How often the owner of the arm announces its model [s].
inline constexpr double kArmModelPeriod = 1.0;

//! The announcement of `model` (utime and seq 0: the node stamps them).
//! @throw ConfigError when the model has more than arm_model_t::MAX_JOINTS joints.
arm_model_t arm_model_message(const ArmModel& model);

//! The model an announcement describes (source "TROCAR_ARM_MODEL"); velocity limits are not
//! announced and come back as 1 rad/s. @throw ConfigError when check_arm_model() rejects it.
ArmModel arm_model_from_message(const arm_model_t& msg);

}  // namespace trocar::service
