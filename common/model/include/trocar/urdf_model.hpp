#pragma once

#include <map>
#include <optional>
#include <string>
#include <utility>

#include "trocar/arm_model.hpp"
#include "trocar/types.hpp"

namespace trocar {

//! Joint settings a side file adds to or overrides in a URDF (all optional).
struct UrdfJointOverride {
  std::optional<std::pair<double, double>> limits;  //!< [lower, upper] [rad]
  std::optional<double> max_velocity;               //!< speed limit [rad/s]
};

//! What a `<name>.trocar.yaml` side file says about `<name>.urdf` (see docs/arm_models.md).
struct UrdfArmOptions {
  std::string name;                                 //!< model name (default: the URDF robot name)
  std::string base_link;                            //!< first link of the chain (default: the URDF root link)
  std::string tip_link;                             //!< tool tip link (default: the only leaf below base_link)
  Pose base = Pose::Identity();                     //!< world pose of base_link [m]
  std::map<std::string, double> link_radius;        //!< capsule radius by URDF link name [m]
  std::map<std::string, UrdfJointOverride> joints;  //!< by URDF joint name
  std::optional<double> tool_radius;                //!< tool capsule radius [m]
  std::optional<double> tool_handle;                //!< tip-to-handle distance [m]
};

//! A URDF and its side file, as `trocar model export-urdf` writes them.
struct UrdfExport {
  std::string urdf;       //!< the URDF text
  std::string side_file;  //!< the `<name>.trocar.yaml` text (tool handle, base and tip link names)
};

//! Converts the chain base_link..tip_link of a URDF exactly into a modified-DH ArmModel.
//! @throw ConfigError naming the source, the joint or link and the problem.
ArmModel parse_urdf_arm_model(const std::string& urdf_text, const UrdfArmOptions& options, const std::string& source);

//! Parses a side file's YAML text; `source` names it in messages.
//! @throw ConfigError naming the source, the field, the value and what was expected.
UrdfArmOptions parse_urdf_side_file(const std::string& yaml_text, const std::string& source);

//! `dir/name.trocar.yaml` for `dir/name.urdf`.
std::string urdf_side_file_path(const std::string& urdf_path);

//! Loads `path` (a .urdf) with its side file when one exists beside it.
//! @throw ConfigError naming the file, the joint or link and the problem.
ArmModel load_urdf_arm_model(const std::string& path);

//! The URDF (one link per DH frame, collision cylinders of the link radii, the tool as a fixed joint
//! to a `tool_tip` link) and side file of `model`; loading them back gives the same FK.
//! @throw ConfigError if the model is invalid.
UrdfExport export_urdf(const ArmModel& model);

}  // namespace trocar
