#include "plan_worker.hpp"

#include <chrono>
#include <exception>
#include <utility>

namespace trocar {

PlanWorker::PlanWorker(Function plan)
    : plan_(std::move(plan)), thread_([this](const std::stop_token& stop) { loop(stop); }) {}

PlanWorker::~PlanWorker() {
  thread_.request_stop();
  changed_.notify_all();
}

void PlanWorker::submit(PlanRequest request) {
  {
    const std::lock_guard lock(mutex_);
    request_ = std::move(request);
  }
  changed_.notify_all();
}

std::optional<PlanResult> PlanWorker::take() {
  const std::lock_guard lock(mutex_);
  std::optional<PlanResult> out = std::move(result_);
  result_.reset();
  return out;
}

bool PlanWorker::busy() const {
  const std::lock_guard lock(mutex_);
  return request_.has_value() || computing_;
}

bool PlanWorker::wait_idle(double timeout_s) const {
  std::unique_lock lock(mutex_);
  return changed_.wait_for(lock, std::chrono::duration<double>(timeout_s),
                           [this] { return !request_.has_value() && !computing_; });
}

void PlanWorker::loop(const std::stop_token& stop) {
  std::unique_lock lock(mutex_);
  while (changed_.wait(lock, stop, [this] { return request_.has_value(); }) && !stop.stop_requested()) {
    const PlanRequest request = std::move(*request_);
    request_.reset();
    computing_ = true;
    lock.unlock();
    PlanResult result{request.id, {}};
    try {
      result.plan = plan_(request);
    } catch (const std::exception& e) {
      result.plan.ok = false;
      result.plan.failure = std::string("the planner threw: ") + e.what();
    }
    lock.lock();
    result_ = std::move(result);
    computing_ = false;
    changed_.notify_all();
  }
}

}  // namespace trocar
