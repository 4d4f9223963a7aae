// `trocar log info` orders each channel's messages per writer (auth.writer, auth.counter), so the
// heartbeat channel, written by every service, has no false gaps; with the system key it counts
// the messages without a valid MAC and keeps forged ones out of the real writer's order. Logs are
// synthesised with append_event and signed with BusSigner and a fixed key.

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <array>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "trocar/log_info.hpp"
#include "trocar/log_reader.hpp"
#include "trocar/service/bus_auth.hpp"

namespace fs = std::filesystem;
using namespace trocar;

namespace {

constexpr int64_t kT0 = 1'700'000'000'000'000;  // [us]
const char* const kHeartbeat = "TROCAR_HEARTBEAT";
const char* const kCommand = "TROCAR_JOINT_COMMAND";

service::BusKey key_of(uint8_t fill) {
  std::array<uint8_t, service::kKeySize> bytes{};
  bytes.fill(fill);
  return service::BusKey::from_bytes(bytes);
}

log::InfoKey info_key(const service::BusKey& key) { return {std::make_shared<const service::BusKey>(key), "test key"}; }

template <typename T>
std::vector<uint8_t> encode(const T& msg) {
  std::vector<uint8_t> bytes(static_cast<std::size_t>(msg.getEncodedSize()));
  msg.encode(bytes.data(), 0, static_cast<int>(bytes.size()));
  return bytes;
}

heartbeat_t heartbeat(const std::string& service, int64_t seq) {
  heartbeat_t m{};
  m.utime = kT0 + seq * 500'000;
  m.seq = seq;
  m.service = service;
  m.pid = 100;
  m.state = "running";
  m.rejections = "rejected=0";
  m.period = 0.5;
  return m;
}

joint_command_t command(int64_t seq) {
  joint_command_t m{};
  m.utime = kT0 + seq * 1'000;
  m.seq = seq;
  m.num_joints = 2;
  m.positions = {0.1, 0.2};
  m.velocities = {0.0, 0.0};
  return m;
}

//! A recording in the making: events appended in log-time order.
class Recording {
 public:
  //! `bytes` as the next event on `channel`.
  void add(const std::string& channel, const std::vector<uint8_t>& bytes) {
    log::append_event(out_, index_, kT0 + index_ * 1'000, channel, bytes.data(), static_cast<uint32_t>(bytes.size()));
    ++index_;
  }
  //! `msg` signed by `signer` on `channel`.
  template <typename T>
  void add_signed(service::BusSigner& signer, const std::string& channel, const T& msg) {
    std::vector<uint8_t> bytes = encode(msg);
    EXPECT_TRUE(signer.sign(channel, bytes.data(), bytes.size()));
    add(channel, bytes);
  }
  //! Writes the file; returns its path.
  std::string write(const std::string& name) const {
    const fs::path dir = fs::temp_directory_path() / ("trocar_log_info_writers_" + std::to_string(::getpid()));
    fs::create_directories(dir);
    const fs::path path = dir / name;
    std::ofstream f(path, std::ios::binary);
    f.write(reinterpret_cast<const char*>(out_.data()), static_cast<std::streamsize>(out_.size()));
    return path.string();
  }

 private:
  std::vector<uint8_t> out_;
  int64_t index_ = 0;
};

const char* const kServices[] = {"arm_sim", "distance_monitor", "rcm_controller", "planner", "hardware_bridge"};

}  // namespace

TEST(LogInfoWriters, HeartbeatsOfFiveServicesInterleavedHaveNoGapsAndFiveNamedWriters) {
  const service::BusKey key = key_of(0x11);
  std::vector<service::BusSigner> signers;
  for (int i = 0; i < 5; ++i) signers.emplace_back(key, 0x1000 + i);
  Recording rec;
  // Each service's seq and counter run on their own; on one channel they interleave, which a
  // per-channel seq order read as a gap or a step back at nearly every message.
  for (int64_t beat = 0; beat < 60; ++beat) {
    for (int i = 0; i < 5; ++i) rec.add_signed(signers[i], kHeartbeat, heartbeat(kServices[i], beat + 7 * i));
  }
  const log::LogInfo info = log::analyze_log(rec.write("five.lcm"), {}, info_key(key));
  const log::ChannelInfo* c = info.find(kHeartbeat);
  ASSERT_NE(c, nullptr);
  EXPECT_EQ(c->count, 300);
  EXPECT_EQ(c->writers, 5);
  EXPECT_EQ(c->seq_gaps, 0);
  EXPECT_EQ(c->seq_missing, 0);
  EXPECT_EQ(c->duplicates, 0);
  EXPECT_EQ(c->late, 0);
  EXPECT_EQ(c->bad_mac, 0);
  const auto writers = info.writers_of(kHeartbeat);
  ASSERT_EQ(writers.size(), 5U);
  for (int i = 0; i < 5; ++i) {
    EXPECT_EQ(writers[static_cast<std::size_t>(i)]->writer, 0x1000 + i);
    EXPECT_EQ(writers[static_cast<std::size_t>(i)]->service, kServices[i]);
    EXPECT_EQ(writers[static_cast<std::size_t>(i)]->first_counter, 1);
    EXPECT_EQ(writers[static_cast<std::size_t>(i)]->last_counter, 60);
  }
  std::ostringstream text;
  log::print_info(info, text);
  EXPECT_NE(text.str().find("0000000000001002  rcm_controller"), std::string::npos) << text.str();
  EXPECT_NE(text.str().find("MACs      checked with test key: 0 message(s) without a valid MAC"), std::string::npos)
      << text.str();
}

TEST(LogInfoWriters, ALostMessageIsAGapOfItsWriterOnlyAndAWriterOnOtherChannelsIsNamedByItsHeartbeat) {
  const service::BusKey key = key_of(0x22);
  service::BusSigner controller(key, 0x0c0c0c0c0c0c0c0c);
  service::BusSigner arm(key, 0x0a0a0a0a0a0a0a0a);
  Recording rec;
  for (int64_t i = 0; i < 100; ++i) {
    std::vector<uint8_t> bytes = encode(command(i));
    ASSERT_TRUE(controller.sign(kCommand, bytes.data(), bytes.size()));
    if (i != 40 && i != 41) rec.add(kCommand, bytes);  // two commands the recorder never got
    if (i % 20 == 0) {
      rec.add_signed(controller, kHeartbeat, heartbeat("rcm_controller", i / 20));
      rec.add_signed(arm, kHeartbeat, heartbeat("arm_sim", i / 20));
    }
  }
  const log::LogInfo info = log::analyze_log(rec.write("lost.lcm"), {}, info_key(key));
  const auto commands = info.writers_of(kCommand);
  ASSERT_EQ(commands.size(), 1U);
  EXPECT_EQ(commands[0]->gaps, 1);
  EXPECT_EQ(commands[0]->missing, 2);
  EXPECT_EQ(commands[0]->service, "rcm_controller") << "its writer id is the controller's heartbeat writer";
  EXPECT_EQ(info.find(kHeartbeat)->seq_gaps, 0);
  EXPECT_EQ(info.find(kHeartbeat)->writers, 2);
}

TEST(LogInfoWriters, DuplicatesAndLateArrivalsAreCountedApartAndFillNoGap) {
  const service::BusKey key = key_of(0x33);
  service::BusSigner signer(key, 0x42);
  std::vector<std::vector<uint8_t>> signed_commands;
  for (int64_t i = 0; i < 10; ++i) {
    signed_commands.push_back(encode(command(i)));
    ASSERT_TRUE(signer.sign(kCommand, signed_commands.back().data(), signed_commands.back().size()));
  }
  Recording rec;
  // Counters 1 2 4 3 5 5 6 7 8 9 10 2: 4 before 3 (reordered), 5 twice, 2 again at the end (a replay).
  for (int order : {0, 1, 3, 2, 4, 4, 5, 6, 7, 8, 9, 1})
    rec.add(kCommand, signed_commands[static_cast<std::size_t>(order)]);
  const log::LogInfo info = log::analyze_log(rec.write("dup.lcm"), {}, info_key(key));
  const log::ChannelInfo* c = info.find(kCommand);
  ASSERT_NE(c, nullptr);
  EXPECT_EQ(c->count, 12);
  EXPECT_EQ(c->writers, 1);
  EXPECT_EQ(c->seq_gaps, 1) << "4 after 2 was a jump when it arrived";
  EXPECT_EQ(c->seq_missing, 0) << "3 came later";
  EXPECT_EQ(c->late, 1);
  EXPECT_EQ(c->duplicates, 2);
  EXPECT_NE(log::info_json(info).find("\"duplicates\": 2"), std::string::npos);
}

TEST(LogInfoWriters, ForgedMessagesWithoutTheKeyAreBadMacsAndLeaveTheRealWritersOrderAlone) {
  const service::BusKey key = key_of(0x44);
  service::BusSigner controller(key, 0x0c0c0c0c0c0c0c0c);
  service::BusSigner rogue(key_of(0x99), 0x0c0c0c0c0c0c0c0c);  // claims the controller's writer id
  Recording rec;
  for (int64_t i = 0; i < 20; ++i) {
    rec.add_signed(controller, kCommand, command(i));
    if (i == 10) {
      joint_command_t forged = command(1000);
      std::vector<uint8_t> bytes = encode(forged);
      ASSERT_TRUE(rogue.sign(kCommand, bytes.data(), bytes.size()));
      bytes[bytes.size() - service::kAuthTailSize + 15] = 0x7f;  // counter 127, ahead of the real one
      rec.add(kCommand, bytes);
      rec.add(kCommand, encode(forged));  // and one with no tail at all
    }
  }
  const std::string path = rec.write("forged.lcm");

  const log::LogInfo checked = log::analyze_log(path, {}, info_key(key));
  const log::ChannelInfo* c = checked.find(kCommand);
  ASSERT_NE(c, nullptr);
  EXPECT_EQ(c->bad_mac, 1);
  EXPECT_EQ(c->unsigned_messages, 1);
  EXPECT_EQ(checked.bad_mac, 1);
  const auto real = checked.writers_of(kCommand);
  ASSERT_EQ(real.size(), 2U) << "the controller, and the unsigned message's own group";
  EXPECT_EQ(real[0]->writer, 0x0c0c0c0c0c0c0c0c);
  EXPECT_EQ(real[0]->count, 20);
  EXPECT_EQ(real[0]->gaps, 0) << "the forged counter is not in the controller's order";
  EXPECT_EQ(real[1]->writer, 0);
  std::ostringstream text;
  log::print_info(checked, text);
  EXPECT_NE(text.str().find("2 message(s) without a valid MAC (1 unsigned, 1 bad MAC)"), std::string::npos)
      << text.str();
  EXPECT_NE(text.str().find("claims writer 0c0c0c0c0c0c0c0c"), std::string::npos) << text.str();

  // Without the key nothing tells the forged message apart: said so, and its jump is counted.
  const log::LogInfo unchecked = log::analyze_log(path, {}, log::InfoKey{nullptr, "no key at /nowhere"});
  EXPECT_FALSE(unchecked.macs_checked);
  EXPECT_GT(unchecked.find(kCommand)->seq_gaps, 0);
  std::ostringstream plain;
  log::print_info(unchecked, plain);
  EXPECT_NE(plain.str().find("MACs      NOT checked (no key at /nowhere)"), std::string::npos) << plain.str();
  EXPECT_NE(log::info_json(unchecked).find("\"bad_mac\": null"), std::string::npos);
}

TEST(LogInfoWriters, TheKeyIsFoundByFlagOrEnvironmentAndAnUnsafeOrMissingOneIsSaidNotUsed) {
  const fs::path dir = fs::temp_directory_path() / ("trocar_log_info_key_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string good = (dir / "bus.key").string();
  fs::remove(good);
  key_of(0x55).save(good, true);
  log::InfoKey found = log::find_info_key(good);
  ASSERT_NE(found.key, nullptr) << found.note;
  EXPECT_NE(found.note.find(good + " (fingerprint " + key_of(0x55).fingerprint() + ")"), std::string::npos)
      << found.note;

  ASSERT_EQ(::chmod(good.c_str(), 0644), 0);
  found = log::find_info_key(good);
  EXPECT_EQ(found.key, nullptr);
  EXPECT_NE(found.note.find("mode 0644"), std::string::npos) << found.note;

  found = log::find_info_key((dir / "missing.key").string());
  EXPECT_EQ(found.key, nullptr);
  EXPECT_NE(found.note.find("missing.key"), std::string::npos) << found.note;
  fs::remove_all(dir);
}
