// `trocar log reanalyze`: clearance and RCM error recomputed from the recorded joint states with
// another arm model or ring, written beside the values the system recorded (TROCAR_CLEARANCE,
// TROCAR_RCM_STATUS, matched by joint_state_seq) and plotted.

#include <Eigen/Geometry>

#include <cmath>
#include <deque>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <limits>
#include <ostream>
#include <sstream>

#include "log_plot.hpp"
#include "trocar/arm_model.hpp"
#include "trocar/clearance.hpp"
#include "trocar/error.hpp"
#include "trocar/kinematics.hpp"
#include "trocar/log_reader.hpp"
#include "trocar/log_types.hpp"
#include "trocar/run_figures.hpp"

namespace trocar {
namespace {

namespace fs = std::filesystem;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
// Joint states waiting for the recorded clearance / RCM status computed from them; a state whose
// records never come is written with NaN once this many newer states are waiting.
constexpr std::size_t kMaxPending = 256;

struct RingOverride {
  bool given = false;
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  double radius = 0.0;
  double tube_radius = -1.0;  // < 0: the recorded one (or 0)
  bool axis_given = false;
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
};

RingOverride parse_ring(const std::string& text) {
  RingOverride r;
  if (text.empty()) return r;
  std::vector<double> v;
  std::stringstream s(text);
  std::string item;
  while (std::getline(s, item, ',')) {
    try {
      std::size_t used = 0;
      v.push_back(std::stod(item, &used));
      if (used != item.size()) throw std::invalid_argument(item);
    } catch (const std::exception&) {
      throw ConfigError("log reanalyze: --ring value " + std::to_string(v.size() + 1) + " '" + item +
                        "' is not a number; expected cx,cy,cz,radius[,tube_radius[,ax,ay,az]] in m");
    }
  }
  if (v.size() != 4 && v.size() != 5 && v.size() != 8) {
    throw ConfigError("log reanalyze: --ring has " + std::to_string(v.size()) +
                      " values; expected 4 (cx,cy,cz,radius), 5 (+tube_radius) or 8 (+ring axis ax,ay,az) in m");
  }
  r.given = true;
  r.center = Eigen::Vector3d(v[0], v[1], v[2]);
  r.radius = v[3];
  if (v.size() >= 5) r.tube_radius = v[4];
  if (v.size() == 8) {
    r.axis_given = true;
    r.axis = Eigen::Vector3d(v[5], v[6], v[7]);
    if (!(r.axis.norm() > 1e-9)) throw ConfigError("log reanalyze: --ring axis has zero length; expected a direction");
    r.axis.normalize();
  }
  return r;
}

// Rotation with `axis` as third column.
Eigen::Matrix3d frame_with_axis(const Eigen::Vector3d& axis) {
  const Eigen::Vector3d helper = std::abs(axis.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  const Eigen::Vector3d n = (helper - helper.dot(axis) * axis).normalized();
  Eigen::Matrix3d r;
  r.col(0) = n;
  r.col(1) = axis.cross(n);
  r.col(2) = axis;
  return r;
}

struct Row {
  int64_t seq = 0;
  double t = 0.0;
  double clearance = kNaN;
  int link = -1;
  double x_c = kNaN;
  double depth = kNaN;
  double recorded_clearance = kNaN;
  double recorded_x_c = kNaN;
  double recorded_depth = kNaN;
  bool has_clearance = false;
  bool has_rcm = false;
};

}  // namespace

int reanalyze_log(const ReanalyzeOptions& options, std::ostream& out) {
  const ArmModel arm = load_arm_model(options.arm);
  const Kinematics kin(arm);
  const RingOverride override_ring = parse_ring(options.ring);
  const fs::path dir = fs::absolute(options.out_dir.empty() ? "reanalysis" : options.out_dir);
  fs::create_directories(dir);
  const fs::path csv_path = dir / "reanalysis.csv";
  std::ofstream csv(csv_path);
  if (!csv) throw Error("log reanalyze: cannot write " + csv_path.string());
  csv << std::setprecision(10);
  csv << "time_s,joint_state_seq,clearance_m,min_link,x_c_norm_m,insertion_depth_m,recorded_clearance_m,"
         "recorded_x_c_norm_m,recorded_insertion_depth_m\n";

  Ring ring;
  bool have_ring = false;
  if (override_ring.given) {
    ring = make_ring(override_ring.center, override_ring.axis_given ? frame_with_axis(override_ring.axis)
                                                                    : Eigen::Matrix3d::Identity(),
                     override_ring.radius, std::max(0.0, override_ring.tube_radius));
    have_ring = true;
  }
  std::deque<Row> pending;
  int64_t written = 0;
  int64_t skipped_size = 0;
  int64_t without_ring = 0;
  double max_clearance_diff = 0.0;
  double max_x_c_diff = 0.0;
  auto emit = [&](const Row& r) {
    auto cell = [](double x) { return std::isfinite(x) ? (std::ostringstream() << std::setprecision(10) << x).str() : std::string(); };
    csv << r.t << ',' << r.seq << ',' << cell(r.clearance) << ',' << r.link << ',' << cell(r.x_c) << ','
        << cell(r.depth) << ',' << cell(r.recorded_clearance) << ',' << cell(r.recorded_x_c) << ','
        << cell(r.recorded_depth) << '\n';
    if (std::isfinite(r.clearance) && std::isfinite(r.recorded_clearance)) {
      max_clearance_diff = std::max(max_clearance_diff, std::abs(r.clearance - r.recorded_clearance));
    }
    if (std::isfinite(r.x_c) && std::isfinite(r.recorded_x_c)) {
      max_x_c_diff = std::max(max_x_c_diff, std::abs(r.x_c - r.recorded_x_c));
    }
    ++written;
  };
  auto find = [&](int64_t seq) -> Row* {
    for (auto it = pending.rbegin(); it != pending.rend(); ++it) {
      if (it->seq == seq) return &*it;
    }
    return nullptr;
  };

  log::LogReader reader(options.log);
  log::LogEvent ev;
  joint_state_t state{};
  incision_t incision{};
  clearance_t clearance{};
  rcm_status_t rcm{};
  JointVector q(kin.dof());
  ArmFrames frames;
  SampleFigures sample;
  RunFigures recomputed;  // the recomputed states' figures, as summary.json adds them up
  int64_t first_utime = 0;
  int64_t events = 0;
  while (reader.next(ev)) {
    if (events++ == 0) first_utime = ev.utime;
    const double t = 1e-6 * static_cast<double>(ev.utime - first_utime);
    const log::TypeId type = log::find_type(ev.data, ev.size);
    if (type == log::type_id_of<incision_t>()) {
      if (log::decode_checked(ev.data, ev.size, incision) != log::DecodeError::kNone) continue;
      Eigen::Matrix3d rotation;
      for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) rotation(i, j) = incision.rotation[3 * i + j];
      }
      Ring r{Eigen::Vector3d(incision.centre[0], incision.centre[1], incision.centre[2]), rotation, incision.radius,
             incision.tube_radius};
      if (override_ring.given) {
        // --ring replaces centre and radius; the rotation and tube radius stay recorded unless given.
        r.center = override_ring.center;
        r.radius = override_ring.radius;
        if (override_ring.tube_radius >= 0.0) r.tube_radius = override_ring.tube_radius;
        if (override_ring.axis_given) r.rotation = frame_with_axis(override_ring.axis);
      }
      try {
        ring = make_ring(r.center, r.rotation, r.radius, r.tube_radius);
        have_ring = true;
      } catch (const Error&) {
        // an invalid recorded ring: keep the previous one
      }
    } else if (type == log::type_id_of<joint_state_t>()) {
      if (log::decode_checked(ev.data, ev.size, state) != log::DecodeError::kNone) continue;
      if (state.num_joints != kin.dof()) {
        ++skipped_size;
        continue;
      }
      Row row;
      row.seq = state.seq;
      row.t = t;
      for (int i = 0; i < kin.dof(); ++i) q[i] = state.positions[static_cast<std::size_t>(i)];
      if (!have_ring) {
        ++without_ring;
      } else if (kin.forward(q, frames) == Status::kOk) {
        evaluate_sample(kin, ring, q, frames, sample);
        recomputed.add(sample);
        if (sample.clearance_link >= 0) {
          row.clearance = sample.clearance;
          row.link = sample.clearance_link;
        }
        row.x_c = sample.rcm.x_c_norm;
        row.depth = sample.rcm.depth;
      }
      pending.push_back(row);
      while (pending.size() > kMaxPending) {
        emit(pending.front());
        pending.pop_front();
      }
    } else if (type == log::type_id_of<clearance_t>()) {
      if (log::decode_checked(ev.data, ev.size, clearance) != log::DecodeError::kNone) continue;
      if (Row* r = find(clearance.joint_state_seq)) {
        r->recorded_clearance = clearance.min_clearance;
        r->has_clearance = true;
      }
    } else if (type == log::type_id_of<rcm_status_t>()) {
      if (log::decode_checked(ev.data, ev.size, rcm) != log::DecodeError::kNone) continue;
      if (Row* r = find(rcm.joint_state_seq)) {
        r->recorded_x_c = rcm.x_c_norm;
        r->recorded_depth = rcm.insertion_depth;
        r->has_rcm = true;
      }
    }
    // Rows complete from the front are written at once: the file follows the log.
    while (!pending.empty() && pending.front().has_clearance && pending.front().has_rcm) {
      emit(pending.front());
      pending.pop_front();
    }
  }
  for (const Row& r : pending) emit(r);
  csv.close();
  if (!csv) throw Error("log reanalyze: cannot write " + csv_path.string());

