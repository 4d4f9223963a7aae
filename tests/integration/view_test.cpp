// trocar view and trocar log view in headless Chromium (Debian's chromium, driven by playwright-core
// through tools/view/web/test/view_probe.js): the live page during a running system (arm_sim,
// distance_monitor, rcm_controller, planner on a bus of their own) shows the arm and its own tip
// readout agrees with trocar's forward kinematics of the joint state it names; the page's update
// rate and the joint-state-to-page delay are measured; bad input (unknown path, a client that
// stops reading, 50 clients, an arm_sim restart) leaves the view serving and the controller's
// period unchanged; a replay file opened from disk shows the recorded step at a given time.
// Screenshots: view_live.png and view_replay.png in $TROCAR_VIEW_SCREENSHOT_DIR (docs/images for the
// README and docs/view.md), else in the test log folder.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <lcm/lcm-cpp.hpp>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "process.hpp"
#include "system_support.hpp"
#include "trocar/arm_model.hpp"
#include "trocar/arm_model_t.hpp"
#include "trocar/incision_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/kinematics.hpp"
#include "trocar/rcm_status_t.hpp"
#include "trocar/scenario_status_t.hpp"
#include "trocar/service/arm_announcement.hpp"
#include "trocar/view/page.hpp"

// After Eigen (through the trocar headers): <resolv.h>, which httplib.h includes, defines _res.
#include <httplib.h>

