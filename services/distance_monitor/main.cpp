// trocar-distance-monitor: flags -> validate -> construct -> run. The decisions live in
// monitor_core.{hpp,cpp}, the LCM wiring in distance_monitor.{hpp,cpp}.
#include <CLI/CLI.hpp>
#include <iostream>
#include <string>

#include "distance_monitor.hpp"
#include "trocar/error.hpp"
#include "trocar/scenario.hpp"
#include "trocar/service/options.hpp"
#include "trocar/service/service_main.hpp"

int main(int argc, char** argv) {
  CLI::App app{
      "trocar-distance-monitor: clearance of every link to the incision ring and the joint-limit "
      "metric on each joint state (clearance_t), and a latched safety stop with its reason "
      "(safety_t) when clearance, joint limits, input freshness or the incision's motion are violated. "
      "See services/distance_monitor/README.md."};
  std::string arm_path = std::string(TROCAR_SOURCE_DIR) + "/config/arms/lab_arm.yaml";
  std::string scenario_path = std::string(TROCAR_SOURCE_DIR) + "/config/scenarios/report.yaml";
  trocar::DistanceMonitorConfig config;
  trocar::service::IncisionLimits& limits = config.incision_limits;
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
                 "service whose heartbeat is watched (none alive or two alive latches a STOP)")
      ->capture_default_str();
  app.add_option("--safety-rate", config.safety_rate, "safety_t publish rate [Hz]")->capture_default_str();
  app.add_option("--max-incision-speed", limits.max_speed,
                 "incision centre speed over receive time, and |linear_velocity| [m/s]")
      ->capture_default_str();
  app.add_option("--max-incision-angular-rate", limits.max_angular_rate, "incision |angular_velocity| [rad/s]")
      ->capture_default_str();
  app.add_option("--max-incision-jump", limits.max_jump,
                 "incision centre motion allowed at once on top of speed x elapsed [m]")
      ->capture_default_str();
  app.add_option("--max-incision-drift", limits.max_drift,
                 "while the tool is inserted: incision centre distance from where it went in; also the farthest a "
                 "clear confirms a rejected incision [m]")
      ->capture_default_str();
  app.add_option("--insertion-tolerance", config.insertion_tolerance,
                 "the tool is inserted when its tip is past the incision centre by more than this [m]")
      ->capture_default_str();
  app.add_flag("--replay", config.replay,
               "inputs come from lcm-logplayer: marks this monitor as an analysis one (a warning at start); no "
               "check changes, recorded inputs are ordered by writer and counter like live ones. Never as the "
               "safety monitor of a live arm");
  trocar::service::ChannelFlags channels;
  channels.add("--state-channel", "joint_state_t input", &config.state_channel)
      .add("--command-channel", "joint_command_t input, watched for liveness", &config.command_channel)
      .add("--incision-channel", "incision_t input", &config.incision_channel)
      .add("--safety-command-channel", "safety_command_t input", &config.safety_command_channel)
      .add("--heartbeat-channel", "heartbeat_t output and input", &config.heartbeat_channel)
      .add("--clearance-channel", "clearance_t output", &config.clearance_channel)
      .add("--safety-channel", "safety_t output", &config.safety_channel);
  channels.add_to(app);
  trocar::service::add_service_options(app, options);
  CLI11_PARSE(app, argc, argv);

  const auto run = [&](const trocar::service::Clock& clock) {
    trocar::ArmModel arm = trocar::load_arm_model(arm_path);
    if (!scenario_path.empty()) config.incision = trocar::load_scenario(scenario_path).incision;
    config.validate();
    trocar::DistanceMonitorNode monitor(std::move(arm), std::move(config), options, clock);
    return monitor.run();
  };
  return trocar::service::run_service("trocar-distance-monitor", trocar::kDistanceMonitorService, options, channels,
                                      run);
}
