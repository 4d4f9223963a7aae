#pragma once

namespace trocar::service {

//! Installs SIGINT, SIGTERM and SIGHUP handlers that set a process-wide stop flag (async-signal-safe,
//! no SA_RESTART, so blocking waits return early with EINTR and the loop sees the flag), and
//! ignores SIGPIPE (a write to a closed pipe fails with EPIPE instead).
//! @throw trocar::Error when sigaction fails.
void install_stop_handlers();

//! True once SIGINT or SIGTERM arrived, or request_stop() was called.
bool stop_requested();

//! The signal that requested the stop, 0 when none (or request_stop()).
int stop_signal();

//! Sets the stop flag from code (tests, fatal errors).
void request_stop();

//! Clears the stop flag (tests that run several services in one process).
void reset_stop();

}  // namespace trocar::service