namespace trocar::integration {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

const std::string kSource = TROCAR_SOURCE_DIR;
const std::string kWeb = kSource + "/tools/view/web";
constexpr double kTipTolerance = 1e-6;  // [m]

//! Where the screenshots go: $TROCAR_VIEW_SCREENSHOT_DIR (docs/images for the README's), else the
//! test log folder, so that a normal test run leaves the source tree alone.
std::string screenshot(const std::string& name) {
  const char* dir = std::getenv("TROCAR_VIEW_SCREENSHOT_DIR");
  const fs::path folder = dir && *dir ? fs::path(dir) : fs::path(TROCAR_TEST_LOG_DIR);
  fs::create_directories(folder);
  return (folder / name).string();
}

std::string log_path(const std::string& what) {
  return std::string(TROCAR_TEST_LOG_DIR) + "/view_test_" + what + ".log";
}

//! Why the browser tests cannot run here, "" when they can.
std::string missing_browser() {
  const char* chromium = std::getenv("TROCAR_CHROMIUM");
  const std::string exe = chromium ? chromium : "/usr/bin/chromium";
  if (!fs::exists(exe)) return exe + " missing (scripts/setup.sh installs Debian's chromium)";
  if (std::system("node --version > /dev/null 2>&1") != 0) return "node missing (Debian nodejs)";
  if (!fs::exists(kWeb + "/node_modules/playwright-core")) {
    return kWeb + "/node_modules/playwright-core missing (scripts/setup.sh runs npm ci there)";
  }
  if (!view::have_three()) return "three.js was not embedded at build time (run scripts/setup.sh, rebuild)";
  return "";
}

//! Where the probe's JSON line (the last line starting with '{') begins in `out`, npos when none.
std::size_t last_json_line(const std::string& out) {
  std::size_t at = out.rfind("\n{\"");
  if (at != std::string::npos) return at + 1;
  return out.rfind("{\"", 0) == 0 ? 0 : std::string::npos;
}

//! Runs the probe (see view_probe.js) and returns its JSON line.
json probe(const std::vector<std::string>& args, const std::string& label) {
  std::vector<std::string> argv = {"node", kWeb + "/test/view_probe.js"};
  argv.insert(argv.end(), args.begin(), args.end());
  ChildProcess child("/usr/bin/env", argv, log_path("probe_" + label));
  const ExitStatus status = child.wait(60.0);
  const std::string out = child.log();
  EXPECT_TRUE(status.exited && status.code == 0) << out;
  const std::size_t at = last_json_line(out);
  if (at == std::string::npos) {
    ADD_FAILURE() << "no JSON from the probe: " << out;
    return json::object();
  }
  json j = json::parse(out.substr(at), nullptr, false);
  EXPECT_FALSE(j.is_discarded()) << out;
  EXPECT_FALSE(j.contains("error")) << j.dump();
  EXPECT_TRUE(j.value("page_errors", json::array()).empty()) << j.dump();
  return j;
}

//! Period statistics of the controller's status stamps (seq, utime [us]): mean, p50, p99, max of
//! the intervals between consecutive seqs [ms] (a datagram the test lost is no long period), and how
//! many the test lost.
struct PeriodStats {
  double mean = 0, p50 = 0, p99 = 0, max = 0;
  std::size_t n = 0, lost = 0;
  static PeriodStats of(const std::vector<std::pair<int64_t, int64_t>>& stamps) {
    PeriodStats s;
    std::vector<double> d;
    for (std::size_t i = 1; i < stamps.size(); ++i) {
      if (stamps[i].first != stamps[i - 1].first + 1) {
        s.lost += static_cast<std::size_t>(std::max<int64_t>(0, stamps[i].first - stamps[i - 1].first - 1));
        continue;
      }
      d.push_back(static_cast<double>(stamps[i].second - stamps[i - 1].second) * 1e-3);
    }
    if (d.empty()) return s;
    std::sort(d.begin(), d.end());
    s.n = d.size();
    for (double x : d) s.mean += x / static_cast<double>(d.size());
    s.p50 = d[d.size() / 2];
    s.p99 = d[std::min(d.size() - 1, static_cast<std::size_t>(0.99 * static_cast<double>(d.size())))];
    s.max = d.back();
    return s;
  }
  std::string text() const {
    char buf[200];
    std::snprintf(buf, sizeof buf, "mean %.3f ms, p50 %.3f ms, p99 %.3f ms, max %.3f ms over %zu periods (%zu lost)",
                  mean, p50, p99, max, n, lost);
    return buf;
  }
};

//! A raw TCP connection to the view that asks for /events; `stall` makes its receive buffer tiny
//! and the test never reads it.
class EventSocket {
 public:
  EventSocket(int port, bool stall) {
    fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
    if (stall) {
      int small = 1024;
      ::setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &small, sizeof small);
    }
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(static_cast<uint16_t>(port));
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ok_ = ::connect(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0;
    const std::string request = "GET /events HTTP/1.1\r\nHost: 127.0.0.1\r\nAccept: text/event-stream\r\n\r\n";
    ok_ = ok_ && ::send(fd_, request.data(), request.size(), 0) == static_cast<ssize_t>(request.size());
  }
  ~EventSocket() {
    if (fd_ >= 0) ::close(fd_);
  }
  EventSocket(const EventSocket&) = delete;
  EventSocket& operator=(const EventSocket&) = delete;
  bool ok() const { return ok_; }
  int fd() const { return fd_; }
  //! Reads what is there and counts the update events in it.
  void drain() {
    char buf[65536];
    const ssize_t n = ::recv(fd_, buf, sizeof buf, MSG_DONTWAIT);
    if (n <= 0) return;
    text_.append(buf, static_cast<std::size_t>(n));
    std::size_t at = 0;
    while ((at = text_.find("event: update\n", at)) != std::string::npos) {
      ++updates_;
      at += 14;
    }
    const std::size_t keep = text_.rfind('\n');
    if (keep != std::string::npos) text_.erase(0, keep);
  }
  int updates() const { return updates_; }
  //! Reads what is left; true when the server has closed the connection (end of stream).
  bool closed_by_server() {
    char buf[65536];
    for (int i = 0; i < 1000; ++i) {
      const ssize_t n = ::recv(fd_, buf, sizeof buf, MSG_DONTWAIT);
      if (n == 0) return true;
      if (n < 0) return false;
    }
    return false;
  }

 private:
  int fd_ = -1;
  bool ok_ = false;
  std::string text_;
  int updates_ = 0;
};

class ViewTest : public BusTest {
 protected:
  void SetUp() override {
    const std::string why = missing_browser();
    if (!why.empty()) GTEST_SKIP() << "view tests need a browser: " << why;
    ASSERT_NO_FATAL_FAILURE(BusTest::SetUp());
    lcm_->subscribe("TROCAR_JOINT_STATE", &ViewTest::on_state, this);
    lcm_->subscribe("TROCAR_RCM_STATUS", &ViewTest::on_status, this);
    lcm_->subscribe("TROCAR_SCENARIO_STATUS", &ViewTest::on_step, this);
  }
  void TearDown() override {
    if (HasFailure()) print_logs({sim_.get(), monitor_.get(), controller_.get(), planner_.get(), view_.get()});
  }

