// trocar-distance-monitor: flags -> validate -> construct -> run. The logic lives in
// distance_monitor.{hpp,cpp}.
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <iostream>
#include <string>

#include "distance_monitor.hpp"
#include "trocar/error.hpp"
#include "trocar/scenario.hpp"
#include "trocar/service/clock.hpp"
#include "trocar/service/logging.hpp"
#include "trocar/service/stop_signal.hpp"

int main(int argc, char** argv) {
  CLI::App app{
      "trocar-distance-monitor: clearance of every link to the incision ring and the joint-limit "
      "metric on each joint state (clearance_t), and a latched safety stop with its reason "
      "(safety_t) when clearance, joint limits or input freshness are violated. See "
      "services/distance_monitor/README.md."};
  std::string arm_path = std::string(TROCAR_SOURCE_DIR) + "/config/arms/lab_arm.yaml";
  std::string scenario_path = std::string(TROCAR_SOURCE_DIR) + "/config/scenarios/report.yaml";
  trocar::DistanceMonitorConfig config;
  trocar::service::ServiceOptions options;

  app.add_option("--arm", arm_path, "arm model YAML")->capture_default_str();
  app.add_option("--scenario", scenario_path,
                 "scenario YAML giving the initial incision ('' = none: wait for TROCAR_INCISION)")
      ->capture_default_str();
  app.add_option("--clearance-stop", config.clearance_stop, "clearance that latches a STOP [m]")->capture_default_str();
  app.add_option("--clearance-warn", config.clearance_warn, "clearance that is a WARN [m]")->capture_default_str();
  app.add_option("--joint-limit-tolerance", config.joint_limit_tolerance,
                 "a joint beyond a limit by more than this latches a STOP [rad]")
      ->capture_default_str();
  app.add_option("--stale-timeout", config.stale_timeout, "joint state older than this latches a STOP [s]")
      ->capture_default_str();
  app.add_option("--command-stale-timeout", config.command_stale_timeout,
                 "once joint commands were seen, silence this long latches a STOP [s]")
      ->capture_default_str();
  app.add_option("--controller-service", config.controller_service,
                 "service whose heartbeat is watched (missing 3 periods = controller lost)")
      ->capture_default_str();
  app.add_option("--safety-rate", config.safety_rate, "safety_t publish rate [Hz]")->capture_default_str();
  app.add_flag("--replay", config.replay,
               "inputs come from lcm-logplayer: do not reject them for their (recorded) age; analysis only, never "
               "as the safety monitor of a live arm");
  config.state_channel.clear();
  config.command_channel.clear();
  config.incision_channel.clear();
  config.safety_command_channel.clear();
  config.heartbeat_channel.clear();
  config.clearance_channel.clear();
  config.safety_channel.clear();
  app.add_option("--state-channel", config.state_channel, "joint_state_t input (default <prefix>TROCAR_JOINT_STATE)");
  app.add_option("--command-channel", config.command_channel,
                 "joint_command_t input, watched for liveness (default <prefix>TROCAR_JOINT_COMMAND)");
  app.add_option("--incision-channel", config.incision_channel, "incision_t input (default <prefix>TROCAR_INCISION)");
  app.add_option("--safety-command-channel", config.safety_command_channel,
                 "safety_command_t input (default <prefix>TROCAR_SAFETY_COMMAND)");
  app.add_option("--heartbeat-channel", config.heartbeat_channel,
                 "heartbeat_t output and input (default <prefix>TROCAR_HEARTBEAT)");
  app.add_option("--clearance-channel", config.clearance_channel,
                 "clearance_t output (default <prefix>TROCAR_CLEARANCE)");
  app.add_option("--safety-channel", config.safety_channel, "safety_t output (default <prefix>TROCAR_SAFETY)");
  trocar::service::add_service_options(app, options);
  CLI11_PARSE(app, argc, argv);

  try {
    options.validate();
    trocar::service::init_logging(trocar::kDistanceMonitorService, options.log_level);
    trocar::ArmModel arm = trocar::load_arm_model(arm_path);
    if (!scenario_path.empty()) config.incision = trocar::load_scenario(scenario_path).incision;
    config.apply_prefix(options);
    config.validate();

    trocar::service::install_stop_handlers();
    trocar::service::SystemClock clock;
    trocar::DistanceMonitor monitor(std::move(arm), std::move(config), options, clock);
    return monitor.run();
  } catch (const trocar::Error& e) {
    std::cerr << "trocar-distance-monitor: " << e.what() << '\n';
    return 2;
  }
}
