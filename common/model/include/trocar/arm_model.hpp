#pragma once

#include <string>
#include <vector>

#include "trocar/types.hpp"

namespace trocar {

//! Which Denavit–Hartenberg convention a model's table is written in.
enum class DhConvention {
  kStandard,  //!< A_i = Rz(θ_i) Tz(d_i) Tx(a_i) Rx(α_i); a, α of row i belong to link i
  kModified,  //!< Craig: A_i = Rx(α_{i-1}) Tx(a_{i-1}) Rz(θ_i) Tz(d_i); row i holds a_{i-1}, α_{i-1}
};

//! One revolute joint and the link it moves, in SI units.
struct JointModel {
  double a = 0.0;             //!< link length [m] (a_i, or a_{i-1} in modified DH)
  double alpha = 0.0;         //!< link twist [rad] (α_i, or α_{i-1} in modified DH)
  double d = 0.0;             //!< link offset [m]
  double theta_offset = 0.0;  //!< added to the joint angle: θ_i = q_i + offset [rad]
  double q_min = 0.0;         //!< lower position limit [rad]
  double q_max = 0.0;         //!< upper position limit [rad]
  double max_velocity = 1.0;  //!< speed limit [rad/s]
  double link_radius = 0.0;   //!< radius of the capsule around this link [m]
};

//! A serial arm of revolute joints holding a straight tool along the last frame's z axis.
struct ArmModel {
  std::string name;                                  //!< human-readable name
  std::string source;                                //!< file it was loaded from, for messages
  DhConvention convention = DhConvention::kStandard; //!< how the DH table is to be read
  std::vector<JointModel> joints;                    //!< joints 1..n, base to tool
  Pose base = Pose::Identity();                      //!< base frame in the world [m]
  double tool_length = 0.0;  //!< tool tip distance beyond the last frame along its z [m]
  double tool_radius = 0.0;  //!< radius of the tool capsule [m]
  //! Distance from the tool tip back along the tool axis to the handle, where the hand holds the
  //! tool and a wrist force/torque sensor sits (`tool.handle`; default tool_length) [m].
  double tool_handle = 0.0;

  //! Number of joints.
  int dof() const { return static_cast<int>(joints.size()); }
  //! Lower joint limits [rad].
  JointVector lower_limits() const;
  //! Upper joint limits [rad].
  JointVector upper_limits() const;
  //! Mid-range of every joint [rad].
  JointVector mid_range() const;
  //! Joint speed limits [rad/s].
  JointVector velocity_limits() const;
  //! True when every q_i is finite and within [q_min, q_max] (tolerance [rad]).
  bool within_limits(const JointVector& q, double tolerance = 0.0) const;

  //! Checks the model: 1..kMaxJoints joints, finite values, q_min < q_max, radii and speeds ≥ 0.
  //! @throw ConfigError naming the source, the joint, the field, the value and what was expected.
  void validate() const;
};

//! Loads an arm model from a YAML file (see docs/arm_models.md), converting declared units to SI; a
//! `.urdf` path goes to load_urdf_arm_model() (trocar/urdf_model.hpp).
//! @throw ConfigError naming the file, the field, the value and what was expected.
ArmModel load_arm_model(const std::string& path);

//! Parses an arm model from YAML text; `source` names it in error messages.
//! @throw ConfigError naming the source, the field, the value and what was expected.
ArmModel parse_arm_model(const std::string& yaml_text, const std::string& source);

}  // namespace trocar
