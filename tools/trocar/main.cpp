// `trocar`: the project's command line. Subcommands parse their flags, validate, and hand over to a
// class or function that tests drive directly (QueryProcessor, run_system_demo, run_experiment, run_up, run_status,
// run_safety_command, run_teleop); see docs/cli.md.
#include <CLI/CLI.hpp>

#include <cstdlib>
#include <iostream>
#include <string>

#include "calibrate.hpp"
#include "experiment.hpp"
#include "ft_command.hpp"
#include "keys_command.hpp"
#include "log_command.hpp"
#include "model_command.hpp"
#include "query.hpp"
#include "record.hpp"
#include "safety_command.hpp"
#include "spy.hpp"
#include "status.hpp"
#include "system_commands.hpp"
#include "hands_on_compare.hpp"
#include "system_demo.hpp"
#include "view_command.hpp"
#include "teleop.hpp"
#include "trocar/chaos/chaos_command.hpp"
#include "trocar/error.hpp"
#include "trocar/service/session_key.hpp"

namespace {

void add_lcm_flags(CLI::App* app, std::string& url, std::string& prefix) {
  app->add_option("--lcm-url", url, "LCM URL; default: $LCM_DEFAULT_URL if set, else udpm://239.255.76.67:7667?ttl=0");
  app->add_option("--channel-prefix", prefix, "prefix of every channel name (letters, digits, '_')");
}

//! What `up` and `demo` start (launch::SystemConfig): --scenario, --arm, --arm-backend,
//! --firmware-elf, --calibration, --bin-dir, --no-realtime.
void add_system_flags(CLI::App* app, trocar::launch::SystemConfig& system, const char* arm_help) {
  system.scenario = std::string(TROCAR_SOURCE_DIR) + "/config/scenarios/report.yaml";
  system.calibration = std::string(TROCAR_SOURCE_DIR) + "/config/calibration/lab_arm.yaml";
  app->add_option("--scenario", system.scenario, "scenario YAML")->check(CLI::ExistingFile)->capture_default_str();
  app->add_option("--arm", system.arm, arm_help)->check(CLI::ExistingFile);
  app->add_option_function<std::string>(
         "--arm-backend", [&system](const std::string& v) { system.backend = trocar::launch::parse_arm_backend(v); },
         "what stands in for the arm: sim (trocar-arm-sim) or firmware-sim (trocar-bridge + the firmware in simavr)")
      ->check(CLI::IsMember({"sim", "firmware-sim"}))
      ->default_str("sim");
  app->add_option("--firmware-elf", system.firmware_elf, "firmware-sim: firmware ELF (default: the build's Uno ELF)");
  app->add_option("--calibration", system.calibration, "firmware-sim: servo calibration YAML")->capture_default_str();
  app->add_option("--bin-dir", system.bin_dir, "where the service executables are (default: beside trocar)");
  app->add_flag_callback(
      "--no-realtime", [&system] { system.realtime = false; },
      "run the control loops at normal priority (default: SCHED_FIFO 20 when allowed)");
  app->add_option("--tool-load", system.tool_load,
                  "hands-on scenarios: the tool load YAML the simulated Net F/T weighs and trocar-ft-sensor removes "
                  "(default: config/ft/sim_tool_<arm>.yaml)")
      ->check(CLI::ExistingFile);
  // The comparisons of the hands-on mode (docs/hands_on.md), passed on to trocar-rcm-controller.
  app->add_option_function<std::string>(
         "--hands-on-law",
         [&system](const std::string& v) {
           auto& args = system.service_args[trocar::launch::kControllerName];
           args.insert(args.end(), {"--hands-on-law", v});
         },
         "the controller's HANDS_ON law: rcm (F_u = Z_x^T W through the RCM law) or cartesian (a plain 6-D "
         "admittance, no RCM projection: the comparison)")
      ->check(CLI::IsMember({"rcm", "cartesian"}))
      ->default_str("rcm");
  app->add_option_function<double>(
      "--manipulability-gain",
      [&system](double v) {
        auto& args = system.service_args[trocar::launch::kControllerName];
        args.insert(args.end(), {"--manipulability-gain", std::to_string(v)});
      },
      "7-joint arms: the controller's singularity avoidance gain, 0 = off (the comparison) [rad^2/s] (default 2)");
  app->add_flag_callback(
      "--no-feed-forward",
      [&system] { system.service_args[trocar::launch::kControllerName].push_back("--no-feed-forward"); },
      "the controller's RCM law without the incision-velocity feed-forward (the comparison on a breathing incision)");
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"trocar: software Remote Center of Motion control for a robot arm holding a surgical tool"};
  app.require_subcommand(1);
  // One key flag for every subcommand (and the services they start): it sets TROCAR_KEY_FILE.
  app.fallthrough();
  app.add_option_function<std::string>(
      "--key-file", [](const std::string& path) { ::setenv("TROCAR_KEY_FILE", path.c_str(), 1); },
      "system bus key (`trocar keys init`); default: $TROCAR_KEY_FILE if set, else ~/.config/trocar/bus.key");
  // The session the same way: it sets TROCAR_BUS_SESSION, which every LcmNode of this process reads;
  // `status|safety --run-dir` use the session recorded there, `log` commands the recording's.
  std::string session_flag;  // status, safety and teleop: it wins over the run dir's session
  app.add_option_function<std::string>(
      "--session",
      [&session_flag](const std::string& hex) {
        session_flag = hex;
        ::setenv("TROCAR_BUS_SESSION", hex.c_str(), 1);
      },
      "bus session of the running system (32 hex digits, as `trocar up` prints it and services.json records "
      "it): sign and check with that session's key; default: $TROCAR_BUS_SESSION if set, else the system key")
      ->check([](const std::string& hex) {
        try {
          (void)trocar::service::parse_session(hex, "--session");
          return std::string();
        } catch (const trocar::Error& e) {
          return std::string(e.what());
        }
      });

