// Python bindings of the compiled CCLIK step (kagami.retarget_native._cclik); used through
// kagami.retarget.native, which builds the Setup from a RobotModel.
#include <cstring>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>

#include "cclik.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace {
template <typename T>
using In1 = nb::ndarray<const T, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
template <typename T>
using In2 = nb::ndarray<const T, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using Out = nb::ndarray<nb::numpy, double>;
using OutI = nb::ndarray<nb::numpy, std::int64_t>;

template <typename T>
std::vector<T> vec(const In1<T>& a) {
  return std::vector<T>(a.data(), a.data() + a.shape(0));
}
template <typename T>
std::vector<int> ints(const In1<T>& a) {
  return std::vector<int>(a.data(), a.data() + a.shape(0));
}
kagami::Vec eig(const In1<double>& a) {
  return Eigen::Map<const kagami::Vec>(a.data(), static_cast<Eigen::Index>(a.shape(0)));
}
template <typename M, typename T>
M eig2(const In2<T>& a) {
  return Eigen::Map<const M>(a.data(), static_cast<Eigen::Index>(a.shape(0)), static_cast<Eigen::Index>(a.shape(1)));
}

// a fresh numpy array owning a copy of ``n`` values (shape ``shape``)
template <typename T>
nb::ndarray<nb::numpy, T> owned(const T* src, std::initializer_list<std::size_t> shape) {
  std::size_t n = 1;
  for (auto s : shape) n *= s;
  T* buf = new T[n > 0 ? n : 1];
  if (n) std::memcpy(buf, src, n * sizeof(T));
  nb::capsule owner(buf, [](void* p) noexcept { delete[] static_cast<T*>(p); });
  return nb::ndarray<nb::numpy, T>(buf, shape, owner);
}
Out vector_out(const kagami::Vec& v) { return owned<double>(v.data(), {static_cast<std::size_t>(v.size())}); }
Out points_out(const std::vector<Eigen::Vector3d>& pts) {
  std::vector<double> flat;
  flat.reserve(3 * pts.size());
  for (const auto& p : pts) flat.insert(flat.end(), p.data(), p.data() + 3);
  return owned<double>(flat.data(), {pts.size(), 3});
}
}  // namespace

