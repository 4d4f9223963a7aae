#pragma once

// `trocar safety clear|stop`: send a safety_command_t to distance_monitor and report the
// TROCAR_SAFETY verdict that follows.

#include <iosfwd>
#include <string>

namespace trocar {

//! `trocar safety` flags.
struct SafetyCommandOptions {
  std::string lcm_url;         //!< empty = $LCM_DEFAULT_URL or the default
  std::string channel_prefix;  //!< prefix of every channel name
  bool stop = false;           //!< true: REQUEST_STOP (latch an operator stop), false: REQUEST_CLEAR
  std::string who;             //!< requester, empty = "trocar-cli:<$USER>"
  std::string reason;          //!< free text logged by the monitor
  double timeout = 2.0;        //!< how long to wait for the verdict [s]
};

//! Publishes the request on TROCAR_SAFETY_COMMAND and waits for TROCAR_SAFETY: a clear succeeds
//! when a verdict after the request is not latched, a stop when one is latched. Prints the result;
//! returns 0 on success, 1 when the stop stays latched (its reason printed), the stop did not
//! latch, or no monitor answered within the timeout.
//! @throw trocar::Error on a bad flag value or an unusable LCM URL.
int run_safety_command(const SafetyCommandOptions& options, std::ostream& out);

}  // namespace trocar
