// The bus's authentication on its own (no LCM): the system key file (what load refuses, how save
// writes it), the MAC (over the channel and every byte of a real encoding), BusSigner, ChannelAuth
// with one authorised writer (first, replay, reorder, a second live writer, a writer changed after
// a silence, a retired writer) and with many (independent orders, eviction), unsigned datagrams,
// and the wire layout: auth_t is the last 48 bytes of every trocar message type.
#include "trocar/service/bus_auth.hpp"

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <optional>
#include <string>
#include <tuple>
#include <vector>

#include "trocar/bridge_status_t.hpp"
#include "trocar/clearance_t.hpp"
#include "trocar/controller_request_t.hpp"
#include "trocar/error.hpp"
#include "trocar/heartbeat_t.hpp"
#include "trocar/incision_t.hpp"
#include "trocar/joint_command_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/plan_t.hpp"
#include "trocar/rcm_status_t.hpp"
#include "trocar/safety_command_t.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/scenario_status_t.hpp"
#include "trocar/tool_motion_t.hpp"

namespace trocar::service {
namespace {

namespace fs = std::filesystem;

constexpr const char* kChannel = "TROCAR_JOINT_COMMAND";
constexpr int64_t kS = 1'000'000;  // [us]
// Writer ids with many bits set, so that no single flipped bit makes one 0 (= unsigned).
constexpr int64_t kWriterA = 0x5a5a5a5a5a5a5a5a;
constexpr int64_t kWriterB = 0x3c3c3c3c3c3c3c3c;

bool contains(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

BusKey key_of(uint8_t fill) {
  std::array<uint8_t, kKeySize> bytes{};
  for (std::size_t i = 0; i < bytes.size(); ++i) bytes[i] = static_cast<uint8_t>(fill + i);
  return BusKey::from_bytes(bytes);
}

//! A real joint command, encoded with room for its (still empty) auth tail.
std::vector<uint8_t> encoded_command(int64_t seq = 1) {
  joint_command_t msg{};
  msg.utime = 1'700'000'000'000'000;
  msg.seq = seq;
  msg.mode = joint_command_t::MODE_RCM;
  msg.source_seq = 7;
  msg.num_joints = 6;
  msg.positions = {0.1, 0.2, 0.3, 0.4, 0.5, 0.6};
  msg.velocities.assign(6, 0.0);
  std::vector<uint8_t> bytes(static_cast<std::size_t>(msg.getEncodedSize()));
  EXPECT_EQ(msg.encode(bytes.data(), 0, static_cast<int>(bytes.size())), static_cast<int>(bytes.size()));
  return bytes;
}

//! encoded_command() signed by `signer` on `channel`.
std::vector<uint8_t> signed_command(BusSigner& signer, const std::string& channel = kChannel) {
  std::vector<uint8_t> bytes = encoded_command();
  EXPECT_TRUE(signer.sign(channel, bytes.data(), bytes.size()));
  return bytes;
}

AuthOutcome check(ChannelAuth& auth, const BusKey& key, const std::vector<uint8_t>& bytes, int64_t now,
                  const std::string& channel = kChannel) {
  return auth.check(key, channel, bytes.data(), bytes.size(), now);
}

// --- the key file ----------------------------------------------------------------------------------

class BusKeyFile : public testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("trocar_bus_auth_test_" + std::to_string(::getpid()) + "_" +
                                        testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  //! Writes `text` to `name` in the test directory with `mode`; returns the path.
  std::string write(const std::string& name, const std::string& text, mode_t mode = 0600) {
    const std::string path = (dir_ / name).string();
    std::ofstream(path) << text;
    EXPECT_EQ(::chmod(path.c_str(), mode), 0);
    return path;
  }
  //! The ConfigError message BusKey::load(path) throws ("" when it loads).
  static std::string load_error(const std::string& path) {
    try {
      (void)BusKey::load(path);
    } catch (const ConfigError& e) {
      return e.what();
    }
    return "";
  }

  fs::path dir_;
  const std::string hex_ = std::string(64, 'a');
};

TEST_F(BusKeyFile, LoadRefusesAMissingFileNamingThePathAndHowToMakeOne) {
  const std::string path = (dir_ / "none.key").string();
  const std::string why = load_error(path);
  EXPECT_TRUE(contains(why, path)) << why;
  EXPECT_TRUE(contains(why, "trocar keys init")) << why;
}

TEST_F(BusKeyFile, LoadRefusesAKeyThatGroupOrOthersCanRead) {
  for (const mode_t mode : {mode_t{0644}, mode_t{0640}, mode_t{0604}, mode_t{0660}, mode_t{0602}}) {
    const std::string path = write("open.key", hex_ + "\n", mode);
    const std::string why = load_error(path);
    char text[8];
    std::snprintf(text, sizeof text, "%04o", static_cast<unsigned>(mode));
    EXPECT_TRUE(contains(why, std::string("mode ") + text)) << why;
    EXPECT_TRUE(contains(why, "chmod 600")) << why;
  }
  EXPECT_EQ(load_error(write("owner.key", hex_ + "\n", 0600)), "");
  EXPECT_EQ(load_error(write("readonly.key", hex_ + "\n", 0400)), "");
}

TEST_F(BusKeyFile, LoadRefusesWrongLengthNonHexAndEmptyContent) {
  for (const std::string& text : {std::string(63, 'a'), std::string(65, 'a'), std::string(62, 'a') + "zz",
                                  std::string(""), std::string(32, 'a') + " " + std::string(31, 'a')}) {
    const std::string why = load_error(write("bad.key", text + "\n"));
    EXPECT_FALSE(why.empty()) << "'" << text << "' loaded";
    EXPECT_TRUE(contains(why, "bad.key")) << why;
  }
  EXPECT_TRUE(contains(load_error(write("short.key", std::string(63, 'a') + "\n")), "expected 64 hex digits"));
}

TEST_F(BusKeyFile, LoadRefusesADirectory) {
  const fs::path sub = dir_ / "sub.key";
  fs::create_directories(sub);
  ::chmod(sub.c_str(), 0700);
  EXPECT_TRUE(contains(load_error(sub.string()), "not a regular file"));
}

TEST_F(BusKeyFile, LoadRefusesAKeyOwnedByAnotherUser) {
  if (::geteuid() != 0) GTEST_SKIP() << "needs root to give a file to another uid";
  const std::string path = write("theirs.key", hex_ + "\n");
  ASSERT_EQ(::chown(path.c_str(), 12345, 12345), 0);
  const std::string why = load_error(path);
  EXPECT_TRUE(contains(why, "owned by uid 12345")) << why;
}

TEST_F(BusKeyFile, SaveWritesOneHexLineReadableByItsOwnerOnlyAndLoadReadsTheSameKey) {
  const BusKey key = BusKey::generate();
  const std::string path = (dir_ / "new" / "dir" / "bus.key").string();
  key.save(path, false);
  struct stat st {};
  ASSERT_EQ(::stat(path.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 07777, 0600U);
  ASSERT_EQ(::stat((dir_ / "new" / "dir").c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 077, 0U) << "the directories made for it are the owner's only";
  std::ifstream in(path);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  ASSERT_EQ(text.size(), 65U);
  EXPECT_EQ(text.back(), '\n');
  EXPECT_EQ(text.find_first_not_of("0123456789abcdef"), 64U);
  EXPECT_EQ(BusKey::load(path).fingerprint(), key.fingerprint());
  for (const auto& entry : fs::directory_iterator(dir_ / "new" / "dir")) {
    EXPECT_EQ(entry.path().filename(), "bus.key") << "temporary file left behind";
  }
}

TEST_F(BusKeyFile, SaveRefusesToReplaceAKeyWithoutTheFlagAndReplacesItAtomicallyWithIt) {
  const std::string path = (dir_ / "bus.key").string();
  const BusKey first = BusKey::generate();
  first.save(path, false);
  struct stat before {};
  ASSERT_EQ(::stat(path.c_str(), &before), 0);
  const BusKey second = BusKey::generate();
  try {
    second.save(path, false);
    FAIL() << "expected a ConfigError";
  } catch (const ConfigError& e) {
    EXPECT_TRUE(contains(e.what(), "exists already")) << e.what();
  }
  EXPECT_EQ(BusKey::load(path).fingerprint(), first.fingerprint()) << "the refused save changed nothing";
  second.save(path, true);
  EXPECT_EQ(BusKey::load(path).fingerprint(), second.fingerprint());
  struct stat after {};
  ASSERT_EQ(::stat(path.c_str(), &after), 0);
  // Renamed over the old file, never rewritten in place: a reader sees the old key or the new one.
  EXPECT_NE(after.st_ino, before.st_ino);
  EXPECT_EQ(after.st_mode & 07777, 0600U);
}

TEST(BusKey, GeneratedKeysDifferAndFingerprintsNameThemWithoutTheKey) {
  const BusKey a = BusKey::generate();
  const BusKey b = BusKey::generate();
  EXPECT_NE(a.fingerprint(), b.fingerprint());
  EXPECT_EQ(a.fingerprint().size(), 8U);
  EXPECT_EQ(key_of(1).fingerprint(), key_of(1).fingerprint());
}

TEST(BusKey, PathComesFromTheFlagThenTroCarKeyFileThenXdgThenHome) {
  const auto saved = [](const char* name) {
    const char* v = std::getenv(name);
    return v != nullptr ? std::optional<std::string>(v) : std::nullopt;
  };
  const auto restore = [](const char* name, const std::optional<std::string>& v) {
    if (v) {
      setenv(name, v->c_str(), 1);
    } else {
      unsetenv(name);
    }
  };
  const auto key_env = saved("TROCAR_KEY_FILE");
  const auto xdg = saved("XDG_CONFIG_HOME");
  const auto home = saved("HOME");
  setenv("TROCAR_KEY_FILE", "/env/bus.key", 1);
  setenv("XDG_CONFIG_HOME", "/xdg", 1);
  setenv("HOME", "/home/op", 1);
  EXPECT_EQ(resolve_key_path("/flag/bus.key"), "/flag/bus.key");
  EXPECT_EQ(resolve_key_path(""), "/env/bus.key");
  unsetenv("TROCAR_KEY_FILE");
  EXPECT_EQ(resolve_key_path(""), "/xdg/trocar/bus.key");
  unsetenv("XDG_CONFIG_HOME");
  EXPECT_EQ(resolve_key_path(""), "/home/op/.config/trocar/bus.key");
  restore("TROCAR_KEY_FILE", key_env);
  restore("XDG_CONFIG_HOME", xdg);
  restore("HOME", home);
}

// --- the MAC ------------------------------------------------------------------------------------

TEST(BusMac, CoversTheChannelTheSameBytesOnAnotherChannelFail) {
  const BusKey key = key_of(1);
  BusSigner signer(key, kWriterA);
  const std::vector<uint8_t> bytes = signed_command(signer);
  EXPECT_TRUE(mac_valid(key, kChannel, bytes.data(), bytes.size()));
  EXPECT_FALSE(mac_valid(key, "TROCAR_JOINT_COMMAND2", bytes.data(), bytes.size()));
  EXPECT_FALSE(mac_valid(key, "ARM2_TROCAR_JOINT_COMMAND", bytes.data(), bytes.size()));
  ChannelAuth auth;
  EXPECT_EQ(check(auth, key, bytes, 0, "ARM2_TROCAR_JOINT_COMMAND").verdict.reason, Reject::kBadMac);
  EXPECT_TRUE(check(auth, key, bytes, 0).verdict.ok());
}

TEST(BusMac, CoversEveryByteOfARealEncodingFlipAnyAndTheMacFails) {
  const BusKey key = key_of(1);
  BusSigner signer(key, kWriterA);
  const std::vector<uint8_t> good = signed_command(signer);
  for (std::size_t i = 0; i < good.size(); ++i) {
    for (const uint8_t flip : {uint8_t{0x01}, uint8_t{0x80}}) {
      std::vector<uint8_t> bytes = good;
      bytes[i] ^= flip;
      EXPECT_FALSE(mac_valid(key, kChannel, bytes.data(), bytes.size())) << "byte " << i << " of " << good.size();
      ChannelAuth auth;
      EXPECT_EQ(check(auth, key, bytes, 0).verdict.reason, Reject::kBadMac) << "byte " << i;
    }
  }
}

TEST(BusMac, AnotherKeyFailsAndItsMessagesAreBadMacNamingTheClaimedWriter) {
  BusSigner forger(key_of(2), kWriterB);
  const std::vector<uint8_t> bytes = signed_command(forger);
  ChannelAuth auth;
  const AuthOutcome out = check(auth, key_of(1), bytes, 0);
  EXPECT_EQ(out.verdict.reason, Reject::kBadMac);
  EXPECT_TRUE(contains(out.verdict.what(), writer_name(kWriterB))) << out.verdict.what();
  EXPECT_EQ(auth.authorised(), 0) << "nothing is remembered of a message whose MAC fails";
}

TEST(BusMac, ForgedTailNamingTheAuthorisedWriterMovesNothing) {
  const BusKey key = key_of(1);
  BusSigner writer(key, kWriterA);
  ChannelAuth auth;
  ASSERT_TRUE(check(auth, key, signed_command(writer), 0).verdict.ok());
  BusSigner forger(key_of(2), kWriterA);  // the same id, no key
  std::vector<uint8_t> scratch = encoded_command();
  for (int i = 0; i < 1000; ++i) (void)forger.sign(kChannel, scratch.data(), scratch.size());  // counter 1001 next
  EXPECT_EQ(check(auth, key, signed_command(forger), 10).verdict.reason, Reject::kBadMac);
  EXPECT_TRUE(check(auth, key, signed_command(writer), 20).verdict.ok()) << "the real counter is still in order";
}

// --- BusSigner -----------------------------------------------------------------------------------

TEST(BusSigner, DrawsANonzeroWriterPerProcessAndCountsEachChannelFromOne) {
  const BusKey key = key_of(1);
  BusSigner a(key);
  BusSigner b(key);
  EXPECT_NE(a.writer(), 0);
  EXPECT_NE(a.writer(), b.writer());
  std::vector<uint8_t> bytes = encoded_command();
  for (int i = 1; i <= 3; ++i) {
    ASSERT_TRUE(a.sign("X", bytes.data(), bytes.size()));
    const std::optional<AuthTail> tail = read_auth_tail(bytes.data(), bytes.size());
    ASSERT_TRUE(tail.has_value());
    EXPECT_EQ(tail->writer, a.writer());
    EXPECT_EQ(tail->counter, i);
  }
  ASSERT_TRUE(a.sign("Y", bytes.data(), bytes.size()));
  EXPECT_EQ(read_auth_tail(bytes.data(), bytes.size())->counter, 1);
  EXPECT_EQ(a.counter("X"), 3);
  EXPECT_EQ(a.counter("Y"), 1);
  EXPECT_EQ(a.counter("Z"), 0);
}

TEST(BusSigner, RefusesADatagramTooShortToHoldAFingerprintAndATail) {
  BusSigner signer(key_of(1));
  std::vector<uint8_t> bytes(8 + kAuthTailSize - 1);
  EXPECT_FALSE(signer.sign(kChannel, bytes.data(), bytes.size()));
  EXPECT_FALSE(read_auth_tail(bytes.data(), bytes.size()).has_value());
  bytes.push_back(0);
  EXPECT_TRUE(signer.sign(kChannel, bytes.data(), bytes.size()));
}

// --- ChannelAuth, one authorised writer ------------------------------------------------------------

//! One system key and two key holders, A and B.
class ChannelAuthTest : public testing::Test {
 protected:
  const BusKey key = key_of(1);
  BusSigner a{key, kWriterA};
  BusSigner b{key, kWriterB};
};
using ChannelAuthSingle = ChannelAuthTest;
using ChannelAuthMany = ChannelAuthTest;

TEST_F(ChannelAuthSingle, FirstWriterBecomesTheAuthorisedOne) {
  ChannelAuth auth;
  EXPECT_EQ(auth.policy(), WriterPolicy::kSingle);
  const AuthOutcome out = check(auth, key, signed_command(a), 0);
  EXPECT_TRUE(out.verdict.ok()) << out.verdict.what();
  EXPECT_EQ(out.event, WriterEvent::kFirst);
  EXPECT_EQ(out.tail.writer, kWriterA);
  EXPECT_EQ(out.tail.counter, 1);
  EXPECT_EQ(auth.authorised(), kWriterA);
  EXPECT_EQ(check(auth, key, signed_command(a), 1).event, WriterEvent::kSame);
}

TEST_F(ChannelAuthSingle, ReplayedAndReorderedDatagramsAreReplayed) {
  ChannelAuth auth;
  const std::vector<uint8_t> first = signed_command(a);
  const std::vector<uint8_t> second = signed_command(a);
  const std::vector<uint8_t> third = signed_command(a);
  ASSERT_TRUE(check(auth, key, first, 0).verdict.ok());
  ASSERT_TRUE(check(auth, key, third, 1).verdict.ok());
  const AuthOutcome reordered = check(auth, key, second, 2);  // arrived after a later one
  EXPECT_EQ(reordered.verdict.reason, Reject::kReplayed);
  EXPECT_TRUE(contains(reordered.verdict.what(), "counter 2")) << reordered.verdict.what();
  EXPECT_TRUE(contains(reordered.verdict.what(), "last accepted 3")) << reordered.verdict.what();
  EXPECT_EQ(check(auth, key, third, 3).verdict.reason, Reject::kReplayed) << "the same counter again";
  EXPECT_TRUE(check(auth, key, signed_command(a), 4).verdict.ok());
}

TEST_F(ChannelAuthSingle, SecondLiveWriterIsRejectedNamingBothWriters) {
  ChannelAuth auth;
  ASSERT_TRUE(check(auth, key, signed_command(a), 0).verdict.ok());
  for (const int64_t t : {int64_t{1}, kS / 2, kS}) {  // heard within the live window: live
    const AuthOutcome out = check(auth, key, signed_command(b), t);
    EXPECT_EQ(out.verdict.reason, Reject::kSecondWriter) << t;
    EXPECT_EQ(out.other_writer, kWriterA);
    EXPECT_EQ(out.tail.writer, kWriterB);
    EXPECT_TRUE(contains(out.verdict.what(), writer_name(kWriterA))) << out.verdict.what();
    EXPECT_TRUE(contains(out.verdict.what(), writer_name(kWriterB))) << out.verdict.what();
  }
  EXPECT_EQ(auth.authorised(), kWriterA);
  // The second writer's attempts do not refresh the first one's liveness, nor its own.
  EXPECT_TRUE(check(auth, key, signed_command(a), kS).verdict.ok());
}

TEST_F(ChannelAuthSingle, WriterChangedAfterMoreThanOneSecondOfSilenceReplacesTheOldOne) {
  ChannelAuth auth;
  ASSERT_TRUE(check(auth, key, signed_command(a), 0).verdict.ok());
  const AuthOutcome out = check(auth, key, signed_command(b), kS + 1);
  EXPECT_TRUE(out.verdict.ok()) << out.verdict.what();
  EXPECT_EQ(out.event, WriterEvent::kChanged);
  EXPECT_EQ(out.other_writer, kWriterA);
  EXPECT_EQ(auth.authorised(), kWriterB);
  EXPECT_EQ(check(auth, key, signed_command(b), kS + 2).event, WriterEvent::kSame);
}

TEST_F(ChannelAuthSingle, RetiredWritersOldMessagesAreReplayedAndNewerOnesASecondWriter) {
  ChannelAuth auth;
  const std::vector<uint8_t> first_of_a = signed_command(a);
  ASSERT_TRUE(check(auth, key, first_of_a, 0).verdict.ok());
  const std::vector<uint8_t> recorded = signed_command(a);  // a message of A delivered late
  ASSERT_EQ(check(auth, key, signed_command(b), 2 * kS).event, WriterEvent::kChanged);
  // Its last accepted message again is a recording; one newer than that is A still writing.
  const AuthOutcome replayed = check(auth, key, first_of_a, 2 * kS + 1);
  EXPECT_EQ(replayed.verdict.reason, Reject::kReplayed);
  EXPECT_TRUE(contains(replayed.verdict.what(), "was replaced")) << replayed.verdict.what();
  const AuthOutcome late = check(auth, key, recorded, 2 * kS + 2);
  EXPECT_EQ(late.verdict.reason, Reject::kSecondWriter) << late.verdict.what();
  // A writing again with newer counters was only quiet: a second live writer, never authorised again.
  const AuthOutcome again = check(auth, key, signed_command(a), 10 * kS);
  EXPECT_EQ(again.verdict.reason, Reject::kSecondWriter);
  EXPECT_TRUE(contains(again.verdict.what(), "writes again")) << again.verdict.what();
  EXPECT_EQ(again.other_writer, kWriterB);
  EXPECT_EQ(auth.authorised(), kWriterB);
}

TEST_F(ChannelAuthSingle, UnsignedDatagramsAreUnsigned) {
  ChannelAuth auth;
  const std::vector<uint8_t> plain = encoded_command();  // what a plain lcm publisher sends: writer 0
  EXPECT_EQ(check(auth, key, plain, 0).verdict.reason, Reject::kUnsigned);
  EXPECT_EQ(check(auth, key, std::vector<uint8_t>(8 + kAuthTailSize - 1, 0xff), 0).verdict.reason, Reject::kUnsigned);
  EXPECT_EQ(check(auth, key, {}, 0).verdict.reason, Reject::kUnsigned);
  EXPECT_EQ(auth.authorised(), 0);
}

// --- ChannelAuth, many writers ---------------------------------------------------------------------

TEST_F(ChannelAuthMany, EveryWriterIsInItsOwnOrderAndNoneIsASecondWriter) {
  ChannelAuth auth(WriterPolicy::kMany);
  EXPECT_EQ(auth.authorised(), 0);
  const std::vector<uint8_t> a1 = signed_command(a);
  EXPECT_EQ(check(auth, key, a1, 0).event, WriterEvent::kFirst);
  EXPECT_EQ(check(auth, key, signed_command(b), 1).event, WriterEvent::kFirst);
  for (int i = 0; i < 5; ++i) {
    EXPECT_TRUE(check(auth, key, signed_command(a), 2 + i).verdict.ok());
    EXPECT_TRUE(check(auth, key, signed_command(b), 2 + i).verdict.ok());
  }
  EXPECT_EQ(check(auth, key, a1, 10).verdict.reason, Reject::kReplayed);
}

TEST_F(ChannelAuthMany, TheLeastRecentlyHeardWriterIsForgottenFirstAndComesBackInItsOrder) {
  ChannelAuth auth(WriterPolicy::kMany);
  std::vector<BusSigner> signers;
  for (std::size_t i = 0; i <= ChannelAuth::kWriters; ++i)
    signers.emplace_back(key, kWriterA + static_cast<int64_t>(i));
  std::vector<std::vector<uint8_t>> first;
  for (std::size_t i = 0; i < ChannelAuth::kWriters; ++i) {
    first.push_back(signed_command(signers[i]));
    ASSERT_TRUE(check(auth, key, first.back(), static_cast<int64_t>(i)).verdict.ok());
  }
  // Writer 0 is heard again: writer 1 is now the least recent.
  ASSERT_TRUE(check(auth, key, signed_command(signers[0]), 100).verdict.ok());
  const std::size_t last = ChannelAuth::kWriters;
  ASSERT_TRUE(check(auth, key, signed_command(signers[last]), 101).verdict.ok());  // one writer too many
  // Writer 1 was pushed out with its last counter: its recorded message stays refused, a newer one
  // brings it back (a 33rd live heartbeat writer is not locked out).
  EXPECT_EQ(check(auth, key, first[1], 102).verdict.reason, Reject::kReplayed);
  EXPECT_TRUE(check(auth, key, signed_command(signers[1]), 102).verdict.ok());
  EXPECT_EQ(check(auth, key, first[1], 102).verdict.reason, Reject::kReplayed);
  // Everyone else kept their order.
  EXPECT_EQ(check(auth, key, first[0], 103).verdict.reason, Reject::kReplayed);
  EXPECT_EQ(check(auth, key, first[2], 103).verdict.reason, Reject::kReplayed);
  EXPECT_TRUE(check(auth, key, signed_command(signers[0]), 104).verdict.ok());
  EXPECT_TRUE(check(auth, key, signed_command(signers[2]), 104).verdict.ok());
}

// --- layout: auth_t ends every message -------------------------------------------------------------

using AllTypes =
    std::tuple<bridge_status_t, clearance_t, controller_request_t, heartbeat_t, incision_t, joint_command_t,
               joint_state_t, plan_t, rcm_status_t, safety_command_t, safety_t, scenario_status_t, tool_motion_t>;

int64_t be64(const uint8_t* p) {
  uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v = (v << 8) | p[i];
  return static_cast<int64_t>(v);
}

template <typename T>
void expect_auth_is_the_last_field() {
  const BusKey key = key_of(9);
  BusSigner signer(key, kWriterA);
  const T msg{};
  std::vector<uint8_t> bytes(static_cast<std::size_t>(msg.getEncodedSize()));
  ASSERT_EQ(msg.encode(bytes.data(), 0, static_cast<int>(bytes.size())), static_cast<int>(bytes.size()))
      << T::getTypeName();
  (void)signer.sign("LAYOUT", bytes.data(), bytes.size());  // counter 1, so the signed one is counter 2
  ASSERT_TRUE(signer.sign("LAYOUT", bytes.data(), bytes.size())) << T::getTypeName();
  const uint8_t* tail = bytes.data() + bytes.size() - kAuthTailSize;
  EXPECT_EQ(be64(tail), kWriterA) << T::getTypeName();
  EXPECT_EQ(be64(tail + 8), 2) << T::getTypeName();
  std::array<uint8_t, kMacSize> mac{};
  compute_mac(key, "LAYOUT", bytes.data(), bytes.size(), mac.data());
  EXPECT_TRUE(std::equal(mac.begin(), mac.end(), tail + 16)) << T::getTypeName();
  T out{};
  ASSERT_EQ(out.decode(bytes.data(), 0, static_cast<int>(bytes.size())), static_cast<int>(bytes.size()))
      << T::getTypeName();
  EXPECT_EQ(out.auth.writer, kWriterA) << T::getTypeName() << ": auth_t is not the last field";
  EXPECT_EQ(out.auth.counter, 2) << T::getTypeName();
  EXPECT_TRUE(std::equal(mac.begin(), mac.end(), out.auth.mac)) << T::getTypeName();
}

template <typename... Ts>
void expect_auth_is_the_last_field_of(std::tuple<Ts...>*) {
  (expect_auth_is_the_last_field<Ts>(), ...);
}

// --- WriterRoster: one clear accepts a restarted process on all its channels -----------------

//! What ChannelAuth says of a message: `event` (accepted) or a second live writer.
AuthOutcome outcome(int64_t writer, WriterEvent event, bool second_live = false) {
  AuthOutcome out;
  out.tail.writer = writer;
  out.event = event;
  if (second_live) out.verdict = Verdict::reject(Reject::kSecondWriter, "second");
  return out;
}

TEST(WriterRoster, AClearAcceptsTheWritersLiveThenAndNoneHeardLaterOrSilent) {
  WriterRoster roster;  // live window 1 s
  roster.heard(0xA, 0);          // silent for 2 s at the clear: gone
  roster.heard(0xB, 1'200'000);  // heard 0.8 s before the clear (a heartbeat)
  roster.heard(0xC, 2'000'000);
  EXPECT_TRUE(roster.is_fault(outcome(0xB, WriterEvent::kChanged))) << "no clear yet";
  EXPECT_EQ(roster.accept_live(2'000'000), 2u);
  EXPECT_FALSE(roster.accepted(0xA));
  EXPECT_TRUE(roster.accepted(0xB));
  EXPECT_TRUE(roster.accepted(0xC));
  roster.heard(0xD, 2'100'000);  // a writer first heard after the clear needs a clear of its own
  EXPECT_FALSE(roster.accepted(0xD));
  EXPECT_FALSE(roster.is_fault(outcome(0xB, WriterEvent::kChanged)));
  EXPECT_TRUE(roster.is_fault(outcome(0xD, WriterEvent::kChanged)));
  EXPECT_TRUE(roster.is_fault(outcome(0xA, WriterEvent::kChanged)));
  // A second live writer is a fault whoever it is; first writers and known ones never are.
  EXPECT_TRUE(roster.is_fault(outcome(0xB, WriterEvent::kSame, true)));
  EXPECT_FALSE(roster.is_fault(outcome(0xD, WriterEvent::kFirst)));
  EXPECT_FALSE(roster.is_fault(outcome(0xD, WriterEvent::kSame)));
}

TEST(WriterRoster, TheNextClearReplacesTheAcceptedWritersByThoseLiveThen) {
  WriterRoster roster;
  roster.heard(0xB, 0);
  roster.accept_live(0);
  ASSERT_TRUE(roster.accepted(0xB));
  roster.heard(0xC, 5'000'000);  // 0xB went away meanwhile
  EXPECT_EQ(roster.accept_live(5'000'000), 1u);
  EXPECT_FALSE(roster.accepted(0xB));
  EXPECT_TRUE(roster.accepted(0xC));
}

TEST(WriterRoster, IsBoundedTheLeastRecentlyHeardWriterForgottenFirst) {
  WriterRoster roster;
  const auto n = static_cast<int64_t>(WriterRoster::kHeard);
  for (int64_t w = 1; w <= n + 1; ++w) roster.heard(w, w);  // one more than it holds
  EXPECT_EQ(roster.accept_live(n + 1), WriterRoster::kHeard);
  EXPECT_FALSE(roster.accepted(1)) << "the least recently heard was forgotten";
  EXPECT_TRUE(roster.accepted(2));
  EXPECT_TRUE(roster.accepted(n + 1));
}

TEST(BusLayout, TheLast48BytesOfEveryMessageTypeAreItsAuthWriterCounterAndMac) {
  expect_auth_is_the_last_field_of(static_cast<AllTypes*>(nullptr));
  static_assert(kAuthTailSize == 48);
}

}  // namespace
}  // namespace trocar::service