  void on_state(const lcm::ReceiveBuffer*, const std::string&, const joint_state_t* msg) {
    states_[msg->seq] = msg->positions;
    if (states_.size() > 20000) states_.erase(states_.begin());
    last_seq_ = msg->seq;
  }
  void on_status(const lcm::ReceiveBuffer*, const std::string&, const rcm_status_t* msg) {
    if (timing_) status_utimes_.emplace_back(msg->seq, msg->utime);
    ++statuses_;
  }
  void on_step(const lcm::ReceiveBuffer*, const std::string&, const scenario_status_t* msg) {
    step_ = *msg;
    ++steps_;
  }

  void start_arm_sim() {
    sim_ = std::make_unique<ChildProcess>(
        TROCAR_ARM_SIM_EXE, std::vector<std::string>{"--lcm-url", url_, "--arm", arm_, "--initial-deg", kStart},
        log_path("arm_sim"));
  }
  void start_system() {
    start_arm_sim();
    monitor_ = std::make_unique<ChildProcess>(
        TROCAR_DISTANCE_MONITOR_EXE,
        std::vector<std::string>{"--lcm-url", url_, "--arm", arm_, "--scenario", scenario_}, log_path("monitor"));
    controller_ = std::make_unique<ChildProcess>(
        TROCAR_RCM_CONTROLLER_EXE, std::vector<std::string>{"--lcm-url", url_, "--arm", arm_, "--scenario", scenario_},
        log_path("controller"));
    ASSERT_TRUE(pump_until([this] { return statuses_ > 50 && last_seq_ > 0; }, 15.0)) << "no system";
  }
  void start_planner() {
    planner_ = std::make_unique<ChildProcess>(
        TROCAR_PLANNER_EXE,
        std::vector<std::string>{"--lcm-url", url_, "--scenario", scenario_, "--start-timeout", "20"},
        log_path("planner"));
    ASSERT_TRUE(pump_until([this] { return steps_ > 0 && step_.step_index >= 0; }, 15.0)) << "no scenario step";
  }
  void start_view() {
    view_ = std::make_unique<ChildProcess>(
        TROCAR_EXE, std::vector<std::string>{"view", "--lcm-url", url_, "--port", "0", "--run-dir", "/nonexistent"},
        log_path("view"));
    ASSERT_TRUE(pump_until([this] { return view_->log().find("http://127.0.0.1:") != std::string::npos; }, 10.0))
        << view_->log();
    const std::string log = view_->log();
    const std::size_t at = log.find("http://127.0.0.1:");
    page_url_ = log.substr(at, log.find('/', at + 17) + 1 - at);
    port_ = std::stoi(log.substr(at + 17));
  }
  //! Runs the live probe for `seconds` while handling the test's bus (so every joint state the
  //! page can name is known here), checks the page's scene and tip against trocar::Kinematics of
  //! the joint state it names, and returns the probe's JSON and the tip error [m].
  void probe_live(const std::string& shot, double seconds, json& page, double& err) {
    std::vector<std::string> argv = {"node",    kWeb + "/test/view_probe.js", "live",
                                     page_url_, std::to_string(seconds),      shot};
    ChildProcess child("/usr/bin/env", argv, log_path("probe_live"));
    while (child.running()) lcm_->handleTimeout(5);
    const std::string out = child.log();
    const std::size_t at = last_json_line(out);
    ASSERT_NE(at, std::string::npos) << out;
    page = json::parse(out.substr(at));
    ASSERT_FALSE(page.contains("error")) << page.dump();
    EXPECT_TRUE(page["page_errors"].empty()) << page.dump();
    EXPECT_GT(page["nonblank"].get<double>(), 0.01) << "the scene is blank: " << page.dump();
    const int64_t seq = page["js_seq"].get<int64_t>();
    ASSERT_EQ(states_.count(seq), 1u) << "the page names joint state " << seq << " the test never heard";
    const std::vector<double>& q = states_[seq];
    EXPECT_EQ(page["q"].get<std::vector<double>>(), q) << "the page's joint angles are not those of its joint state";
    const Kinematics kin(load_arm_model(arm_));
    Pose tip;
    ASSERT_EQ(kin.tool_pose(Eigen::Map<const Eigen::VectorXd>(q.data(), static_cast<Eigen::Index>(q.size())), tip),
              Status::kOk);
    const std::vector<double> page_tip = page["tip"].get<std::vector<double>>();
    ASSERT_EQ(page_tip.size(), 3u);
    err = 0.0;
    for (int i = 0; i < 3; ++i) {
      err = std::max(err, std::abs(page_tip[static_cast<std::size_t>(i)] - tip.translation()[i]));
    }
    EXPECT_LT(err, kTipTolerance) << "page tip vs trocar::Kinematics of " << arm_;
    // The readout shows the same tip to 1e-9 m.
    char x[32];
    std::snprintf(x, sizeof x, "x %.9f", tip.translation().x());
    EXPECT_NE(page["readout"].get<std::string>().find(x), std::string::npos) << page["readout"] << " vs " << x;
  }
  //! The controller's period while the bus is handled for `seconds`.
  PeriodStats controller_period(double seconds) {
    pump_for(0.3);  // what queued up while the test was not handling the bus
    status_utimes_.clear();
    timing_ = true;
    pump_for(seconds);
    timing_ = false;
    return PeriodStats::of(status_utimes_);
  }
  json get_json(const std::string& path) {
    httplib::Client client("127.0.0.1", port_);
    client.set_read_timeout(3, 0);
    auto res = client.Get(path.c_str());
    if (!res || res->status != 200) return json();
    return json::parse(res->body, nullptr, false);
  }

