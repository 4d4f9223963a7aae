#pragma once

// `trocar teleop`: keyboard or SpaceMouse control of v_u. TeleopKeys is the key map and the release
// logic (terminals give no key-up events, so a component falls back to 0 when its key has not
// repeated for a while); SpaceMouseMapper (spacemouse.hpp) maps a SpaceMouse read through libspnav
// from spacenavd; run_teleop() wires them to the terminal (raw mode) or piped lines, and to LCM.

#include <array>
#include <iosfwd>
#include <string>

namespace trocar {

//! What a key asks for.
enum class TeleopAction {
  kNone,         //!< not a mapped key (ignored)
  kMotion,       //!< a v_u component changed
  kStop,         //!< space: every component to 0 now
  kRequestRcm,   //!< 'r': controller_request_t MODE_RCM
  kRequestHold,  //!< 'h': controller_request_t MODE_HOLD
  kQuit,         //!< 'q': stop and leave
  kHelp,         //!< '?': print the key map again
};

//! Key map and v_u state: w/s insertion in/out; i/k, j/l, u/o rotation about a_t, o_t, n_t (+/-).
class TeleopKeys {
 public:
  //! `speed` [m/s] and `rate` [rad/s] are the magnitudes a key sets; a component returns to 0
  //! `release_s` [s] after its key was last seen.
  //! @throw trocar::InvalidArgument when a value is not finite and positive.
  TeleopKeys(double speed, double rate, double release_s);

  //! Applies `key` at time `now_s` [s] and says what it asked for.
  TeleopAction on_key(char key, double now_s);
  //! v_u at `now_s` [s]: [insertion m/s, ω about a_t, o_t, n_t rad/s], released components at 0.
  std::array<double, 4> v_u(double now_s) const;
  //! True when some component of v_u(now_s) is not 0.
  bool active(double now_s) const;

  //! The key map as printed on screen.
  static std::string help();

 private:
  double speed_;
  double rate_;
  double release_s_;
  std::array<double, 4> value_{};
  std::array<double, 4> last_key_{};
};

//! `trocar teleop` flags.
struct TeleopOptions {
  std::string lcm_url;          //!< empty = $LCM_DEFAULT_URL or the default
  std::string key_file;         //!< empty = service::resolve_key_path("")
  std::string session;          //!< the global --session; empty = the run dir's, else $TROCAR_BUS_SESSION
  std::string run_dir = "build/run";  //!< `trocar up`'s run dir: its session when it runs on the same URL
  std::string channel_prefix;   //!< prefix of every channel name
  double speed = 0.005;         //!< insertion speed of w/s [m/s]
  double rate = 0.1;            //!< angular rate of the rotation keys [rad/s]
  double release = 0.7;         //!< a component returns to 0 this long after its last key [s]
  double publish_rate = 20.0;   //!< tool_motion_t rate while a key is active [Hz]
  std::string device = "keyboard";  //!< keyboard or spacemouse (libspnav, spacenavd)
  std::string spacemouse_config;    //!< the mapping (config/teleop/spacemouse.yaml) for --device spacemouse
  double reconnect = 1.0;           //!< spacenavd gone: HOLD, then a new connection tried this often [s]
};

//! Runs the teleop loop until 'q', end of input (keyboard only), SIGINT or SIGTERM. stdin a
//! terminal: raw mode (restored on every exit path) and one refreshing status line; otherwise keys
//! are read from lines and a status line is printed every second. With the SpaceMouse the keys
//! other than motion still work; spacenavd going away requests HOLD, zeroes v_u and reconnects
//! every `reconnect` s. Returns 0.
//! @throw trocar::Error on a bad flag value, an unusable LCM URL, a terminal that cannot be set, a
//! bad SpaceMouse config or no spacenavd to connect to at the start.
int run_teleop(const TeleopOptions& options, std::ostream& out);

}  // namespace trocar