  trocar::KeysOptions keys_options;
  auto* keys = app.add_subcommand("keys", "The system bus key every trocar process signs its messages with");
  keys->require_subcommand(1);
  auto* keys_init = keys->add_subcommand("init", "Write a new random key (mode 0600); refuses to replace one");
  keys_init->add_flag("--force", keys_options.force, "replace an existing key (every host then needs the new one)");
  auto* keys_show = keys->add_subcommand("show", "Check the key (mode, owner, content) and print its fingerprint");

  auto* query = app.add_subcommand("query",
                                   "Answer JSON-lines requests on stdin (fk, jacobian, segment_circle, "
                                   "clearance, ik); one JSON line out per line in, SI units");

  trocar::SystemDemoOptions demo_options;
  auto* demo = app.add_subcommand("demo",
                                  "Run a scenario on the whole system: start lcm-logger and every service "
                                  "on a bus of its own, let the planner run the approach and the v_u runs, "
                                  "print a table and write summary.json, stop everything");
  add_system_flags(demo, demo_options.system, "arm YAML replacing the scenario's arm");
  demo->add_option("--out", demo_options.out_dir, "directory for summary.json, the recording and run/ (logs)")
      ->capture_default_str();
  demo->add_option("--lcm-url", demo_options.system.lcm_url,
                   "LCM URL; default: a bus of its own (a free port, this host only), so that the demo never "
                   "joins a running system");
  demo->add_option("--timeout", demo_options.timeout, "give up after this long, 0 = from the scenario [s]")
      ->capture_default_str();
  demo->add_flag_callback(
      "--no-record", [&demo_options] { demo_options.record = false; }, "do not record with lcm-logger");
  demo->add_option("--record-dir", demo_options.record_dir,
                   "directory of the recording trocar-demo-YYYYmmdd-HHMMSS.lcm (default: --out)");
  // `trocar log plot` after the summary (docs/logs.md)
  demo->add_flag_callback(
      "--no-plots", [&demo_options] { demo_options.plots = false; },
      "do not plot the recording (trocar log plot) at the end");
  trocar::LogCommand log_command(app);  // `trocar log info|export|plot|reanalyze`
  trocar::ViewCommand view_command(app);  // `trocar view`, `trocar log view` (after `log`: it adds to it)
  demo->add_flag("--view", demo_options.view,
                 "serve the live 3-D view (trocar view) during the run and write run.html (its replay) beside "
                 "summary.json");
  demo->add_option("--view-port", demo_options.view_port, "--view: port on 127.0.0.1, 0 = any free one")
      ->capture_default_str();
  demo->add_flag("--kinematic", demo_options.kinematic,
                 "no processes: integrate the RCM law in this process on the kinematic model (exact, no servo model)");

