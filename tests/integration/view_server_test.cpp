// trocar view's server in this process, without a browser: the joint state a key holder publishes
// reaches /state, unknown paths are 404, and twenty event streams read at once while the bus
// side goes on; stop() joins every thread. The one test that runs the server's threads (LCM,
// frames, HTTP) under ThreadSanitizer (scripts/test.sh, tsan phase); view_test drives the page.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "process.hpp"
#include "system_support.hpp"
#include "trocar/arm_model.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/service/arm_announcement.hpp"
#include "trocar/service/channels.hpp"
#include "trocar/view/view_server.hpp"

// After Eigen (through the trocar headers): <resolv.h>, which httplib.h includes, defines _res.
#include <httplib.h>

namespace trocar::integration {
namespace {

const std::string kSource = TROCAR_SOURCE_DIR;

using json = nlohmann::json;

TEST(ViewServer, ServesTheLatestJointStateRefusesUnknownPathsAndStreamsToTwentyClientsAtOnce) {
  const std::string url = udpm_url(unique_port());
  view::ViewServerOptions options;
  options.lcm_url = url;
  options.port = 0;
  options.update_rate = 50.0;
  view::ViewServer server(options, system_key());
  server.start();
  ASSERT_GT(server.port(), 0);

  lcm::LCM lcm(url);
  ASSERT_TRUE(lcm.good());
  TestWriter writer(lcm);
  const ArmModel model = load_arm_model(kSource + "/config/arms/lab_arm.yaml");
  arm_model_t announcement = service::arm_model_message(model);
  std::atomic<bool> publishing{true};
  std::atomic<int64_t> last_seq{-1};
  std::thread publisher([&] {
    joint_state_t js{};
    js.num_joints = static_cast<int32_t>(model.dof());
    js.command_seq = -1;
    for (std::size_t i = 0; i < model.joints.size(); ++i) {
      js.names.push_back("joint" + std::to_string(i + 1));
      js.positions.push_back(0.5 * (model.joints[i].q_min + model.joints[i].q_max));
      js.velocities.push_back(0.0);
    }
    int64_t k = 0;
    while (publishing) {
      if (k % 100 == 0) {
        announcement.utime = wall_utime();
        announcement.seq = k / 100;
        writer.publish(channel::kArmModel, announcement);
      }
      js.utime = wall_utime();
      js.seq = k;
      js.positions[0] = 0.1 * std::sin(0.01 * static_cast<double>(k));
      writer.publish(channel::kJointState, js);
      last_seq = k++;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
  });

  httplib::Client client("127.0.0.1", server.port());
  client.set_read_timeout(3, 0);
  json state;
  const double deadline = monotonic_s() + 10.0;
  while (monotonic_s() < deadline) {
    auto res = client.Get("/state");
    if (res && res->status == 200) {
      state = json::parse(res->body, nullptr, false);
      if (state.is_object() && state["js"].is_object()) break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ASSERT_TRUE(state.is_object() && state["js"].is_object()) << "no joint state at /state: " << state.dump();
  EXPECT_EQ(state["js"]["q"].size(), model.joints.size());
  EXPECT_GE(state["js"]["seq"].get<int64_t>(), 0);
  EXPECT_LE(state["js"]["seq"].get<int64_t>(), last_seq.load());

  auto missing = client.Get("/no/such/page");
  ASSERT_TRUE(missing);
  EXPECT_EQ(missing->status, 404);

  // Twenty event streams for 1.5 s each, at once: each gets frames at the update rate.
  constexpr int kClients = 20;
  std::vector<int> events(kClients, 0);
  std::vector<std::thread> readers;
  for (int c = 0; c < kClients; ++c) {
    readers.emplace_back([&, c] {
      httplib::Client stream("127.0.0.1", server.port());
      stream.set_read_timeout(3, 0);
      const double end = monotonic_s() + 1.5;
      stream.Get("/events", [&](const char* data, std::size_t size) {
        for (std::size_t i = 0; i + 5 < size; ++i) {
          if (std::string_view(data + i, 6) == "data: ") ++events[static_cast<std::size_t>(c)];
        }
        return monotonic_s() < end;
      });
    });
  }
  for (std::thread& t : readers) t.join();
  for (int c = 0; c < kClients; ++c) EXPECT_GE(events[static_cast<std::size_t>(c)], 10) << "client " << c;

  const view::ViewServerStats stats = server.stats();
  EXPECT_GT(stats.messages, 100);
  EXPECT_GE(stats.clients_total, kClients);
  std::cout << "view server: " << stats.messages << " messages, " << stats.frames << " frames, "
            << stats.frames_sent << " sent to " << stats.clients_total << " streams, " << stats.clients_dropped
            << " dropped\n";
  publishing = false;
  publisher.join();
  server.stop();  // joins the LCM, frame and HTTP threads
  server.stop();  // idempotent
}

}  // namespace
}  // namespace trocar::integration
