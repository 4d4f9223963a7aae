// plot_log and reanalyze_log on a synthetic recording of a two-step scenario on lab_arm.

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "log_plot.hpp"
#include "trocar/error.hpp"
#include "trocar/log_reader.hpp"
#include "trocar/log_types.hpp"

namespace fs = std::filesystem;
using namespace trocar;

namespace {

constexpr int64_t kT0 = 1'700'000'000'000'000;  // [us]

template <typename T>
void add(std::vector<uint8_t>& log, int64_t& n, const std::string& channel, const T& msg) {
  std::vector<uint8_t> bytes(static_cast<std::size_t>(msg.getEncodedSize()));
  msg.encode(bytes.data(), 0, static_cast<int>(bytes.size()));
  log::append_event(log, n++, msg.utime, channel, bytes.data(), static_cast<uint32_t>(bytes.size()));
}

fs::path make_log(const fs::path& dir) {
  std::vector<uint8_t> log;
  int64_t n = 0;
  const double start[6] = {0.087, 1.309, 0.349, 0.785, -0.524, 0.785};  // report start [rad]
  incision_t inc{};
  inc.utime = kT0;
  inc.centre[0] = 0.1444;
  inc.centre[1] = -0.10653;
  inc.centre[2] = 0.15187;
  for (int i = 0; i < 3; ++i) inc.rotation[4 * i] = 1.0;
  inc.radius = 0.045;
  inc.tube_radius = 0.001;
  add(log, n, "TROCAR_INCISION", inc);
  for (int64_t k = 0; k < 300; ++k) {
    const int64_t t = kT0 + 10'000 * (k + 1);
    if (k % 50 == 0) {
      scenario_status_t s{};
      s.utime = t;
      s.seq = k / 50;
      s.scenario = "report";
      s.state = k < 250 ? scenario_status_t::STATE_RUNNING : scenario_status_t::STATE_DONE;
      s.step_index = k < 150 ? 0 : 1;
      s.num_steps = 2;
      s.step_kind = k < 150 ? "approach" : "move";
      s.run_index = k < 150 ? -1 : 0;
      if (k >= 150) s.v_u[0] = 0.01;
      add(log, n, "TROCAR_SCENARIO_STATUS", s);
    }
    joint_state_t js{};
    js.utime = t;
    js.seq = k;
    js.num_joints = 6;
    for (int j = 0; j < 6; ++j) {
      js.names.push_back(std::string(1, 'j').append(std::to_string(j)));
      js.positions.push_back(start[j] + 1e-3 * static_cast<double>(k));
      js.velocities.push_back(0.1);
    }
    add(log, n, "TROCAR_JOINT_STATE", js);
    joint_command_t jc{};
    jc.utime = t + 100;
    jc.seq = k;
    jc.source_seq = k;
    jc.num_joints = 6;
    jc.positions = js.positions;
    jc.velocities = js.velocities;
    add(log, n, "TROCAR_JOINT_COMMAND", jc);
    clearance_t c{};
    c.utime = t + 200;
    c.seq = k;
    c.joint_state_seq = k;
    c.min_clearance = 0.02 - 1e-5 * static_cast<double>(k);
    add(log, n, "TROCAR_CLEARANCE", c);
    rcm_status_t r{};
    r.utime = t + 300;
    r.seq = k;
    r.joint_state_seq = k;
    r.x_c_norm = 1e-4;
    r.insertion_depth = 1e-4 * static_cast<double>(k);
    add(log, n, "TROCAR_RCM_STATUS", r);
  }
  fs::create_directories(dir);
  const fs::path path = dir / "run.lcm";
  std::ofstream(path, std::ios::binary).write(reinterpret_cast<const char*>(log.data()),
                                              static_cast<std::streamsize>(log.size()));
  std::ofstream(dir / "summary.json") << R"({"arm":"lab_arm","scenario":"report","outcome":"done","detail":"ok",
    "approach":{"position_error_m":0.0001,"rotation_error_rad":0.001,"min_clearance_m":0.01,
    "min_joint_margin_rad":0.3,"result":"done"},"steps":[{"index":1,"kind":"move","v_u":[0.01,0,0,0],
    "result":"done","duration_s":3.0,"max_rcm_error_m":0.000123,"rms_rcm_error_m":0.0001,
    "min_clearance_m":0.012,"depth_start_m":0,"depth_end_m":0.03,"min_joint_margin_rad":0.2,"safety_stops":0}],
    "joint_states":300,"safety_stops":0})";
  return path;
}