  trocar::HandsOnCompareOptions compare_options;
  auto* hands_on = app.add_subcommand("hands-on", "The hands-on mode (docs/hands_on.md)");
  hands_on->require_subcommand(1);
  auto* compare = hands_on->add_subcommand(
      "compare", "The same scripted hand through HANDS_ON and the comparison laws (cartesian: a plain Cartesian "
                 "admittance; no_feed_forward; no_singularity on 7-joint arms), each a whole-system demo; a table "
                 "(comparison.md) and overlay figures");
  add_system_flags(compare, compare_options.demo.system, "arm YAML replacing the scenario's arm");
  compare_options.demo.system.scenario = std::string(TROCAR_SOURCE_DIR) + "/config/scenarios/hands_on_breathing.yaml";
  compare_options.demo.out_dir = "build/hands_on_compare";
  compare->add_option("--out", compare_options.demo.out_dir, "directory of the comparison; one folder per run in it")
      ->capture_default_str();
  compare->add_option("--variants", compare_options.variants,
                      "runs in order, the first is the reference: hands_on, cartesian, no_feed_forward, no_singularity")
      ->delimiter(',')
      ->capture_default_str();
  compare->add_option("--timeout", compare_options.demo.timeout, "each run gives up after this long, 0 = from the scenario [s]");

  trocar::UpOptions up_options;
  auto* up = app.add_subcommand("up",
                                "Start arm sim (or bridge + firmware sim), distance monitor, controller and "
                                "planner as background processes; wait until each is ready");
  add_lcm_flags(up, up_options.system.lcm_url, up_options.system.channel_prefix);
  add_system_flags(up, up_options.system, "arm YAML (default: the scenario's)");
  up->add_option("--run-dir", up_options.run_dir, "services.json and logs/ go here")->capture_default_str();
  up->add_flag_callback(
      "--no-planner", [&up_options] { up_options.system.planner = false; }, "do not start trocar-planner");
  up->add_option("--record", up_options.record_dir, "record every channel with lcm-logger into this directory");
  up->add_option("--timeout", up_options.timeout, "each service must be ready within this of its start [s]")
      ->capture_default_str();

  trocar::DownOptions down_options;
  auto* down = app.add_subcommand("down", "Stop the services `trocar up` started (SIGTERM, then SIGKILL)");
  down->add_option("--run-dir", down_options.run_dir, "run dir given to `trocar up`")->capture_default_str();
  down->add_option("--timeout", down_options.timeout, "SIGKILL after this, per service [s]")->capture_default_str();

  trocar::StatusOptions status_options;
  auto* status = app.add_subcommand("status",
                                    "Listen to heartbeats, controller, safety, clearance and scenario "
                                    "status; print a table; exit 0 when every expected service is alive");
  add_lcm_flags(status, status_options.lcm_url, status_options.channel_prefix);
  status
      ->add_option("--run-dir", status_options.run_dir,
                   "run dir of `trocar up` (PIDs; its bus unless --lcm-url / --channel-prefix)")
      ->capture_default_str();
  status->add_option("--listen", status_options.listen, "listen this long [s]")->capture_default_str();
  status->add_flag("--json", status_options.json, "print the report as one JSON object");

