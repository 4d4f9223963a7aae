// The Python module `trocar._trocar` (pybind11): arm models, forward kinematics, the Jacobian,
// clearance to the incision ring, pose IK, one RCM law step, and recordings read into numpy
// columns. Positions in m, angles in rad, SI throughout, as in the C++ API. python/trocar/__init__.py
// re-exports it with docstrings and the pandas helpers.

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <optional>
#include <string>
#include <vector>

#include "log_columns.hpp"
#include "trocar/arm_model.hpp"
#include "trocar/clearance.hpp"
#include "trocar/error.hpp"
#include "trocar/kinematics.hpp"
#include "trocar/pose_ik.hpp"
#include "trocar/rcm_law.hpp"
#include "trocar/scenario.hpp"

namespace py = pybind11;

namespace trocar::python {
namespace {

using Matrix4 = Eigen::Matrix4d;

// q as the arm's joint vector; a wrong length is the caller's error, named.
JointVector joints(const Kinematics& k, const Eigen::VectorXd& q, const char* what = "q") {
  if (q.size() != k.dof()) {
    throw py::value_error(std::string(what) + ": " + std::to_string(q.size()) + " values, expected " +
                          std::to_string(k.dof()) + " (one per joint of " + k.model().name + ")");
  }
  return JointVector(q);
}

ArmFrames frames_of(const Kinematics& k, const Eigen::VectorXd& q) {
  ArmFrames f;
  if (k.forward(joints(k, q), f) != Status::kOk) throw py::value_error("q: not finite");
  return f;
}

// The numpy array of one column: (rows,) for scalars, (rows, width) for fixed arrays and for lists
// of one length, else a list of per-row arrays.
py::object column_array(const Column& c, int64_t rows) {
  const auto n = static_cast<py::ssize_t>(rows);
  switch (c.kind) {
    case Column::Kind::kFloat:
      return py::array_t<double>(n, c.floats.data());
    case Column::Kind::kInt:
      return py::array_t<int64_t>(n, c.ints.data());
    case Column::Kind::kBool: {
      py::array_t<bool> a(n);
      auto m = a.mutable_unchecked<1>();
      for (py::ssize_t i = 0; i < n; ++i) m(i) = c.ints[static_cast<std::size_t>(i)] != 0;
      return a;
    }
    case Column::Kind::kText: {
      py::list l(n);
      for (py::ssize_t i = 0; i < n; ++i) l[static_cast<std::size_t>(i)] = py::str(c.texts[static_cast<std::size_t>(i)]);
      return l;
    }
    case Column::Kind::kFixed:
      return py::array_t<double>({n, static_cast<py::ssize_t>(c.width)}, c.floats.data());
    case Column::Kind::kList: {
      bool same = true;
      const int64_t w = rows > 0 ? c.offsets[1] - c.offsets[0] : 0;
      for (int64_t i = 0; i < rows && same; ++i) same = c.offsets[i + 1] - c.offsets[i] == w;
      if (same) return py::array_t<double>({n, static_cast<py::ssize_t>(w)}, c.floats.data());
      py::list l(n);
      for (int64_t i = 0; i < rows; ++i) {
        l[static_cast<std::size_t>(i)] = py::array_t<double>(c.offsets[i + 1] - c.offsets[i], c.floats.data() + c.offsets[i]);
      }
      return l;
    }
    case Column::Kind::kTextList: {
      py::list l(n);
      for (int64_t i = 0; i < rows; ++i) {
        py::list row;
        for (int64_t j = c.offsets[i]; j < c.offsets[i + 1]; ++j) row.append(py::str(c.texts[static_cast<std::size_t>(j)]));
        l[static_cast<std::size_t>(i)] = row;
      }
      return l;
    }
  }
  return py::none();
}

py::dict read_log(const std::string& path, const std::vector<std::string>& channels) {
  LogColumns log;
  {
    py::gil_scoped_release release;  // the file pass needs no Python
    log = read_log_columns(path, channels);
  }
  py::dict out;
  for (const ChannelColumns& c : log.channels) {
    py::dict table;
    const auto n = static_cast<py::ssize_t>(c.rows);
    // time_s as in `trocar log export`: seconds since the recording's first event.
    py::array_t<double> t(n);
    auto tm = t.mutable_unchecked<1>();
    for (py::ssize_t i = 0; i < n; ++i) {
      tm(i) = static_cast<double>(c.log_utime[static_cast<std::size_t>(i)] - log.first_utime) / 1e6;  // correctly rounded
    }
    table["time_s"] = t;
    table["log_utime"] = py::array_t<int64_t>(n, c.log_utime.data());
    for (const Column& col : c.columns) table[py::str(col.name)] = column_array(col, c.rows);
    py::dict meta;
    meta["type"] = c.type;
    meta["rows"] = c.rows;
    meta["decode_errors"] = c.decode_errors;
    out[py::str(c.channel)] = py::make_tuple(table, meta);
  }
  py::dict summary;
  summary["events"] = log.events;
  summary["unknown"] = log.unknown;
  summary["damage_count"] = log.damage_count;
  return py::dict(py::arg("channels") = out, py::arg("summary") = summary);
}

}  // namespace
}  // namespace trocar::python

