#pragma once

// The planner's worker thread: computes one PlanRequest at a time off the node's loop thread, so
// that a plan taking seconds never stalls the tick (incision, scenario status, heartbeat). The
// loop thread submits a request and takes the result on a later tick.

#include <condition_variable>
#include <functional>
#include <mutex>
#include <optional>
#include <stop_token>
#include <thread>

#include "scenario_runner.hpp"

namespace trocar {

//! Runs plan requests on a thread of its own.
class PlanWorker {
 public:
  //! Computes a plan (slow; runs on the worker thread; an exception becomes a failed plan).
  using Function = std::function<ApproachPlan(const PlanRequest&)>;

  //! Starts the thread, idle until submit().
  explicit PlanWorker(Function plan);
  //! Stops the thread; waits for a plan being computed (the planner cannot be interrupted).
  ~PlanWorker();
  PlanWorker(const PlanWorker&) = delete;
  PlanWorker& operator=(const PlanWorker&) = delete;

  //! Queues `request`; one queued but not started yet is replaced.
  void submit(PlanRequest request);
  //! The finished result, once; empty while none is ready.
  std::optional<PlanResult> take();
  //! True while a request is queued or being computed.
  bool busy() const;
  //! Blocks until nothing is queued or computed, at most `timeout_s` [s]; returns !busy().
  bool wait_idle(double timeout_s) const;

 private:
  void loop(const std::stop_token& stop);

  Function plan_;
  mutable std::mutex mutex_;
  mutable std::condition_variable_any changed_;
  std::optional<PlanRequest> request_;
  std::optional<PlanResult> result_;
  bool computing_ = false;
  std::jthread thread_;  // last: starts once everything above exists, joins before it goes
};

}  // namespace trocar
