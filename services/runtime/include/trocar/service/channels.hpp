#pragma once

// The default name of every trocar channel (docs/channels.md). A service's config holds one
// std::string per channel initialised from these; ChannelFlags (options.hpp) turns the
// --channel-prefix and the per-channel flags into the names in use, the same way in every service.

namespace trocar::channel {

inline constexpr const char* kJointState = "TROCAR_JOINT_STATE";            //!< joint_state_t
inline constexpr const char* kJointCommand = "TROCAR_JOINT_COMMAND";        //!< joint_command_t
inline constexpr const char* kIncision = "TROCAR_INCISION";                 //!< incision_t
inline constexpr const char* kToolMotion = "TROCAR_TOOL_MOTION";            //!< tool_motion_t
inline constexpr const char* kPlan = "TROCAR_PLAN";                         //!< plan_t
inline constexpr const char* kControllerRequest = "TROCAR_CONTROLLER_REQUEST";  //!< controller_request_t
inline constexpr const char* kRcmStatus = "TROCAR_RCM_STATUS";              //!< rcm_status_t
inline constexpr const char* kClearance = "TROCAR_CLEARANCE";               //!< clearance_t
inline constexpr const char* kSafety = "TROCAR_SAFETY";                     //!< safety_t
inline constexpr const char* kSafetyCommand = "TROCAR_SAFETY_COMMAND";      //!< safety_command_t
inline constexpr const char* kScenarioStatus = "TROCAR_SCENARIO_STATUS";    //!< scenario_status_t
inline constexpr const char* kHeartbeat = "TROCAR_HEARTBEAT";               //!< heartbeat_t
inline constexpr const char* kBridgeStatus = "TROCAR_BRIDGE_STATUS";        //!< bridge_status_t
inline constexpr const char* kWrench = "TROCAR_WRENCH";                     //!< wrench_t (measured, for HANDS_ON)
inline constexpr const char* kSimHand = "TROCAR_SIM_HAND";                  //!< wrench_t (the planner's simulated hand)
inline constexpr const char* kTissue = "TROCAR_TISSUE";                     //!< tissue_t (arm_sim's incision wall)
inline constexpr const char* kHandsOn = "TROCAR_HANDS_ON";                  //!< hands_on_t (controller, in HANDS_ON)
inline constexpr const char* kArmModel = "TROCAR_ARM_MODEL";                //!< arm_model_t (arm_sim or bridge, 1 Hz)

}  // namespace trocar::channel
