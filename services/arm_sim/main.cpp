// trocar-arm-sim: flags -> validate -> construct -> run. The simulation lives in arm_sim.{hpp,cpp}.
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <iostream>
#include <string>

#include "arm_sim.hpp"
#include "trocar/error.hpp"
#include "trocar/scenario.hpp"
#include "trocar/service/service_main.hpp"

int main(int argc, char** argv) {
  CLI::App app{
      "trocar-arm-sim: simulated servo arm. Follows joint_command_t with a rate limit, a "
      "first-order lag and command quantisation; publishes joint_state_t (encoder resolution) and "
      "tissue_t (the incision wall) at a fixed rate and a heartbeat whose state carries the input "
      "counters; serves a wrist F/T reading through a simulated Net F/T (--netft-port). See "
      "services/arm_sim/README.md."};
  std::string arm_path = std::string(TROCAR_SOURCE_DIR) + "/config/arms/lab_arm.yaml";
  std::string config_path;
  std::string scenario_path;
  trocar::ArmSimFlags flags;
  trocar::service::ServiceOptions options;

  app.add_option("--arm", arm_path, "arm model YAML")
      ->check(CLI::ExistingFile)
      ->capture_default_str();
  app.add_option("--config", config_path,
                 "arm_sim YAML (services/arm_sim/arm_sim.yaml); flags override it")
      ->check(CLI::ExistingFile);
  // The std::optional flags stay empty unless given: then they override the config file.
  app.add_option("--rate", flags.publish_rate, "joint state publish and integration rate [Hz] (default 500)");
  app.add_option("--time-constant", flags.time_constant, "servo first-order lag, 0 = none [s] (default 0.02)");
  app.add_option("--rate-limit-deg-s", flags.rate_limit_deg_s,
                 "joint speed limit, one value or one per joint [deg/s] (default: arm max_velocity)")
      ->delimiter(',');
  app.add_option("--quantum-deg", flags.quantum_deg, "command resolution, 0 = off [deg] (default 0.18)");
  app.add_option("--encoder-resolution-deg", flags.encoder_resolution_deg,
                 "joint encoder resolution of the reported positions, 0 = off [deg] (default 0)");
  app.add_option("--velocity-feedforward", flags.velocity_feedforward,
                 "follow the commands' feed-forward velocities between commands (true|false, default false)");
  app.add_option("--scenario", scenario_path,
                 "scenario YAML: its incision is the wall's tissue point until an incision_t arrives")
      ->check(CLI::ExistingFile);
  app.add_option("--tissue-stiffness", flags.tissue_stiffness, "incision wall stiffness k_w [N/m] (default 1000)");
  app.add_option("--tissue-damping", flags.tissue_damping, "incision wall damping c_w [N s/m] (default 10)");
  app.add_option("--tool-mass", flags.tool_mass, "tool mass below the wrist F/T sensor [kg] (default 0.1)");
  app.add_option("--tool-com", flags.tool_com,
                 "tool centre of mass x,y,z in the sensor frame [m] (default: middle of the shaft)")
      ->delimiter(',');
  app.add_option("--hand-timeout", flags.hand_timeout,
                 "a simulated hand wrench older than this counts as zero [s] (default 0.1)");
  app.add_option("--netft-port", flags.netft_port,
                 "UDP port of the simulated Net F/T on 127.0.0.1, 0 = no sensor (default 0)")
      ->check(CLI::Range(0, 65535));
  app.add_option("--netft-rate", flags.netft_rate, "simulated Net F/T record rate [Hz] (default 1000)");
  app.add_option("--command-timeout", flags.command_timeout,
                 "reject older commands; hold after this long without one [s] (default 0.1)");
  app.add_option("--limit-tolerance-deg", flags.limit_tolerance_deg,
                 "accept (and clamp) commands this far past a joint limit [deg]");
  auto* initial_deg =
      app.add_option("--initial-deg", flags.initial_deg,
                     "initial joint positions, one per joint [deg] (default mid-range)")
          ->delimiter(',');
  auto* initial_rad = app.add_option("--initial-rad", flags.initial_rad,
                                     "initial joint positions, one per joint [rad]")
                          ->delimiter(',');
  initial_deg->excludes(initial_rad);
  trocar::ArmSimConfig config;
  trocar::service::ChannelFlags channels;
  channels.add("--command-channel", "joint_command_t input", &config.command_channel)
      .add("--state-channel", "joint_state_t output", &config.state_channel)
      .add("--heartbeat-channel", "heartbeat_t output", &config.heartbeat_channel)
      .add("--safety-channel", "safety_t input (releases a writer hold)", &config.safety_channel)
      .add("--safety-command-channel", "safety_command_t input (the operator's clear)", &config.safety_command_channel)
      .add("--incision-channel", "incision_t input (the wall's tissue point)", &config.incision_channel)
      .add("--hand-channel", "wrench_t input (the simulated hand)", &config.hand_channel)
      .add("--tissue-channel", "tissue_t output", &config.tissue_channel)
      .add("--arm-model-channel", "arm_model_t output (the model, for trocar view)", &config.arm_model_channel)
      .add_to(app);
  trocar::service::add_service_options(app, options);
  CLI11_PARSE(app, argc, argv);

  return trocar::service::run_service("trocar-arm-sim", trocar::kArmSimService, options, channels, [&](const trocar::service::Clock& clock) {
    trocar::ArmModel arm = trocar::load_arm_model(arm_path);
    if (!config_path.empty()) trocar::load_arm_sim_config(config_path, config);
    if (!scenario_path.empty()) config.incision = trocar::load_scenario(scenario_path).incision.center;
    trocar::apply_arm_sim_flags(flags, config);
    config.validate(arm);
    trocar::ArmSimNode node(std::move(arm), std::move(config), options, clock);
    return node.run();
  });
}
