#include "trocar/view/view_state.hpp"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>

#include "trocar/error.hpp"

namespace trocar::view {
namespace {

using json = nlohmann::json;
using service::Reject;
using service::Verdict;

json array(const double* v, std::size_t n) {
  json out = json::array();
  for (std::size_t i = 0; i < n; ++i) out.push_back(std::isfinite(v[i]) ? json(v[i]) : json(nullptr));
  return out;
}

bool same_model(const arm_model_t& a, const arm_model_t& b) {
  if (a.name != b.name || a.convention != b.convention || a.num_joints != b.num_joints) return false;
  auto same = [](const double* x, const double* y, std::size_t n) { return std::equal(x, x + n, y); };
  return same(a.base, b.base, 16) && same(a.a, b.a, 8) && same(a.alpha, b.alpha, 8) && same(a.d, b.d, 8) &&
         same(a.theta_offset, b.theta_offset, 8) && same(a.q_min, b.q_min, 8) && same(a.q_max, b.q_max, 8) &&
         same(a.link_radius, b.link_radius, 8) && a.tool_length == b.tool_length && a.tool_radius == b.tool_radius &&
         a.tool_handle == b.tool_handle;
}

}  // namespace

std::string mode_text(int mode) {
  static constexpr const char* kNames[] = {"HOLD", "TRACK", "RCM", "HANDS_ON"};
  return mode >= 0 && mode < 4 ? kNames[mode] : std::to_string(mode);
}

std::string safety_text(int state) {
  static constexpr const char* kNames[] = {"OK", "WARN", "STOP"};
  return state >= 0 && state < 3 ? kNames[state] : std::to_string(state);
}

ViewState::ViewState(ViewConfig config) : config_(config) {
  if (!(config_.update_rate > 0.0 && config_.update_rate <= 1000.0)) {
    throw ConfigError("view: update_rate = " + std::to_string(config_.update_rate) + " Hz: expected in (0, 1000]");
  }
  period_ = static_cast<int64_t>(std::llround(1e6 / config_.update_rate));
}

void ViewState::touch(int64_t now) {
  if (first_ < 0) first_ = now;
  ++version_;
}

Verdict ViewState::on_arm_model(const arm_model_t& msg, int64_t now) {
  const Verdict v = service::check_arm_model(msg);
  if (!v.ok()) return v;
  if (!has_model_ || !same_model(model_, msg)) ++model_version_;
  model_ = msg;
  has_model_ = true;
  touch(now);
  return v;
}

Verdict ViewState::on_joint_state(const joint_state_t& msg, int64_t now) {
  const int n = msg.num_joints;
  if (n < 1 || n > joint_state_t::MAX_JOINTS || msg.positions.size() != static_cast<std::size_t>(n)) {
    return Verdict::reject(Reject::kSizeMismatch, "num_joints = %d, %zu positions: expected 1..%d, equal", n,
                           msg.positions.size(), static_cast<int>(joint_state_t::MAX_JOINTS));
  }
  if (has_model_ && n != model_.num_joints) {
    return Verdict::reject(Reject::kSizeMismatch, "num_joints = %d: expected %d (the announced arm %s)", n,
                           static_cast<int>(model_.num_joints), model_.name.c_str());
  }
  const Verdict v = service::check_finite("positions", msg.positions.data(), msg.positions.size(), "rad");
  if (!v.ok()) return v;
  js_ = msg;
  js_time_ = now;
  has_js_ = true;
  touch(now);
  return v;
}

template <typename T>
Verdict ViewState::keep(const T& msg, Verdict verdict, T& slot, bool& has, int64_t now) {
  if (!verdict.ok()) return verdict;
  slot = msg;
  has = true;
  touch(now);
  return verdict;
}

Verdict ViewState::on_incision(const incision_t& msg, int64_t now) {
  return keep(msg, service::check_incision(msg), ring_, has_ring_, now);
}

Verdict ViewState::on_rcm_status(const rcm_status_t& msg, int64_t now) {
  return keep(msg, service::check_rcm_status(msg), rcm_, has_rcm_, now);
}

Verdict ViewState::on_clearance(const clearance_t& msg, int64_t now) {
  return keep(msg, service::check_clearance_summary(msg), clearance_, has_clearance_, now);
}

Verdict ViewState::on_safety(const safety_t& msg, int64_t now) {
  return keep(msg, service::check_safety(msg), safety_, has_safety_, now);
}

Verdict ViewState::on_scenario_status(const scenario_status_t& msg, int64_t now) {
  return keep(msg, service::check_scenario_status(msg), step_, has_step_, now);
}

Verdict ViewState::on_tissue(const tissue_t& msg, int64_t now) {
  return keep(msg, service::check_tissue(msg), tissue_, has_tissue_, now);
}

Verdict ViewState::on_hands_on(const hands_on_t& msg, int64_t now) {
  return keep(msg, service::check_hands_on(msg), hands_on_, has_hands_on_, now);
}

std::string ViewState::model_json() const {
  json out = {{"type", "model"}, {"version", model_version_}, {"arm", nullptr}};
  if (has_model_) {
    const auto n = static_cast<std::size_t>(model_.num_joints);
    json joints = json::array();
    for (std::size_t i = 0; i < n; ++i) {
      joints.push_back({{"a", model_.a[i]},
                        {"alpha", model_.alpha[i]},
                        {"d", model_.d[i]},
                        {"theta_offset", model_.theta_offset[i]},
                        {"q_min", model_.q_min[i]},
                        {"q_max", model_.q_max[i]},
                        {"link_radius", model_.link_radius[i]}});
    }
    out["arm"] = {{"name", model_.name},
                  {"convention", model_.convention == arm_model_t::CONVENTION_MODIFIED ? "modified" : "standard"},
                  {"base", array(model_.base, 16)},
                  {"joints", joints},
                  {"tool_length", model_.tool_length},
                  {"tool_radius", model_.tool_radius},
                  {"tool_handle", model_.tool_handle}};
  }
  return out.dump();
}

std::string ViewState::update_json(int64_t now) const {
  json out = {{"type", "update"},
              {"t", first_ < 0 ? 0.0 : static_cast<double>(now - first_) * 1e-6},
              {"model_version", model_version_}};
  out["js"] = nullptr;
  if (has_js_) {
    out["js"] = {{"seq", js_.seq},
                 {"utime", js_.utime},
                 {"t", static_cast<double>(js_time_ - first_) * 1e-6},
                 {"q", array(js_.positions.data(), js_.positions.size())}};
  }
  out["ring"] = nullptr;
  if (has_ring_) {
    out["ring"] = {{"centre", array(ring_.centre, 3)},
                   {"rotation", array(ring_.rotation, 9)},
                   {"radius", ring_.radius},
                   {"tube_radius", ring_.tube_radius}};
  }
  out["rcm"] = nullptr;
  if (has_rcm_) {
    out["rcm"] = {{"mode", mode_text(rcm_.mode)},       {"x_c", array(rcm_.x_c, 2)},
                  {"x_c_norm", rcm_.x_c_norm},          {"depth", rcm_.insertion_depth},
                  {"tip", array(rcm_.tip_position, 3)}, {"incision", array(rcm_.incision_point, 3)},
                  {"stop_latched", rcm_.stop_latched},  {"stop_reason", rcm_.stop_reason}};
  }
  out["clearance"] = nullptr;
  if (has_clearance_) {
    out["clearance"] = {{"min", clearance_.min_clearance},
                        {"link", clearance_.min_link},
                        {"arm_point", array(clearance_.arm_point, 3)},
                        {"ring_point", array(clearance_.ring_point, 3)}};
  }
  out["safety"] = nullptr;
  if (has_safety_) {
    out["safety"] = {{"state", safety_text(safety_.state)},
                     {"latched", safety_.latched},
                     {"cause", safety_.cause},
                     {"reason", safety_.reason},
                     {"source", safety_.source}};
  }
  out["step"] = nullptr;
  if (has_step_) {
    static constexpr const char* kStates[] = {"WAITING", "RUNNING", "DONE", "FAILED", "ABORTED"};
    const int s = step_.state;
    out["step"] = {{"scenario", step_.scenario}, {"state", s >= 0 && s < 5 ? kStates[s] : std::to_string(s)},
                   {"index", step_.step_index},  {"num", step_.num_steps},
                   {"kind", step_.step_kind},    {"elapsed", step_.step_elapsed},
                   {"detail", step_.detail}};
  }
  out["wall"] = nullptr;
  if (has_tissue_) {
    out["wall"] = {{"in_contact", tissue_.in_contact},
                   {"force", tissue_.lateral_force_norm},
                   {"deflection", tissue_.deflection_norm}};
  }
  out["hands_on"] = nullptr;
  if (has_hands_on_) out["hands_on"] = {{"f_u", array(hands_on_.f_u, 4)}, {"v_u", array(hands_on_.v_u, 4)}};
  return out.dump();
}

std::optional<std::string> ViewState::take_update(int64_t now) {
  if (version_ == taken_version_) return std::nullopt;
  if (taken_ > 0 && now - last_taken_ < period_) return std::nullopt;
  taken_version_ = version_;
  last_taken_ = now;
  ++taken_;
  return update_json(now);
}

}  // namespace trocar::view