  static constexpr const char* kStart = "5,75,20,45,-30,45";
  std::string arm_ = kSource + "/config/arms/lab_arm.yaml";
  std::string scenario_ = kSource + "/config/scenarios/report.yaml";
  std::unique_ptr<ChildProcess> sim_, monitor_, controller_, planner_, view_;
  std::map<int64_t, std::vector<double>> states_;
  int64_t last_seq_ = -1, statuses_ = 0, steps_ = 0;
  scenario_status_t step_{};
  bool timing_ = false;
  std::vector<std::pair<int64_t, int64_t>> status_utimes_;  // (seq, utime) of the controller's statuses
  std::string page_url_;
  int port_ = 0;
};

TEST_F(ViewTest, LivePageShowsTheArmAndItsTipReadoutAgreesWithForwardKinematicsOfItsJointState) {
  ASSERT_NO_FATAL_FAILURE(start_system());
  ASSERT_NO_FATAL_FAILURE(start_planner());
  ASSERT_NO_FATAL_FAILURE(start_view());
  const std::string shot = screenshot("view_live.png");
  double err = 0.0;
  json page;
  ASSERT_NO_FATAL_FAILURE(probe_live(shot, 4.0, page, err));
  EXPECT_NE(page["step"].get<std::string>(), "–") << "the banner shows no scenario step";

  const double rate = page["rate_hz"].get<double>();
  EXPECT_GT(rate, 20.0);
  EXPECT_LT(rate, 55.0) << "the view sends at most 50 updates a second";
  std::printf(
      "[view] page: %.1f updates/s; joint state -> page delay p50 %.1f ms, p99 %.1f ms (%d samples); "
      "tip error %.3g m; nonblank %.1f %% of the scene; screenshot %s\n",
      rate, page["delay_p50_ms"].get<double>(), page["delay_p99_ms"].get<double>(), page["delay_samples"].get<int>(),
      err, 100.0 * page["nonblank"].get<double>(), shot.c_str());
  EXPECT_LT(page["delay_p50_ms"].get<double>(), 250.0);
}

TEST_F(ViewTest, AnotherArmFileNeedsNoChangeToThePageTheModifiedDhPandaIsDrawnFromItsAnnouncement) {
  arm_ = kSource + "/config/arms/panda.yaml";
  sim_ = std::make_unique<ChildProcess>(TROCAR_ARM_SIM_EXE, std::vector<std::string>{"--lcm-url", url_, "--arm", arm_},
                                        log_path("arm_sim_panda"));
  ASSERT_TRUE(pump_until([this] { return last_seq_ > 0; }, 10.0)) << "no panda joint state";
  ASSERT_NO_FATAL_FAILURE(start_view());
  json page;
  double err = 0.0;
  ASSERT_NO_FATAL_FAILURE(probe_live(screenshot("view_panda.png"), 1.0, page, err));
  EXPECT_EQ(page["q"].size(), 7u);
  EXPECT_EQ(page["arm"].get<std::string>(), "panda (7 joints)");
  std::printf("[view] panda (modified DH, 7 joints): page tip error %.3g m\n", err);
}

TEST_F(ViewTest, UnknownPathsStalledAndManyClientsAndAnArmRestartLeaveItServingAndTheLoopTimingAlone) {
  ASSERT_NO_FATAL_FAILURE(start_system());
  const PeriodStats without = controller_period(3.0);
  ASSERT_NO_FATAL_FAILURE(start_view());

  httplib::Client client("127.0.0.1", port_);
  auto res = client.Get("/no/such/page");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 404);
  res = client.Get("/");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  EXPECT_NE(res->body.find("THREE"), std::string::npos);