NB_MODULE(_cclik, m) {
  m.doc() = "Compiled CCLIK step (paper Eqs. 1-18 plus the safety guard); see kagami.retarget.native.";
  nb::class_<kagami::Step>(m, "Step")
      .def(
          "__init__",
          [](kagami::Step* self, const std::string& model_text, const std::string& geometry_text, In1<std::int64_t> ik,
             In1<double> lo_ik, In1<double> hi_ik, In1<double> lo_clamp, In1<double> hi_clamp, In1<double> vmax_ik,
             In1<std::int64_t> task_frame, In1<std::uint8_t> task_position, In1<std::uint8_t> task_orientation,
             In1<double> task_weight, In2<std::uint8_t> chain, In2<std::uint8_t> support_cols,
             In1<std::int64_t> joint_of, In2<double> motion, double damping, double kp, double kp_orientation,
             double rho, double alpha, double beta, double selection_hold_weight, bool collision_enabled,
             double activation_distance, double safety_margin) {
            kagami::Setup s;
            s.ik = ints(ik);
            s.lo_ik = eig(lo_ik);
            s.hi_ik = eig(hi_ik);
            s.lo_clamp = eig(lo_clamp);
            s.hi_clamp = eig(hi_clamp);
            s.vmax_ik = eig(vmax_ik);
            s.task_frame = ints(task_frame);
            s.task_position = vec(task_position);
            s.task_orientation = vec(task_orientation);
            s.task_weight = vec(task_weight);
            s.chain = eig2<kagami::Mask>(chain);
            s.support_cols = eig2<kagami::Mask>(support_cols);
            s.joint_of = ints(joint_of);
            s.motion = eig2<kagami::Mat>(motion);
            s.damping = damping;
            s.kp = kp;
            s.kp_orientation = kp_orientation;
            s.rho = rho;
            s.alpha = alpha;
            s.beta = beta;
            s.selection_hold_weight = selection_hold_weight;
            s.collision_enabled = collision_enabled;
            s.activation_distance = activation_distance;
            s.safety_margin = safety_margin;
            new (self) kagami::Step(model_text, geometry_text, std::move(s));
          },
          "model_text"_a, "geometry_text"_a, "ik"_a, "lo_ik"_a, "hi_ik"_a, "lo_clamp"_a, "hi_clamp"_a, "vmax_ik"_a,
          "task_frame"_a, "task_position"_a, "task_orientation"_a, "task_weight"_a, "chain"_a, "support_cols"_a,
          "joint_of"_a, "motion"_a, "damping"_a, "kp"_a, "kp_orientation"_a, "rho"_a, "alpha"_a, "beta"_a,
          "selection_hold_weight"_a, "collision_enabled"_a, "activation_distance"_a, "safety_margin"_a)
      .def("reset", [](kagami::Step& s, In1<double> q) { s.reset(eig(q)); }, "q"_a)
      .def(
          "set_state",
          [](kagami::Step& s, In1<double> q, In1<double> qd, In1<double> prev_grad_h, In2<double> prev_grad_f,
             In1<std::int64_t> prev_near, In1<double> lower_bound, In1<std::int64_t> pairs, In1<double> distance,
             In2<double> p_a, In2<double> p_b, In2<double> normal, bool covered) {
            const auto k = pairs.shape(0);
            if (distance.shape(0) != k || p_a.shape(0) != k || p_b.shape(0) != k || normal.shape(0) != k ||
                (k && (p_a.shape(1) != 3 || p_b.shape(1) != 3 || normal.shape(1) != 3)))
              throw std::invalid_argument("set_state: the exact pairs' arrays must be k and k x 3");
            kagami::Near exact;
            for (std::size_t i = 0; i < k; ++i)
              exact.push(static_cast<int>(pairs(i)), distance(i), Eigen::Vector3d(p_a(i, 0), p_a(i, 1), p_a(i, 2)),
                         Eigen::Vector3d(p_b(i, 0), p_b(i, 1), p_b(i, 2)),
                         Eigen::Vector3d(normal(i, 0), normal(i, 1), normal(i, 2)));
            s.set_state(eig(q), eig(qd), eig(prev_grad_h), eig2<kagami::Mat>(prev_grad_f), ints(prev_near),
                        eig(lower_bound), exact, covered);
          },
          "q"_a, "qd"_a, "prev_grad_h"_a, "prev_grad_f"_a, "prev_near"_a, "lower_bound"_a, "pairs"_a, "distance"_a,
          "p_a"_a, "p_b"_a, "normal"_a, "covered"_a,
          "Take over a solver's whole state (kagami.retarget.cclik.CCLIK's reset variables).")
      .def_prop_ro("n_pairs", &kagami::Step::n_pairs)
      .def(
          "step",
          [](kagami::Step& s, In1<std::int64_t> tasks, In2<double> p_d, In2<double> v_d, In1<std::uint8_t> has_v,
             int selected, In1<std::int64_t> head_index, In1<double> head_value, double dt) {
            kagami::Request r;
            r.tasks = ints(tasks);
            r.p_d = eig2<kagami::Mat>(p_d);
            r.v_d = eig2<kagami::Mat>(v_d);
            r.has_v = vec(has_v);
            r.selected = selected;
            r.head_index = ints(head_index);
            r.head_value = vec(head_value);
            r.dt = dt;
            kagami::Outcome o;
            {
              nb::gil_scoped_release release;
              o = s.step(r);
            }
            const auto k = o.near.size();
            std::vector<std::int64_t> pairs(o.near.pairs.begin(), o.near.pairs.end());
            return nb::make_tuple(vector_out(o.q), vector_out(o.qd), vector_out(o.qdd), vector_out(o.weights),
                                  owned<std::int64_t>(pairs.data(), {k}), owned<double>(o.near.distance.data(), {k}),
                                  points_out(o.near.p_a), points_out(o.near.p_b), points_out(o.near.normal),
                                  owned<double>(o.errors.data(), {o.errors.size()}), o.clamped, o.velocity_scaled,
                                  o.guard_acted, o.held,
                                  o.has_min_after ? nb::cast(o.min_after) : nb::none());
          },
          "tasks"_a, "p_d"_a, "v_d"_a, "has_v"_a, "selected"_a, "head_index"_a, "head_value"_a, "dt"_a,
          "One CCLIK step. Returns (q, qd, qdd, weights, near_pairs, near_distance, near_p_a, near_p_b, "
          "near_normal, errors, clamped, velocity_scaled, guard_acted, held, min_distance_after).");
}
