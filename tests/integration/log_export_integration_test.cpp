// A short real recording: trocar-arm-sim publishing and lcm-logger recording it on a private
// port; then `trocar log info` and `trocar log export` (the library behind them) on that file.

#include <gtest/gtest.h>
#include <signal.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <thread>

#include "process.hpp"
#include "trocar/log_export.hpp"
#include "trocar/log_info.hpp"

namespace fs = std::filesystem;
using namespace trocar;
using namespace trocar::integration;

TEST(LogExportIntegration, ExportsARealLcmLoggerRecordingOfTheArmSim) {
  const std::string url = udpm_url(unique_port());
  const fs::path dir = fs::temp_directory_path() / ("trocar_log_integration_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const fs::path log_path = dir / "run.lcm";
  const std::string logs = TROCAR_TEST_LOG_DIR;
  ChildProcess logger(TROCAR_LCM_LOGGER, {"-q", "--lcm-url=" + url, log_path.string()}, logs + "/log_export_logger.log");
  ChildProcess sim(TROCAR_ARM_SIM_EXE,
                   {"--lcm-url", url, "--arm", std::string(TROCAR_SOURCE_DIR) + "/config/arms/lab_arm.yaml"},
                   logs + "/log_export_arm_sim.log");
  // Until the logger has written a good number of joint states (100 Hz), at most 20 s.
  const double deadline = monotonic_s() + 20.0;
  while (monotonic_s() < deadline && (!fs::exists(log_path) || fs::file_size(log_path) < 60'000)) {
    ASSERT_TRUE(sim.running()) << sim.log();
    ASSERT_TRUE(logger.running()) << logger.log();
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_TRUE(sim.stop(SIGTERM, 5.0).exited);
  logger.stop(SIGINT, 5.0);

  const log::LogInfo info = log::analyze_log(log_path.string());
  const log::ChannelInfo* states = info.find("TROCAR_JOINT_STATE");
  ASSERT_NE(states, nullptr);
  EXPECT_EQ(states->type, log::type_id_of<joint_state_t>());
  EXPECT_GT(states->count, 100);
  EXPECT_EQ(states->decode_errors, 0);
  EXPECT_EQ(info.damage_count, 0);
  ASSERT_NE(info.find("TROCAR_HEARTBEAT"), nullptr);

  log::ExportOptions options;
  options.out_dir = (dir / "csv").string();
  const log::ExportResult result = log::export_csv(log_path.string(), options);
  EXPECT_EQ(result.events, info.events);
  std::ifstream csv(dir / "csv" / "TROCAR_JOINT_STATE.csv");
  std::string header;
  std::getline(csv, header);
  EXPECT_EQ(header.rfind("time_s,log_utime,utime,seq,command_seq,command_writer,num_joints,names_0,", 0), 0u)
      << header;
  EXPECT_NE(header.find("positions_5"), std::string::npos) << header;
  // Who wrote each row: the auth tail's writer and counter (the MAC is not exported).
  const std::string tail = ",auth_writer,auth_counter";
  ASSERT_GE(header.size(), tail.size());
  EXPECT_EQ(header.substr(header.size() - tail.size()), tail) << header;
  int64_t rows = 0;
  for (std::string line; std::getline(csv, line);) ++rows;
  EXPECT_EQ(rows, states->count);
  fs::remove_all(dir);
}
