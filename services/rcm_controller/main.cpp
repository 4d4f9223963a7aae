// trocar-rcm-controller: flags -> validate -> construct -> run. The controller lives in
// rcm_controller.{hpp,cpp}.
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>

#include <numbers>
#include <iostream>
#include <string>
#include <vector>

#include "rcm_controller.hpp"
#include "trocar/error.hpp"
#include "trocar/scenario.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/logging.hpp"
#include "trocar/service/stop_signal.hpp"

int main(int argc, char** argv) {
  CLI::App app{
      "trocar-rcm-controller: the only writer of joint commands. Modes hold (at start-up), track "
      "plan and RCM, changed by controller_request_t; obeys the safety channel; publishes "
      "rcm_status_t. See services/rcm_controller/README.md."};
  std::string arm_path = std::string(TROCAR_SOURCE_DIR) + "/config/arms/lab_arm.yaml";
  std::string scenario_path = std::string(TROCAR_SOURCE_DIR) + "/config/scenarios/report.yaml";
  trocar::RcmControllerConfig config;
  trocar::service::ServiceOptions options;

  app.add_option("--arm", arm_path, "arm model YAML")->check(CLI::ExistingFile)->capture_default_str();
  app.add_option("--scenario", scenario_path, "scenario YAML: default incision until TROCAR_INCISION")
      ->check(CLI::ExistingFile)
      ->capture_default_str();
  app.add_option("--rate", config.rate, "control rate (watchdog rate with --trigger state), up to 1000 [Hz]")
      ->capture_default_str();
  app.add_option("--status-rate", config.status_rate, "rcm_status_t rate [Hz]")->capture_default_str();
  app.add_option("--state-timeout", config.state_timeout, "joint state stale after [s]")->capture_default_str();
  app.add_option("--tool-motion-timeout", config.tool_motion_timeout, "tool motion older than this is v_u = 0 [s]")
      ->capture_default_str();
  app.add_option("--rcm-entry-tolerance", config.rcm_entry_tolerance, "RCM entered only when |x_c| is below this [m]")
      ->capture_default_str();
  app.add_option("--rcm-gain", config.rcm_gain, "default RCM error gain K_c [1/s]")->capture_default_str();
  app.add_option("--max-insertion-speed", config.max_insertion_speed, "tool motion bound [m/s]")->capture_default_str();
  app.add_option("--max-angular-rate", config.max_angular_rate, "tool motion bound [rad/s]")->capture_default_str();
  app.add_flag("--require-safety,!--no-require-safety", config.require_safety,
               "refuse TRACK/RCM and hold until a safety_t from --safety-source arrives, and whenever none has for "
               "--safety-timeout (default true; --require-safety=false for bench setups without a monitor)")
      ->capture_default_str();
  app.add_option("--safety-timeout", config.safety_timeout, "safety channel silent after [s]")->capture_default_str();
  app.add_option("--safety-source", config.safety_source, "the only safety_t.source obeyed")->capture_default_str();
  app.add_option("--max-incision-speed", config.max_incision_speed, "incision |linear_velocity| bound [m/s]")
      ->capture_default_str();
  app.add_option("--max-incision-angular-rate", config.max_incision_angular_rate,
                 "incision |angular_velocity| bound [rad/s]")
      ->capture_default_str();
  app.add_option("--incision-timeout", config.incision_timeout,
                 "incision velocity older than this counts as 0; the pose does not expire [s]")
      ->capture_default_str();
  app.add_option(
         "--max-incision-jump", config.max_incision_jump,
         "in RCM, an incision centre further than this from the one in use (after its velocity) is rejected [m]")
      ->capture_default_str();
  app.add_option_function<double>(
         "--max-tracking-error-deg", [&config](double deg) { config.max_tracking_error = deg * std::numbers::pi / 180.0; },
         "TRACK/RCM: a joint further than this from its command is not following [deg] (default 5)");
  app.add_option("--tracking-timeout", config.tracking_timeout, "not following for this long: HOLD [s]")
      ->capture_default_str();
  std::string trigger = "rate";
  app.add_option("--trigger", trigger,
                 "what starts a control step: rate (every 1/--rate) or state (every new joint state; the rate loop "
                 "is then a watchdog)")
      ->check(CLI::IsMember({"rate", "state"}))
      ->capture_default_str();
  struct ChannelFlag {
    const char* flag;
    const char* what;
    std::string* field;
    std::string value;
  };
  std::vector<ChannelFlag> channels = {
      {"--state-channel", "joint_state_t input", &config.state_channel, {}},
      {"--command-channel", "joint_command_t output", &config.command_channel, {}},
      {"--incision-channel", "incision_t input", &config.incision_channel, {}},
      {"--tool-motion-channel", "tool_motion_t input", &config.tool_motion_channel, {}},
      {"--plan-channel", "plan_t input", &config.plan_channel, {}},
      {"--request-channel", "controller_request_t input", &config.request_channel, {}},
      {"--safety-channel", "safety_t input", &config.safety_channel, {}},
      {"--safety-command-channel", "safety_command_t input (an operator's clear releases a stop)",
       &config.safety_command_channel, {}},
      {"--status-channel", "rcm_status_t output", &config.status_channel, {}},
      {"--heartbeat-channel", "heartbeat_t output", &config.heartbeat_channel, {}},
  };
  for (ChannelFlag& c : channels) {
    app.add_option(c.flag, c.value, std::string(c.what) + " (default <prefix>" + *c.field + ")");
  }
  trocar::service::add_service_options(app, options);
  CLI11_PARSE(app, argc, argv);

  try {
    options.validate();
    trocar::service::init_logging(trocar::kRcmControllerService, options.log_level);
    trocar::ArmModel arm = trocar::load_arm_model(arm_path);
    const trocar::Scenario scenario = trocar::load_scenario(scenario_path);
    config.trigger = trigger == "state" ? trocar::ControlTrigger::kState : trocar::ControlTrigger::kRate;
    config.apply_prefix(options);
    for (const ChannelFlag& c : channels) {
      if (!c.value.empty()) *c.field = c.value;  // an explicit channel flag wins over the prefix
    }
    config.validate();

    trocar::service::install_stop_handlers();
    trocar::service::SystemClock clock;
    trocar::RcmController controller(std::move(arm), scenario.incision, config, options, clock);
    return controller.run();
  } catch (const trocar::Error& e) {
    std::cerr << "trocar-rcm-controller: " << e.what() << '\n';
    return 2;
  }
}