  trocar::SafetyCommandOptions safety_options;
  auto* safety = app.add_subcommand("safety", "Clear a latched safety stop, or latch an operator stop");
  safety->require_subcommand(1);
  add_lcm_flags(safety, safety_options.lcm_url, safety_options.channel_prefix);
  safety->add_option("--who", safety_options.who, "requester (default trocar-cli:$USER)");
  safety->add_option("--reason", safety_options.reason, "free text, logged by the monitor");
  safety->add_option("--run-dir", safety_options.run_dir,
                     "run dir of `trocar up`: use the bus its system was started on (unless --lcm-url)");
  safety
      ->add_option("--timeout", safety_options.timeout,
                   "wait this long for the monitor, controller and bridge to show the result [s]")
      ->capture_default_str();
  safety
      ->add_subcommand("clear",
                       "Request REQUEST_CLEAR; exit 0 once the monitor names it accepted and the "
                       "controller and bridge released their stop")
      ->fallthrough();
  auto* safety_stop = safety->add_subcommand("stop",
                                             "Request REQUEST_STOP (repeated); exit 0 once the monitor, "
                                             "the controller and the bridge show it latched");
  safety_stop->fallthrough();  // `trocar safety stop --reason ...`: the flags belong to `safety`

  trocar::TeleopOptions teleop_options;
  auto* teleop = app.add_subcommand("teleop",
                                    "Keyboard or SpaceMouse control of v_u (tool_motion_t); keys read "
                                    "from lines when stdin is not a terminal");
  add_lcm_flags(teleop, teleop_options.lcm_url, teleop_options.channel_prefix);
  teleop->add_option("--speed", teleop_options.speed, "insertion speed of w/s [m/s]")->capture_default_str();
  teleop->add_option("--rate", teleop_options.rate, "rate of the rotation keys [rad/s]")->capture_default_str();
  teleop->add_option("--release", teleop_options.release, "a motion stops this long after its last key [s]")
      ->capture_default_str();
  teleop->add_option("--publish-rate", teleop_options.publish_rate, "tool_motion_t rate [Hz]")->capture_default_str();
  teleop->add_option("--device", teleop_options.device, "keyboard, or spacemouse (libspnav; spacenavd running)")
      ->check(CLI::IsMember({"keyboard", "spacemouse"}))
      ->capture_default_str();
  teleop_options.spacemouse_config = std::string(TROCAR_SOURCE_DIR) + "/config/teleop/spacemouse.yaml";
  teleop->add_option("--spacemouse-config", teleop_options.spacemouse_config,
                     "SpaceMouse axes, deadbands, scales, buttons, timeout (YAML)")
      ->capture_default_str();
  teleop->add_option("--reconnect", teleop_options.reconnect,
                     "spacenavd gone: HOLD, then try to reconnect this often [s]")
      ->capture_default_str();
  teleop
      ->add_option("--run-dir", teleop_options.run_dir,
                   "run dir of `trocar up`: sign with its bus session when it runs on the same URL")
      ->capture_default_str();