fs::path temp_dir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("trocar_log_plot_test_" + std::to_string(::getpid())) / name;
  fs::remove_all(dir);
  return dir;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

}  // namespace

TEST(LogPlot, WritesNonEmptyPngAndSvgFiguresAndAnIndexReferencingThemWithTheSummary) {
  const fs::path dir = temp_dir("plot");
  const fs::path log_path = make_log(dir);
  LogPlotOptions options;
  options.log = log_path.string();
  options.out_dir = (dir / "plots").string();
  std::ostringstream out;
  const LogPlotResult result = plot_log(options, out);
  EXPECT_EQ(result.steps, 2);
  EXPECT_EQ(result.damage_count, 0);
  ASSERT_GE(result.figures.size(), 14u) << out.str();  // 7 figures x (PNG, SVG)
  const std::string index = slurp(result.index_html);
  for (const std::string& f : result.figures) {
    EXPECT_GT(fs::file_size(f), 1000u) << f;
    const std::string name = fs::path(f).filename().string();
    EXPECT_NE(index.find(name), std::string::npos) << name;
  }
  EXPECT_NE(index.find("0.123"), std::string::npos) << "summary.json max |x_c| in mm";
  EXPECT_NE(index.find("v_u [0.01, 0, 0, 0]"), std::string::npos);
  EXPECT_NE(slurp(dir / "plots" / "plots.gp").find("step 2 move, v_u [0.01, 0, 0, 0]"), std::string::npos);
}

TEST(LogReanalyze, RecomputesEveryJointStateBesideTheRecordedValues) {
  const fs::path dir = temp_dir("reanalyze");
  const fs::path log_path = make_log(dir);
  ReanalyzeOptions options;
  options.log = log_path.string();
  options.arm = std::string(TROCAR_SOURCE_DIR) + "/config/arms/lab_arm.yaml";
  options.out_dir = (dir / "re").string();
  std::ostringstream out;
  EXPECT_EQ(reanalyze_log(options, out), 0) << out.str();
  std::ifstream csv(dir / "re" / "reanalysis.csv");
  std::string line;
  std::getline(csv, line);
  EXPECT_EQ(line.rfind("time_s,joint_state_seq,clearance_m", 0), 0u);
  int rows = 0;
  double max_x_c = 0.0;  // [m]
  while (std::getline(csv, line)) {
    std::vector<std::string> cells;
    std::stringstream s(line);
    std::string cell;
    while (std::getline(s, cell, ',')) cells.push_back(cell);
    ASSERT_EQ(cells.size(), 9u) << line;
    max_x_c = std::max(max_x_c, std::stod(cells[4]));
    EXPECT_EQ(std::stoll(cells[1]), rows);
    EXPECT_FALSE(cells[2].empty());  // recomputed clearance
    EXPECT_DOUBLE_EQ(std::stod(cells[6]), 0.02 - 1e-5 * rows);  // recorded, matched by seq
    EXPECT_DOUBLE_EQ(std::stod(cells[7]), 1e-4);
    ++rows;
  }
  EXPECT_EQ(rows, 300);
  // The recomputed states' figures, added up as summary.json adds them (RunFigures).
  const std::string text = out.str();
  const std::string label = "recomputed: max ||x_c|| ";
  const std::size_t at = text.find(label);
  ASSERT_NE(at, std::string::npos) << text;
  EXPECT_NEAR(std::stod(text.substr(at + label.size())), max_x_c * 1e3, 5e-3 * max_x_c * 1e3 + 1e-9) << text;
  for (const char* f : {"reanalysis_clearance.png", "reanalysis_clearance.svg", "reanalysis_rcm_error.png",
                        "reanalysis_rcm_error.svg"}) {
    EXPECT_GT(fs::file_size(dir / "re" / f), 1000u) << f;
  }
}

TEST(LogReanalyze, RejectsARingWithTheWrongNumberOfValues) {
  const fs::path dir = temp_dir("ring");
  ReanalyzeOptions options;
  options.log = make_log(dir).string();
  options.arm = std::string(TROCAR_SOURCE_DIR) + "/config/arms/lab_arm.yaml";
  options.ring = "0.1,0.2,0.3";
  options.out_dir = (dir / "re").string();
  std::ostringstream out;
  try {
    reanalyze_log(options, out);
    FAIL() << "no throw";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("--ring has 3 values"), std::string::npos) << e.what();
  }
}
