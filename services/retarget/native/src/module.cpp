// Python bindings of the compiled CCLIK step (kagami.retarget_native._cclik); used through
// kagami.retarget.native, which fills the Setup from a CCLIK solver and reads the Outcome by name.
#include <cstring>

#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include "cclik.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace {
template <typename T>
using In1 = nb::ndarray<const T, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
template <typename T>
using In2 = nb::ndarray<const T, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using Out = nb::ndarray<nb::numpy, double>;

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
Out points_out(const std::vector<Eigen::Vector3d>& pts) {
  std::vector<double> flat;
  flat.reserve(3 * pts.size());
  for (const auto& p : pts) flat.insert(flat.end(), p.data(), p.data() + 3);
  return owned<double>(flat.data(), {pts.size(), 3});
}
}  // namespace

NB_MODULE(_cclik, m) {
  using kagami::Near;
  using kagami::Outcome;
  using kagami::Setup;
  m.doc() = "Compiled CCLIK step (paper Eqs. 1-18 plus the safety guard); see kagami.retarget.native.";

  nb::class_<Setup>(m, "Setup", "Constant description of one robot's CCLIK problem and the CCLIK constants "
                                "(fields of cclik.hpp's Setup; every one must be set before making a Step).")
      .def(nb::init<>())
      .def_rw("ik", &Setup::ik)
      .def_rw("lo_ik", &Setup::lo_ik)
      .def_rw("hi_ik", &Setup::hi_ik)
      .def_rw("lo_clamp", &Setup::lo_clamp)
      .def_rw("hi_clamp", &Setup::hi_clamp)
      .def_rw("vmax_ik", &Setup::vmax_ik)
      .def_rw("task_frame", &Setup::task_frame)
      .def_rw("task_position", &Setup::task_position)
      .def_rw("task_orientation", &Setup::task_orientation)
      .def_rw("task_weight", &Setup::task_weight)
      .def_rw("chain", &Setup::chain)
      .def_rw("support_cols", &Setup::support_cols)
      .def_rw("joint_of", &Setup::joint_of)
      .def_rw("motion", &Setup::motion)
      .def_rw("damping", &Setup::damping)
      .def_rw("kp", &Setup::kp)
      .def_rw("kp_orientation", &Setup::kp_orientation)
      .def_rw("rho", &Setup::rho)
      .def_rw("alpha", &Setup::alpha)
      .def_rw("beta", &Setup::beta)
      .def_rw("selection_hold_weight", &Setup::selection_hold_weight)
      .def_rw("collision_enabled", &Setup::collision_enabled)
      .def_rw("activation_distance", &Setup::activation_distance)
      .def_rw("safety_margin", &Setup::safety_margin)
      .def_rw("min_distance", &Setup::min_distance)
      .def_rw("switch_tie", &Setup::switch_tie)
      .def_rw("guard_tolerance", &Setup::guard_tolerance)
      .def_rw("guard_overshoot", &Setup::guard_overshoot)
      .def_rw("band_tolerance", &Setup::band_tolerance)
      .def_rw("min_gradient_norm2", &Setup::min_gradient_norm2)
      .def_rw("guard_slides", &Setup::guard_slides)
      .def_rw("iterations", &Setup::iterations)
      .def_rw("iteration_tolerance", &Setup::iteration_tolerance)
      .def_rw("guard_shrink", &Setup::guard_shrink);

  nb::class_<Near>(m, "Near", "Pairs with their exact distances, nearest points and normals (collision.NearPairs).")
      .def(
          "__init__",
          [](Near* self, In1<std::int64_t> pairs, In1<double> distance, In2<double> p_a, In2<double> p_b,
             In2<double> normal) {
            const auto k = pairs.shape(0);
            if (distance.shape(0) != k || p_a.shape(0) != k || p_b.shape(0) != k || normal.shape(0) != k ||
                (k && (p_a.shape(1) != 3 || p_b.shape(1) != 3 || normal.shape(1) != 3)))
              throw std::invalid_argument("Near: the pairs' arrays must be k and k x 3");
            new (self) Near();
            for (std::size_t i = 0; i < k; ++i)
              self->push(static_cast<int>(pairs(i)), distance(i), Eigen::Vector3d(p_a(i, 0), p_a(i, 1), p_a(i, 2)),
                         Eigen::Vector3d(p_b(i, 0), p_b(i, 1), p_b(i, 2)),
                         Eigen::Vector3d(normal(i, 0), normal(i, 1), normal(i, 2)));
          },
          "pairs"_a, "distance"_a, "p_a"_a, "p_b"_a, "normal"_a)
      // fresh arrays (each owns its copy): not views of the Near
      .def_prop_ro(
          "pairs",
          [](const Near& n) {
            std::vector<std::int64_t> pairs(n.pairs.begin(), n.pairs.end());
            return owned<std::int64_t>(pairs.data(), {pairs.size()});
          },
          nb::rv_policy::automatic)
      .def_prop_ro(
          "distance", [](const Near& n) { return owned<double>(n.distance.data(), {n.distance.size()}); },
          nb::rv_policy::automatic)
      .def_prop_ro("p_a", [](const Near& n) { return points_out(n.p_a); }, nb::rv_policy::automatic)
      .def_prop_ro("p_b", [](const Near& n) { return points_out(n.p_b); }, nb::rv_policy::automatic)
      .def_prop_ro("normal", [](const Near& n) { return points_out(n.normal); }, nb::rv_policy::automatic)
      .def("__len__", &Near::size);

  nb::class_<Outcome>(m, "Outcome", "One CCLIK step's result (cclik.hpp's Outcome).")
      .def(nb::init<>())
      .def_rw("q", &Outcome::q)
      .def_rw("qd", &Outcome::qd)
      .def_rw("qdd", &Outcome::qdd)
      .def_rw("weights", &Outcome::weights)
      .def_rw("near", &Outcome::near)
      .def_rw("errors", &Outcome::errors)
      .def_rw("clamped", &Outcome::clamped)
      .def_rw("velocity_scaled", &Outcome::velocity_scaled)
      .def_rw("guard_acted", &Outcome::guard_acted)
      .def_rw("held", &Outcome::held)
      .def_rw("min_distance_after", &Outcome::min_distance_after);

  nb::class_<kagami::Step>(m, "Step")
      .def(nb::init<const std::string&, const std::string&, Setup>(), "model_text"_a, "geometry_text"_a, "setup"_a)
      .def_prop_ro("setup", &kagami::Step::setup, nb::rv_policy::copy, "A copy of the Setup the step was made with.")
      .def("reset", [](kagami::Step& s, In1<double> q) { s.reset(eig(q)); }, "q"_a)
      .def(
          "set_state",
          [](kagami::Step& s, In1<double> q, In1<double> qd, In1<double> prev_grad_h, In2<double> prev_grad_f,
             In1<std::int64_t> prev_near, In1<double> lower_bound, const Near& exact_at_q, bool covered) {
            s.set_state(eig(q), eig(qd), eig(prev_grad_h), eig2<kagami::Mat>(prev_grad_f), ints(prev_near),
                        eig(lower_bound), exact_at_q, covered);
          },
          "q"_a, "qd"_a, "prev_grad_h"_a, "prev_grad_f"_a, "prev_near"_a, "lower_bound"_a, "exact_at_q"_a, "covered"_a,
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
            nb::gil_scoped_release release;
            return s.step(r);
          },
          "tasks"_a, "p_d"_a, "v_d"_a, "has_v"_a, "selected"_a, "head_index"_a, "head_value"_a, "dt"_a,
          "One CCLIK step (an Outcome).");
}
