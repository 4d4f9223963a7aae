// RcmRollout: the one kinematic rollout of the RCM law (kinematic demo, approach planner).
#include "trocar/rcm_rollout.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>

#include "test_support.hpp"
#include "trocar/approach_planner.hpp"
#include "trocar/error.hpp"
#include "trocar/run_figures.hpp"

#include "allocation_counter.hpp"

namespace trocar {
namespace {

constexpr double kRcmBound = 1e-9;  // the law keeps the incision on the axis to this on lab_arm [m]
constexpr double kDepthTol = 1e-9;  // insertion at exactly v_u[0] for the run's duration [m]
constexpr double kTimeTol = 1e-12;  // [s]

// The report scenario on lab_arm: its approach pose (tool tip at the ring centre), ring and runs.
struct ReportRuns {
  Scenario scenario = load_scenario(std::string(TROCAR_SOURCE_DIR) + "/config/scenarios/report.yaml");
  Kinematics kin{load_arm_model(scenario.arm_path)};
  RcmLaw law{kin.model()};
  Ring ring = make_ring(scenario.incision);
  JointVector approach = [this] {
    const ApproachPlan plan = ApproachPlanner::for_scenario(kin, scenario).plan(scenario.start, scenario.runs);
    EXPECT_TRUE(plan.ok) << plan.failure;
    return plan.goal;
  }();
};

const ReportRuns& report() {
  static const ReportRuns runs;
  return runs;
}

// The end configuration of `run` from the approach pose at `rate` with `integrator`.
JointVector end_of(const RunSpec& run, double rate, Integrator integrator) {
  const ReportRuns& r = report();
  RcmRollout rollout(r.kin, r.law, RolloutSettings{rate, integrator});
  EXPECT_EQ(rollout.run(r.approach, r.ring.center, run, [](const RcmRollout&) { return true; }), Status::kOk);
  return rollout.q();
}

TEST(RcmRollout, ReportRunsOnLabArmKeepTheIncisionOnTheToolAxisWithinANanometre) {
  const ReportRuns& r = report();
  ASSERT_EQ(r.scenario.runs.size(), 4u);
  for (const RunSpec& run : r.scenario.runs) {
    SCOPED_TRACE(testing::Message() << "v_u " << run.v_u.transpose());
    RcmRollout rollout(r.kin, r.law);  // 1 kHz RK4, as `trocar demo --kinematic`
    RunFigures figures;
    rollout.run(r.approach, r.ring.center, run, [&](const RcmRollout& at) {
      figures.add(at.rcm(), 0.0, min_joint_margin(r.kin.model(), at.q()));
      return true;
    });
    EXPECT_LT(figures.max_rcm_error, kRcmBound);
    EXPECT_EQ(figures.samples, 3001);  // 3 s at 1 kHz, start included
    EXPECT_NEAR(figures.depth_end - figures.depth_start, run.v_u[0] * run.duration, kDepthTol);
    EXPECT_GT(figures.min_joint_margin, 0.0);
  }
}

TEST(RcmRollout, RunVisitsTheStartAndEveryStepUpToTheDuration) {
  const ReportRuns& r = report();
  RcmRollout rollout(r.kin, r.law, RolloutSettings{50.0, Integrator::kRk4});
  int visits = 0;
  double last_time = -1.0;
  rollout.run(r.approach, r.ring.center, RunSpec{r.scenario.runs[0].v_u, 0.5}, [&](const RcmRollout& at) {
    EXPECT_EQ(at.index(), visits);
    last_time = at.time();
    ++visits;
    return true;
  });
  EXPECT_EQ(visits, 26);  // 0.5 s at 50 Hz: 25 steps and the start
  EXPECT_NEAR(last_time, 0.5, kTimeTol);
  EXPECT_EQ(rollout.steps(0.5), 25);
}

TEST(RcmRollout, VisitorReturningFalseStopsTheRunWhereItIs) {
  const ReportRuns& r = report();
  RcmRollout rollout(r.kin, r.law);
  int visits = 0;
  rollout.run(r.approach, r.ring.center, r.scenario.runs[1], [&](const RcmRollout& at) {
    ++visits;
    return at.index() < 10;
  });
  EXPECT_EQ(visits, 11);
  EXPECT_EQ(rollout.index(), 10);
  EXPECT_NEAR(rollout.time(), 0.01, kTimeTol);
}

// Golden behaviour of the two schemes on a pivoting run: the end-point error against a fine RK4
// reference halves with the step for Euler (first order) and falls 16x for RK4 (fourth order).
TEST(RcmRollout, EulerIsFirstOrderAndRk4FourthOrderInTheStep) {
  const RunSpec run = report().scenario.runs[1];  // insertion and 0.1 rad/s about a_t
  const JointVector reference = end_of(run, 4000.0, Integrator::kRk4);
  auto error = [&](double rate, Integrator integrator) { return (end_of(run, rate, integrator) - reference).norm(); };
  const double euler_ratio = error(100.0, Integrator::kEuler) / error(200.0, Integrator::kEuler);
  const double rk4_ratio = error(200.0, Integrator::kRk4) / error(400.0, Integrator::kRk4);  // measured 17.0
  EXPECT_NEAR(euler_ratio, 2.0, 0.1);                                                        // measured 2.004
  EXPECT_NEAR(rk4_ratio, 16.0, 2.0);
  EXPECT_LT(error(50.0, Integrator::kRk4), error(1000.0, Integrator::kEuler));
}

TEST(RcmRollout, AStartThatIsNotAConfigurationOfTheArmIsRefusedAndNothingIsVisited) {
  const ReportRuns& r = report();
  RcmRollout rollout(r.kin, r.law);
  JointVector q = r.approach;
  q[3] = std::numeric_limits<double>::quiet_NaN();
  int visits = 0;
  EXPECT_EQ(rollout.run(q, r.ring.center, r.scenario.runs[0], [&](const RcmRollout&) { return ++visits > 0; }),
            Status::kInvalidInput);
  EXPECT_EQ(visits, 0);
  EXPECT_EQ(rollout.start(JointVector::Zero(3), r.ring.center, r.scenario.runs[0].v_u), Status::kInvalidInput);
}

TEST(RcmRollout, RejectsARateOutsideOneHertzToOneMegahertz) {
  const ReportRuns& r = report();
  for (double rate : {0.0, 0.5, 2e6, std::numeric_limits<double>::quiet_NaN()}) {
    const std::string message = thrown_message<InvalidArgument>([&] {
      RcmRollout(r.kin, r.law, RolloutSettings{rate, Integrator::kRk4});
    });
    EXPECT_NE(message.find("rcm_rollout: rate = "), std::string::npos) << rate << ": " << message;
  }
}

#if TROCAR_COUNT_ALLOCATIONS
TEST(RcmRollout, StepsDoNotAllocate) {
  const ReportRuns& r = report();
  for (Integrator integrator : {Integrator::kEuler, Integrator::kRk4}) {
    RcmRollout rollout(r.kin, r.law, RolloutSettings{1000.0, integrator});
    g_allocations = 0;
    g_counting = true;
    rollout.run(r.approach, r.ring.center, r.scenario.runs[3], [](const RcmRollout&) { return true; });
    g_counting = false;
    EXPECT_EQ(g_allocations.load(), 0);
  }
}
#endif

}  // namespace
}  // namespace trocar