  // Issue 4: record a running system, lcm-spy with the project's types (record.hpp, spy.hpp).
  trocar::RecordOptions record_options;
  auto* record = app.add_subcommand("record",
                                    "Record a running system with lcm-logger into "
                                    "DIR/trocar-YYYYmmdd-HHMMSS.lcm until Ctrl-C or --duration");
  record->add_option("--lcm-url", record_options.lcm_url,
                     "LCM URL; default: $LCM_DEFAULT_URL if set, else udpm://239.255.76.67:7667?ttl=0");
  record->add_option("--out", record_options.out_dir, "directory of the recording")->capture_default_str();
  record->add_option("--duration", record_options.duration, "stop after this long, 0 = until Ctrl-C [s]")
      ->capture_default_str();
  trocar::SpyOptions spy_options;
  auto* spy = app.add_subcommand("spy",
                                 "Open lcm-spy with trocar's message types (java, lcm.jar, jchart2d.jar, "
                                 "build/share/java/trocar_lcmtypes.jar)");
  spy->add_option("--lcm-url", spy_options.lcm_url,
                  "LCM URL; default: $LCM_DEFAULT_URL if set, else udpm://239.255.76.67:7667?ttl=0");
  spy->add_option("--types-jar", spy_options.types_jar, "trocar_lcmtypes.jar to use instead of the one found");
  spy->add_flag("--print-command", spy_options.print_command, "print the java command line and exit");

  // trocar calibrate (issue 5, tools/trocar/calibrate.cpp): runs from its own callback, exit code via CLI11.
  trocar::CalibrateOptions calibrate_options;
  trocar::add_calibrate_command(app, calibrate_options,
                                std::string(TROCAR_SOURCE_DIR) + "/config/calibration/lab_arm.yaml");

  // trocar ft calibrate|sim (issue 11, tools/trocar/ft_command.cpp): from their own callbacks, as calibrate.
  trocar::FtCalibrateOptions ft_calibrate_options;
  trocar::FtSimOptions ft_sim_options;
  trocar::add_ft_command(app, ft_calibrate_options, ft_sim_options,
                         std::string(TROCAR_SOURCE_DIR) + "/config/arms/lab_arm.yaml");

  trocar::chaos::ChaosCommand chaos_command(app, TROCAR_SOURCE_DIR);  // `trocar chaos` (docs/reliability.md)
  trocar::ModelExportOptions model_options;  // `trocar model export-urdf` (docs/arm_models.md)
  auto* model_export = trocar::add_model_command(app, model_options);

  CLI11_PARSE(app, argc, argv);
  try {
    if (keys_init->parsed()) return trocar::run_keys_init(keys_options, std::cout);
    if (keys_show->parsed()) return trocar::run_keys_show(keys_options, std::cout);
    if (query->parsed()) {
      trocar::QueryProcessor processor;
      processor.run(std::cin, std::cout);
      return 0;
    }
    if (demo->parsed()) {
      if (!demo_options.kinematic) return trocar::run_system_demo(demo_options, std::cout);
      trocar::ExperimentOptions kinematic;
      kinematic.scenario = demo_options.system.scenario;
      kinematic.arm_override = demo_options.system.arm;
      kinematic.out_dir = demo_options.out_dir;
      return trocar::run_experiment(kinematic, std::cout);
    }
    if (compare->parsed()) return trocar::run_hands_on_compare(compare_options, std::cout);
    if (up->parsed()) return trocar::run_up(up_options, std::cout);
    if (down->parsed()) return trocar::run_down(down_options, std::cout);
    status_options.session = safety_options.session = teleop_options.session = session_flag;
    if (status->parsed()) return trocar::run_status(status_options, std::cout);
    if (safety->parsed()) {
      safety_options.stop = safety_stop->parsed();
      return trocar::run_safety_command(safety_options, std::cout);
    }
    if (teleop->parsed()) return trocar::run_teleop(teleop_options, std::cout);
    if (view_command.parsed()) return view_command.run(std::cout);  // before log: `log view` is its
    if (log_command.parsed()) return log_command.run(std::cout, std::cerr);
    if (record->parsed()) return trocar::run_record(record_options, std::cout);
    if (spy->parsed()) return trocar::run_spy(spy_options, std::cout);
    if (chaos_command.parsed()) return chaos_command.run(argc, argv, std::cout);
    if (model_export->parsed()) return trocar::run_model_export_urdf(model_options, std::cout);
  } catch (const trocar::Error& e) {
    std::cerr << "trocar: " << e.what() << '\n';
    return 2;
  }
  return 0;
}