PYBIND11_MODULE(_trocar, m) {
  using namespace trocar;
  using namespace trocar::python;
  m.doc() = "trocar: software Remote Center of Motion control (C++ core bindings)";
  static py::exception<Error> error(m, "Error", PyExc_ValueError);
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const Error& e) {
      error(e.what());
    }
  });

  py::class_<Kinematics>(m, "Arm", "A serial arm (YAML DH file or URDF) with its kinematics")
      .def(py::init([](const std::string& path) { return Kinematics(load_arm_model(path)); }), py::arg("path"))
      .def_property_readonly("name", [](const Kinematics& k) { return k.model().name; })
      .def_property_readonly("source", [](const Kinematics& k) { return k.model().source; })
      .def_property_readonly("dof", &Kinematics::dof)
      .def_property_readonly("lower_limits", [](const Kinematics& k) { return Eigen::VectorXd(k.model().lower_limits()); })
      .def_property_readonly("upper_limits", [](const Kinematics& k) { return Eigen::VectorXd(k.model().upper_limits()); })
      .def_property_readonly("velocity_limits",
                             [](const Kinematics& k) { return Eigen::VectorXd(k.model().velocity_limits()); })
      .def_property_readonly("mid_range", [](const Kinematics& k) { return Eigen::VectorXd(k.model().mid_range()); })
      .def_property_readonly("tool_length", [](const Kinematics& k) { return k.model().tool_length; })
      .def_property_readonly("base", [](const Kinematics& k) { return Matrix4(k.model().base.matrix()); })
      .def("fk", [](const Kinematics& k, const Eigen::VectorXd& q) { return Matrix4(frames_of(k, q).tool().matrix()); },
           py::arg("q"), "tool-tip pose (4x4, base frame, m) at joint angles q [rad]")
      .def("frames",
           [](const Kinematics& k, const Eigen::VectorXd& q) {
             const ArmFrames f = frames_of(k, q);
             py::array_t<double> out({static_cast<py::ssize_t>(f.dof + 2), py::ssize_t{4}, py::ssize_t{4}});
             auto o = out.mutable_unchecked<3>();
             for (int i = 0; i < f.dof + 2; ++i)
               for (int r = 0; r < 4; ++r)
                 for (int c = 0; c < 4; ++c) o(i, r, c) = f.frames[static_cast<std::size_t>(i)].matrix()(r, c);
             return out;
           },
           py::arg("q"), "every frame (n+2, 4, 4): base, joints 1..n, tool tip")
      .def("jacobian",
           [](const Kinematics& k, const Eigen::VectorXd& q) {
             Jacobian j;
             k.jacobian(frames_of(k, q), j);
             return Eigen::MatrixXd(j);
           },
           py::arg("q"), "geometric Jacobian at the tool tip (6 x n: linear rows m/rad, angular rows 1)")
      .def("capsules",
           [](const Kinematics& k, const Eigen::VectorXd& q) {
             ArmCapsules caps;
             k.capsules(frames_of(k, q), caps);
             py::list out;
             for (int i = 0; i < caps.count; ++i) {
               const Capsule& c = caps.items[static_cast<std::size_t>(i)];
               out.append(py::dict(py::arg("p0") = Eigen::Vector3d(c.p0), py::arg("p1") = Eigen::Vector3d(c.p1),
                                   py::arg("radius") = c.radius, py::arg("link") = c.link));
             }
             return out;
           },
           py::arg("q"), "collision capsules of the links and the tool (m)")
      .def("clearance",
           [](const Kinematics& k, const Eigen::VectorXd& q, const Ring& ring) {
             ArmCapsules caps;
             k.capsules(frames_of(k, q), caps);
             ArmClearance c;
             if (arm_clearance(caps, ring, c) != Status::kOk) throw py::value_error("clearance: invalid ring or capsules");
             return py::dict(py::arg("clearance") = c.clearance, py::arg("link") = c.link,
                             py::arg("arm_point") = Eigen::Vector3d(c.arm_point),
                             py::arg("ring_point") = Eigen::Vector3d(c.ring_point),
                             py::arg("per_capsule") = Eigen::VectorXd(Eigen::Map<const Eigen::VectorXd>(c.per_capsule.data(), c.count)));
           },
           py::arg("q"), py::arg("ring"), "smallest capsule-to-ring clearance [m] and where it is");

  py::class_<Ring>(m, "Ring", "The incision ring: a torus around a circle of centre, axis rotation[:, 2] and radius")
      .def(py::init([](const Eigen::Vector3d& center, const Eigen::Matrix3d& rotation, double radius, double tube_radius) {
             return make_ring(center, rotation, radius, tube_radius);
           }),
           py::arg("center"), py::arg("rotation"), py::arg("radius"), py::arg("tube_radius") = 0.0)
      .def_static("from_scenario", [](const std::string& path) { return make_ring(load_scenario(path).incision); },
                  py::arg("path"), "the ring of a scenario file's incision")
      .def_readonly("center", &Ring::center)
      .def_readonly("rotation", &Ring::rotation)
      .def_readonly("radius", &Ring::radius)
      .def_readonly("tube_radius", &Ring::tube_radius);

  m.def(
      "ik",
      [](const Kinematics& k, const Eigen::Vector3d& position, std::optional<Eigen::Vector3d> axis,
         std::optional<Eigen::Matrix3d> rotation, std::optional<Eigen::VectorXd> seed, double time_limit) {
        if (axis.has_value() == rotation.has_value()) throw py::value_error("ik: give exactly one of axis= or rotation=");
        PoseIkOptions options;
        options.time_limit = time_limit;
        const PoseIk solver(k, options);
        const JointVector s = seed ? joints(k, *seed, "seed") : k.model().mid_range();
        PoseIkResult r;
        if (axis) {
          solver.solve_axis(AxisTarget{position, *axis}, s, r);
        } else {
          Pose target = Pose::Identity();
          target.linear() = *rotation;
          target.translation() = position;
          solver.solve(target, s, r);
        }
        return py::dict(py::arg("ok") = r.ok, py::arg("status") = to_string(r.status), py::arg("q") = Eigen::VectorXd(r.q),
                        py::arg("position_error") = r.position_error, py::arg("rotation_error") = r.rotation_error,
                        py::arg("iterations") = r.iterations, py::arg("restarts") = r.restarts,
                        py::arg("elapsed") = r.elapsed);
      },
      py::arg("arm"), py::arg("position"), py::kw_only(), py::arg("axis") = py::none(), py::arg("rotation") = py::none(),
      py::arg("seed") = py::none(), py::arg("time_limit") = 5e-3,
      "joint angles [rad] putting the tool tip at position [m] with the tool axis along axis (roll free) or the tool "
      "frame at rotation");

  py::class_<RcmLaw>(m, "RcmLaw", "The RCM law of trocar's controller for one arm")
      .def(py::init([](const Kinematics& k, double gain, bool feed_forward, double null_space_gain,
                       double manipulability_gain) {
             RcmOptions o;
             o.gain = gain;
             o.feed_forward = feed_forward;
             o.null_space_gain = null_space_gain;
             o.manipulability_gain = manipulability_gain;
             return RcmLaw(k.model(), o);
           }),
           py::arg("arm"), py::kw_only(), py::arg("gain") = 50.0, py::arg("feed_forward") = true,
           py::arg("null_space_gain") = 5.0, py::arg("manipulability_gain") = 2.0)
      .def(
          "step",
          [](const RcmLaw& law, const Kinematics& k, const Eigen::VectorXd& q, const Eigen::Vector3d& incision_point,
             const Eigen::Vector4d& tool_motion, const std::optional<Eigen::Vector3d>& incision_velocity) {
            const ArmFrames f = frames_of(k, q);
            Jacobian j;
            k.jacobian(f, j);
            RcmInput in;
            in.incision_point = incision_point;
            in.incision_velocity = incision_velocity.value_or(Eigen::Vector3d::Zero());
            in.tool_motion = tool_motion;
            in.joint_positions = joints(k, q);
            RcmOutput out;
            law.step(f, j, in, out);
            return py::dict(py::arg("qdot") = Eigen::VectorXd(out.joint_velocity), py::arg("status") = to_string(out.status),
                            py::arg("x_c") = Eigen::Vector2d(out.state.x_c), py::arg("x_c_norm") = out.state.x_c_norm,
                            py::arg("depth") = out.state.depth, py::arg("task_scale") = out.task_scale,
                            py::arg("rcm_scale") = out.rcm_scale, py::arg("manipulability") = out.manipulability);
          },
          py::arg("arm"), py::arg("q"), py::arg("incision_point"), py::arg("tool_motion"),
          py::arg("incision_velocity") = py::none(),  // no numpy needed to import the module
          "joint rates [rad/s] for v_u = tool_motion [insertion m/s, 3 rates about the incision rad/s] at q");

  m.def("read_log", &read_log, py::arg("path"), py::arg("channels") = std::vector<std::string>{},
        "an lcm-logger recording as {channels: {name: (columns, meta)}, summary}; columns are numpy arrays");
}