  const std::string plots = detail::png_and_svg(
      "reanalysis_clearance",
      "set datafile separator ','\nset datafile missing ''\nset grid\nset key outside right top\n"
      "set title 'Clearance: recorded vs recomputed with " + arm.name + "'\nset xlabel 'time [s]'\n"
      "set ylabel 'min clearance [mm]'\nplot 'reanalysis.csv' using 1:($7*1000) every ::1 with lines lw 2 title "
      "'recorded (TROCAR_CLEARANCE)', '' using 1:($3*1000) every ::1 with lines dt 2 lw 1.5 title 'recomputed'") +
                            detail::png_and_svg(
      "reanalysis_rcm_error",
      "set datafile separator ','\nset datafile missing ''\nset grid\nset key outside right top\n"
      "set title 'RCM error: recorded vs recomputed with " + arm.name + "'\nset xlabel 'time [s]'\n"
      "set ylabel '||x_c|| [mm]'\nplot 'reanalysis.csv' using 1:($8*1000) every ::1 with lines lw 2 title "
      "'recorded (TROCAR_RCM_STATUS)', '' using 1:($5*1000) every ::1 with lines dt 2 lw 1.5 title 'recomputed'");
  const fs::path script = dir / "reanalysis.gp";
  {
    std::ofstream s(script);
    std::string dir_text = dir.string();
    s << "cd '" << dir_text << "'\n" << plots;
  }
  detail::run_gnuplot(options.gnuplot, script.string(), dir.string());
  out << "reanalysis: " << written << " joint states with arm " << arm.name << " (" << options.arm << ")"
      << (override_ring.given ? " and --ring " + options.ring : std::string(" and the recorded incision")) << "\n"
      << std::setprecision(3) << "  max |recomputed - recorded|: clearance " << max_clearance_diff * 1e3
      << " mm, ||x_c|| " << max_x_c_diff * 1e3 << " mm\n";
  if (recomputed.samples > 0) {
    out << "  recomputed: max ||x_c|| " << recomputed.max_rcm_error * 1e3 << " mm, rms "
        << recomputed.rms_rcm_error * 1e3 << " mm, min clearance " << recomputed.min_clearance * 1e3
        << " mm, depth " << recomputed.depth_start * 1e3 << " -> " << recomputed.depth_end * 1e3
        << " mm, min joint margin " << recomputed.min_joint_margin << " rad\n";
  }
  if (skipped_size) out << "  " << skipped_size << " joint state(s) with another joint count than the arm skipped\n";
  if (without_ring) out << "  " << without_ring << " joint state(s) before the first incision: no ring, left empty\n";
  out << "  " << csv_path.string() << ", " << (dir / "reanalysis_clearance.png").string() << " (.svg), "
      << (dir / "reanalysis_rcm_error.png").string() << " (.svg)\n";
  for (const log::LogDamage& d : reader.damage()) out << "log reanalyze: " << options.log << ": " << d.describe() << "\n";
  return reader.damage_count() > 0 ? 1 : 0;
}

}  // namespace trocar
