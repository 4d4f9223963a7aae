#include "trocar/view/replay.hpp"

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>

#include "trocar/error.hpp"
#include "trocar/log_reader.hpp"
#include "trocar/log_types.hpp"
#include "trocar/service/channels.hpp"
#include "trocar/view/page.hpp"
#include "trocar/view/view_state.hpp"

namespace trocar::view {
namespace {

using json = nlohmann::json;

// Feeds one recorded message to the state when its channel is the one the live view reads.
template <typename T>
service::Verdict feed(ViewState& state, const log::LogEvent& ev, const std::string& channel, T& msg,
                      service::Verdict (ViewState::*on)(const T&, int64_t)) {
  if (ev.channel != channel) return service::Verdict::reject(service::Reject::kOutOfRange, "other channel");
  if (log::decode_checked(ev.data, ev.size, msg) != log::DecodeError::kNone) {
    return service::Verdict::reject(service::Reject::kDecodeException, "undecodable");
  }
  return (state.*on)(msg, ev.utime);
}

// Seven significant digits are plenty for a picture (0.1 um on a metre) and halve the file.
void round_numbers(json& j) {
  if (j.is_number_float()) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.7g", j.get<double>());
    j = std::strtod(buf, nullptr);
  } else if (j.is_structured()) {
    for (json& child : j) round_numbers(child);
  }
}

}  // namespace

std::string replay_json(const ReplayOptions& options, ReplayReport* report) {
  if (!(options.frame_rate > 0.0 && options.frame_rate <= 200.0)) {
    throw ConfigError("log view: --frame-rate " + std::to_string(options.frame_rate) + " Hz: expected in (0, 200]");
  }
  ViewState state(ViewConfig{options.frame_rate});
  const std::string& p = options.channel_prefix;
  const std::string ch_model = p + channel::kArmModel, ch_js = p + channel::kJointState,
                    ch_inc = p + channel::kIncision, ch_rcm = p + channel::kRcmStatus,
                    ch_clear = p + channel::kClearance, ch_safety = p + channel::kSafety,
                    ch_step = p + channel::kScenarioStatus, ch_tissue = p + channel::kTissue,
                    ch_hands = p + channel::kHandsOn;
  arm_model_t model{};
  joint_state_t js{};
  incision_t inc{};
  rcm_status_t rcm{};
  clearance_t clear{};
  safety_t safety{};
  scenario_status_t step{};
  tissue_t tissue{};
  hands_on_t hands{};
  json frames = json::array(), steps = json::array();
  int64_t first = -1, last = 0, events = 0;
  std::optional<std::pair<int, int>> step_seen;  // (run, step) of the last boundary marked
  auto strip = [](const std::string& update) {
    json u = json::parse(update);
    u.erase("type");
    u.erase("model_version");
    round_numbers(u);
    return u;
  };
  log::LogReader reader(options.recording);
  log::LogEvent ev;
  while (reader.next(ev)) {
    ++events;
    const log::TypeId type = log::find_type(ev.data, ev.size);
    service::Verdict v = service::Verdict::reject(service::Reject::kOutOfRange, "not drawn");
    if (type == log::type_id_of<arm_model_t>()) {
      v = feed(state, ev, ch_model, model, &ViewState::on_arm_model);
    } else if (type == log::type_id_of<joint_state_t>()) {
      v = feed(state, ev, ch_js, js, &ViewState::on_joint_state);
    } else if (type == log::type_id_of<incision_t>()) {
      v = feed(state, ev, ch_inc, inc, &ViewState::on_incision);
    } else if (type == log::type_id_of<rcm_status_t>()) {
      v = feed(state, ev, ch_rcm, rcm, &ViewState::on_rcm_status);
    } else if (type == log::type_id_of<clearance_t>()) {
      v = feed(state, ev, ch_clear, clear, &ViewState::on_clearance);
    } else if (type == log::type_id_of<safety_t>()) {
      v = feed(state, ev, ch_safety, safety, &ViewState::on_safety);
    } else if (type == log::type_id_of<scenario_status_t>()) {
      v = feed(state, ev, ch_step, step, &ViewState::on_scenario_status);
    } else if (type == log::type_id_of<tissue_t>()) {
      v = feed(state, ev, ch_tissue, tissue, &ViewState::on_tissue);
    } else if (type == log::type_id_of<hands_on_t>()) {
      v = feed(state, ev, ch_hands, hands, &ViewState::on_hands_on);
    }
    if (!v.ok()) continue;
    if (first < 0) first = ev.utime;
    last = ev.utime;
    const double t = static_cast<double>(ev.utime - first) * 1e-6;
    if (type == log::type_id_of<scenario_status_t>() && step.step_index >= 0 &&
        step.state == scenario_status_t::STATE_RUNNING) {
      const std::pair<int, int> key{step.run_index, step.step_index};
      if (!step_seen || *step_seen != key) {
        steps.push_back({{"t", t}, {"index", step.step_index}, {"kind", step.step_kind}, {"run", step.run_index}});
        step_seen = key;
      }
    }
    if (std::optional<std::string> u = state.take_update(ev.utime)) frames.push_back(strip(*u));
  }
  if (first < 0 || state.model_version() == 0) {
    throw Error("log view: " + options.recording + " has no " + ch_model +
                " (arm_model_t): recorded before the services announced their arm model, or not a trocar recording");
  }
  frames.push_back(strip(state.update_json(last)));  // the end, whatever the decimation left out
  json data = {{"source", std::filesystem::path(options.recording).filename().string()},
               {"model", json::parse(state.model_json())},
               {"frames", frames},
               {"steps", steps},
               {"duration", static_cast<double>(last - first) * 1e-6}};
  if (report) {
    report->events = events;
    report->frames = static_cast<int64_t>(frames.size());
    report->steps = static_cast<int64_t>(steps.size());
    report->duration = static_cast<double>(last - first) * 1e-6;
  }
  return data.dump();
}

ReplayReport write_replay(const ReplayOptions& options) {
  ReplayReport report;
  const std::string html = page_html(replay_json(options, &report));
  std::ofstream out(options.output, std::ios::binary | std::ios::trunc);
  if (!out) throw Error("log view: cannot write " + options.output);
  out << html;
  out.close();
  if (!out) throw Error("log view: writing " + options.output + " failed");
  report.bytes = static_cast<int64_t>(html.size());
  return report;
}

}  // namespace trocar::view