  // A client that asks for the stream and never reads, and 50 that read.
  EventSocket stalled(port_, true);
  ASSERT_TRUE(stalled.ok());
  std::vector<std::unique_ptr<EventSocket>> readers;
  for (int i = 0; i < 50; ++i) {
    readers.push_back(std::make_unique<EventSocket>(port_, false));
    ASSERT_TRUE(readers.back()->ok()) << "client " << i;
  }
  pump_for(0.3);
  status_utimes_.clear();
  timing_ = true;
  const double deadline = monotonic_s() + 4.0;
  while (monotonic_s() < deadline) {
    lcm_->handleTimeout(2);
    for (auto& r : readers) r->drain();
  }
  timing_ = false;
  const PeriodStats with = PeriodStats::of(status_utimes_);
  int least = 1 << 30;
  for (auto& r : readers) least = std::min(least, r->updates());
  EXPECT_GE(least, 80) << "each of 50 clients should get ~50 updates/s for 4 s";
  const json stats = get_json("/stats");
  ASSERT_TRUE(stats.is_object());
  EXPECT_EQ(stats["clients_total"].get<int>(), 51) << stats.dump();
  EXPECT_EQ(stats["clients_refused"].get<int>(), 0) << stats.dump();
  std::printf(
      "[view] controller period without the view: %s\n[view] with the view, 50 clients and a stalled one: "
      "%s\n[view] 50 clients: the slowest got %d updates in 4 s; %s\n",
      without.text().c_str(), with.text().c_str(), least, stats.dump().c_str());
  EXPECT_NEAR(with.mean, without.mean, 0.05 * without.mean) << "the controller's mean period changed";
  EXPECT_LT(with.p99, std::max(2.0 * without.p99, without.p99 + 3.0)) << "the controller's p99 period changed";
  readers.clear();

  // arm_sim restarts (a new writer of the joint state and the model): the page follows it.
  sim_->stop(SIGTERM, 5.0);
  pump_for(0.5);
  start_arm_sim();
  ASSERT_TRUE(pump_until(
      [this] {
        const json s = get_json("/state");
        return s.is_object() && s["js"].is_object() &&
               std::abs(static_cast<double>(wall_utime() - s["js"]["utime"].get<int64_t>())) < 300e3;
      },
      10.0))
      << "the view does not follow the restarted arm_sim";
  EventSocket after(port_, false);
  const double until = monotonic_s() + 1.0;
  while (monotonic_s() < until) {
    after.drain();
    lcm_->handleTimeout(5);
  }
  EXPECT_GE(after.updates(), 20) << "a new client after the restart gets the stream";
  // By now the client that stopped reading has filled its socket buffers and been dropped.
  EXPECT_TRUE(stalled.closed_by_server()) << "the client that stopped reading was never dropped";
  std::printf("[view] at the end: %s\n", get_json("/stats").dump().c_str());
}

//! Writes `msg` as one event of `log` at `utime` [us].
template <typename T>
void write_event(lcm::LogFile& log, int64_t& number, int64_t utime, const std::string& channel, const T& msg) {
  std::vector<uint8_t> bytes(static_cast<std::size_t>(msg.getEncodedSize()));
  msg.encode(bytes.data(), 0, static_cast<int>(bytes.size()));
  lcm::LogEvent ev{};
  ev.eventnum = number++;
  ev.timestamp = utime;
  ev.channel = channel;
  ev.datalen = static_cast<int32_t>(bytes.size());
  ev.data = bytes.data();
  ASSERT_EQ(log.writeEvent(&ev), 0);
}

