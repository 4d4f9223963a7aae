// The per-run session key on its own (no LCM): how it is derived from the system key and a nonce
// (deterministic, a known answer computed outside libsodium, different per nonce and from the
// system key), that a message of one session is a bad MAC in another, how a session is named
// (--session, $TROCAR_BUS_SESSION, a file beside a recording) and what is refused, and which key
// load_bus_key gives.
#include "trocar/service/session_key.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <array>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <optional>
#include <string>
#include <vector>

#include "trocar/error.hpp"
#include "trocar/joint_command_t.hpp"

namespace trocar::service {
namespace {

namespace fs = std::filesystem;

constexpr const char* kChannel = "TROCAR_JOINT_COMMAND";
constexpr const char* kNonceHex = "a0a1a2a3a4a5a6a7a8a9aaabacadaeaf";

bool contains(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

//! The system key 10 11 12 ... 2f.
BusKey system_key() {
  std::array<uint8_t, kKeySize> bytes{};
  for (std::size_t i = 0; i < bytes.size(); ++i) bytes[i] = static_cast<uint8_t>(0x10 + i);
  return BusKey::from_bytes(bytes);
}

//! The nonce a0 a1 ... af (kNonceHex), with `last` as its last byte.
SessionNonce nonce(uint8_t last = 0xaf) {
  SessionNonce n{};
  for (std::size_t i = 0; i < n.size(); ++i) n[i] = static_cast<uint8_t>(0xa0 + i);
  n.back() = last;
  return n;
}

std::string hex_of(const BusKey& key) {
  static constexpr char kDigits[] = "0123456789abcdef";
  std::string out;
  for (std::size_t i = 0; i < kKeySize; ++i) {
    out += kDigits[key.data()[i] >> 4];
    out += kDigits[key.data()[i] & 0xf];
  }
  return out;
}

//! A real joint command signed by `signer`.
std::vector<uint8_t> signed_command(BusSigner& signer) {
  joint_command_t msg{};
  msg.seq = 1;
  msg.mode = joint_command_t::MODE_HOLD;
  msg.num_joints = 6;
  msg.positions.assign(6, 0.1);
  msg.velocities.assign(6, 0.0);
  std::vector<uint8_t> bytes(static_cast<std::size_t>(msg.getEncodedSize()));
  EXPECT_EQ(msg.encode(bytes.data(), 0, static_cast<int>(bytes.size())), static_cast<int>(bytes.size()));
  EXPECT_TRUE(signer.sign(kChannel, bytes.data(), bytes.size()));
  return bytes;
}

//! The ConfigError message of parse_session(text, source), "" when it parses.
std::string refusal(const std::string& text, const std::string& source = "--session") {
  try {
    (void)parse_session(text, source);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

//! Sets (or, with nullptr, unsets) an environment variable for one test, restoring it after.
class ScopedEnv {
 public:
  ScopedEnv(const char* name, const char* value) : name_(name) {
    if (const char* old = std::getenv(name)) old_ = old;
    if (value != nullptr) {
      ::setenv(name, value, 1);
    } else {
      ::unsetenv(name);
    }
  }
  ~ScopedEnv() {
    if (old_) {
      ::setenv(name_, old_->c_str(), 1);
    } else {
      ::unsetenv(name_);
    }
  }
  ScopedEnv(const ScopedEnv&) = delete;
  ScopedEnv& operator=(const ScopedEnv&) = delete;

 private:
  const char* name_;
  std::optional<std::string> old_;
};

class SessionFiles : public testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("trocar_session_key_test_" + std::to_string(::getpid()) + "_" +
                                        testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string path(const std::string& name) const { return (dir_ / name).string(); }

  fs::path dir_;
};

// --- derivation ------------------------------------------------------------------------------------

TEST(SessionKey, IsKeyedBlake2bOfTheSystemKeyOverTheLabelAndTheNonce) {
  // Python: hashlib.blake2b(b"trocar bus session v1\0" + bytes(range(0xa0, 0xb0)),
  //                         key=bytes(range(0x10, 0x30)), digest_size=32).hexdigest()
  EXPECT_EQ(hex_of(session_key(system_key(), nonce())),
            "bd253e4e76c776dc2ae59d48698178388fc855a446901d58fdb20aa31c4c22aa");
}

TEST(SessionKey, DerivationIsDeterministicDiffersPerNonceAndFromTheSystemKey) {
  const BusKey a = session_key(system_key(), nonce());
  EXPECT_EQ(hex_of(a), hex_of(session_key(system_key(), nonce())));
  EXPECT_NE(hex_of(a), hex_of(session_key(system_key(), nonce(0x00))));
  EXPECT_NE(hex_of(a), hex_of(system_key()));
  EXPECT_NE(a.fingerprint(), system_key().fingerprint());
  // Another system key, the same nonce: another session key (the nonce alone gives nothing).
  std::array<uint8_t, kKeySize> other{};
  other.fill(0x42);
  EXPECT_NE(hex_of(a), hex_of(session_key(BusKey::from_bytes(other), nonce())));
}

TEST(SessionKey, NewNoncesDifferAndRoundTripThroughTheirHex) {
  const SessionNonce a = new_session_nonce();
  const SessionNonce b = new_session_nonce();
  EXPECT_NE(a, b);
  EXPECT_EQ(session_hex(nonce()), kNonceHex);
  EXPECT_EQ(parse_session(session_hex(a), "test"), a);
}

TEST(SessionKey, AMessageSignedInOneSessionIsABadMacInAnotherAndUnderTheSystemKey) {
  const BusKey run1 = session_key(system_key(), nonce(1));
  const BusKey run2 = session_key(system_key(), nonce(2));
  BusSigner recorded(run1, 0x5a5a5a5a5a5a5a5a);
  const std::vector<uint8_t> bytes = signed_command(recorded);
  ChannelAuth same;
  EXPECT_TRUE(same.check(run1, kChannel, bytes.data(), bytes.size(), 0).verdict.ok());
  ChannelAuth other;
  EXPECT_EQ(other.check(run2, kChannel, bytes.data(), bytes.size(), 0).verdict.reason, Reject::kBadMac);
  EXPECT_EQ(other.authorised(), 0) << "a refused message authorises no writer";
  ChannelAuth plain;
  EXPECT_EQ(plain.check(system_key(), kChannel, bytes.data(), bytes.size(), 0).verdict.reason, Reject::kBadMac);
}

TEST(SessionKey, FingerprintNamesTheSessionOnlyForASessionKey) {
  const BusKey key = session_key(system_key(), nonce());
  EXPECT_EQ(key_fingerprint(key, nonce()), key.fingerprint() + ", session a0a1a2a3");
  EXPECT_EQ(key_fingerprint(system_key(), std::nullopt), system_key().fingerprint());
}

// --- naming a session ------------------------------------------------------------------------------

TEST(SessionKey, BadHexIsRefusedNamingTheSourceTheValueAndTheExpectedForm) {
  EXPECT_EQ(refusal(kNonceHex), "");
  for (const std::string& bad : {std::string("A0A1A2A3A4A5A6A7A8A9AAABACADAEAF"), std::string(kNonceHex).substr(1),
                                std::string(kNonceHex) + "0", std::string("g0a1a2a3a4a5a6a7a8a9aaabacadaeaf"),
                                std::string(" a0a1a2a3a4a5a6a7a8a9aaabacadaea"), std::string()}) {
    const std::string message = refusal(bad, "$TROCAR_BUS_SESSION");
    EXPECT_TRUE(contains(message, "$TROCAR_BUS_SESSION")) << message;
    EXPECT_TRUE(contains(message, "'" + bad + "'")) << message;
    EXPECT_TRUE(contains(message, "32 lowercase hex digits")) << message;
  }
}

TEST(SessionKey, FlagWinsOverTheEnvironmentWhichWinsOverNone) {
  const std::string other = session_hex(nonce(0x01));
  {
    ScopedEnv env(kSessionEnv, other.c_str());
    EXPECT_EQ(resolve_session(kNonceHex), nonce());
    EXPECT_EQ(resolve_session(""), nonce(0x01));
  }
  {
    ScopedEnv env(kSessionEnv, nullptr);
    EXPECT_EQ(resolve_session(""), std::nullopt);
  }
  {
    ScopedEnv env(kSessionEnv, "");
    EXPECT_EQ(resolve_session(""), std::nullopt) << "an empty variable names no session";
  }
  {
    ScopedEnv env(kSessionEnv, "not-a-session");
    try {
      (void)resolve_session("");
      ADD_FAILURE() << "a bad $TROCAR_BUS_SESSION was taken";
    } catch (const ConfigError& e) {
      EXPECT_TRUE(contains(e.what(), "$TROCAR_BUS_SESSION")) << e.what();
      EXPECT_TRUE(contains(e.what(), "'not-a-session'")) << e.what();
    }
    EXPECT_EQ(resolve_session(kNonceHex), nonce()) << "the flag is read, not the bad variable";
  }
}

TEST_F(SessionFiles, LoadBusKeyIsTheSystemKeyWithoutASessionAndTheSessionKeyWithOne) {
  const std::string key_path = path("bus.key");
  system_key().save(key_path, false);
  ScopedEnv env(kSessionEnv, nullptr);
  EXPECT_EQ(hex_of(load_bus_key(key_path, std::string())), hex_of(system_key()));
  EXPECT_EQ(hex_of(load_bus_key(key_path, std::string(kNonceHex))), hex_of(session_key(system_key(), nonce())));
  EXPECT_EQ(hex_of(load_bus_key(key_path, nonce(3))), hex_of(session_key(system_key(), nonce(3))));
  ScopedEnv from_env(kSessionEnv, kNonceHex);
  EXPECT_EQ(hex_of(load_bus_key(key_path, std::string())), hex_of(session_key(system_key(), nonce())));
  EXPECT_THROW((void)load_bus_key(key_path, std::string("0123")), ConfigError);
}

TEST_F(SessionFiles, ARecordingsSessionFileRoundTripsAMissingOneIsNoneAndABadOneIsRefused) {
  const std::string recording = path("run.lcm");
  EXPECT_EQ(session_file_for(recording), recording + ".session");
  EXPECT_EQ(read_session_file(session_file_for(recording)), std::nullopt);
  write_session_file(session_file_for(recording), nonce());
  EXPECT_EQ(read_session_file(session_file_for(recording)), nonce());
  std::ofstream(path("bad.session")) << "a0a1\n";
  try {
    (void)read_session_file(path("bad.session"));
    ADD_FAILURE() << "a bad session file was taken";
  } catch (const ConfigError& e) {
    EXPECT_TRUE(contains(e.what(), path("bad.session"))) << e.what();
    EXPECT_TRUE(contains(e.what(), "'a0a1'")) << e.what();
  }
}

}  // namespace
}  // namespace trocar::service