TEST(ViewReplay, AReplayFileOpenedFromDiskShowsTheRecordedStepAtAGivenTime) {
  const std::string why = missing_browser();
  if (!why.empty()) GTEST_SKIP() << "view tests need a browser: " << why;
  TempDir dir("view-replay");
  const std::string recording = (dir.path() / "run.lcm").string(), html = (dir.path() / "run.html").string();
  // 10 s: the model at 1 Hz, joint states at 100 Hz, steps approach [0, 4) s, insert [4, 7) s,
  // hold [7, 10] s announced at 2 Hz as the planner does.
  const ArmModel model = load_arm_model(kSource + "/config/arms/lab_arm.yaml");
  {
    lcm::LogFile log(recording, "w");
    ASSERT_TRUE(log.good());
    int64_t number = 0;
    const int64_t t0 = 1'800'000'000'000'000;
    const char* kinds[] = {"approach", "insert", "hold"};
    for (int i = 0; i <= 1000; ++i) {
      const int64_t t = t0 + i * 10'000;
      const double s = i * 0.01;
      if (i % 100 == 0) {
        arm_model_t m = service::arm_model_message(model);
        m.utime = t;
        m.seq = i / 100;
        ASSERT_NO_FATAL_FAILURE(write_event(log, number, t, "TROCAR_ARM_MODEL", m));
      }
      joint_state_t js{};
      js.utime = t;
      js.seq = i;
      js.num_joints = model.dof();
      for (int j = 0; j < model.dof(); ++j) {
        js.names.push_back("j" + std::to_string(j + 1));
        js.positions.push_back(
            0.5 * (model.joints[static_cast<std::size_t>(j)].q_min + model.joints[static_cast<std::size_t>(j)].q_max) +
            0.2 * std::sin(0.5 * s + j));
        js.velocities.push_back(0.0);
      }
      ASSERT_NO_FATAL_FAILURE(write_event(log, number, t, "TROCAR_JOINT_STATE", js));
      if (i % 10 == 0) {  // the report scenario's ring, axis along +x
        incision_t ring{};
        ring.utime = t;
        ring.seq = i / 10;
        const double centre[3] = {0.1444, -0.10653, 0.15187}, rotation[9] = {0, 0, 1, 0, 1, 0, -1, 0, 0};
        std::copy(centre, centre + 3, ring.centre);
        std::copy(rotation, rotation + 9, ring.rotation);
        ring.radius = 0.045;
        ring.tube_radius = 0.002;
        ASSERT_NO_FATAL_FAILURE(write_event(log, number, t, "TROCAR_INCISION", ring));
      }
      if (i % 50 == 0) {
        scenario_status_t st{};
        st.utime = t;
        st.seq = i / 50;
        st.scenario = "view_replay_test";
        st.state = scenario_status_t::STATE_RUNNING;
        st.step_index = s < 4.0 ? 0 : s < 7.0 ? 1 : 2;
        st.num_steps = 3;
        st.step_kind = kinds[st.step_index];
        st.run_index = 0;
        st.step_duration = -1.0;
        ASSERT_NO_FATAL_FAILURE(write_event(log, number, t, "TROCAR_SCENARIO_STATUS", st));
      }
    }
  }
  ChildProcess cli(TROCAR_EXE, {"log", "view", recording, "-o", html}, log_path("log_view"));
  const ExitStatus exit = cli.wait(30.0);
  ASSERT_TRUE(exit.exited && exit.code == 0) << cli.log();
  ASSERT_TRUE(fs::exists(html));
  const std::string shot = screenshot("view_replay.png");
  const json page = probe({"replay", html, "5.5", shot}, "replay");
  ASSERT_TRUE(page["step"].is_object()) << page.dump();
  EXPECT_EQ(page["step"]["index"].get<int>(), 1) << page.dump();
  EXPECT_EQ(page["step"]["kind"].get<std::string>(), "insert") << page.dump();
  EXPECT_NE(page["step_text"].get<std::string>().find("2/3 insert"), std::string::npos) << page.dump();
  ASSERT_EQ(page["steps"].size(), 3u) << "three step boundaries marked: " << page.dump();
  EXPECT_NEAR(page["steps"][1]["t"].get<double>(), 4.0, 1e-6);
  EXPECT_NEAR(page["duration"].get<double>(), 10.0, 1e-6);
  EXPECT_GT(page["nonblank"].get<double>(), 0.01) << "the replay's scene is blank";
  // The joint state shown at 5.5 s is the last frame at or before it (25 frames a second).
  EXPECT_GE(page["js_seq"].get<int64_t>(), 540);
  EXPECT_LE(page["js_seq"].get<int64_t>(), 550);
  std::printf("[view] replay of a 10 s recording: %s, %ju bytes; at 5.5 s the page shows %s\n", cli.log().c_str(),
              static_cast<uintmax_t>(fs::file_size(html)), page["step_text"].get<std::string>().c_str());
}

}  // namespace
}  // namespace trocar::integration
