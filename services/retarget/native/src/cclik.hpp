// The CCLIK step of kagami.retarget.cclik compiled: the same equations, in the same order, on the
// same Pinocchio model and coal geometry (paper Eqs. 1-18 plus the safety guard).
//
// The Python class kagami.retarget.cclik.CCLIK is the reference: its docstrings derive every line
// below, and tests/retarget check that this step gives the same postures on real clips. Everything
// constant (index sets, limits, chain masks, the broad phase's motion bound) is computed in Python
// and handed over once, with the Python CCLIK's module constants (tolerances, the guard's schedule):
// this file holds only the per-step arithmetic, no number of its own.
#pragma once

#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/geometry.hpp>
#include <pinocchio/multibody/model.hpp>

namespace kagami {

using Vec = Eigen::VectorXd;
using Mat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Mask = Eigen::Matrix<std::uint8_t, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// A constant not handed over yet (the step refuses a Setup that still holds one).
inline constexpr double kUnset = std::numeric_limits<double>::quiet_NaN();

// Constant description of one robot's CCLIK problem (see CCLIK.__init__ in cclik.py) and the Python
// CCLIK's constants, all set from Python (kagami.retarget.native) before the Step is made.
struct Setup {
  std::vector<int> ik;          // v indices of the IK joints (n of them)
  Vec lo_ik, hi_ik;             // joint limits of the IK joints (Eq. 7)
  Vec lo_clamp, hi_clamp;       // limits minus position_margin, over q
  Vec vmax_ik;                  // velocity limits of the IK joints
  std::vector<int> task_frame;  // per descriptor: frame id
  std::vector<std::uint8_t> task_position, task_orientation;
  std::vector<double> task_weight;
  Mask chain;         // descriptors x n: IK columns moving the descriptor's frame
  Mask support_cols;  // joints x n: IK columns moving each joint
  std::vector<int> joint_of;  // parent joint of each geometry
  Mat motion;         // pairs x nv: distance change per |dq_i| (collision.SelfCollision.motion)
  // the profile's gains and collision settings (profile.Gains, profile.CollisionSettings)
  double damping = kUnset, kp = kUnset, kp_orientation = kUnset, rho = kUnset, alpha = kUnset, beta = kUnset;
  double selection_hold_weight = kUnset;
  bool collision_enabled = false;
  double activation_distance = kUnset, safety_margin = kUnset;
  // module constants of weights.py and cclik.py (their docstrings say what each means)
  double min_distance = kUnset;        // weights.MIN_DISTANCE
  double switch_tie = kUnset;          // weights.SWITCH_TIE
  double guard_tolerance = kUnset;     // cclik.GUARD_TOLERANCE
  double guard_overshoot = kUnset;     // cclik.GUARD_OVERSHOOT
  double band_tolerance = kUnset;      // cclik.BAND_TOLERANCE
  double min_gradient_norm2 = kUnset;  // cclik.MIN_GRADIENT_NORM2
  int guard_slides = -1;               // cclik.GUARD_SLIDES
  int iterations = 0;                  // cclik.ITERATIONS
  double iteration_tolerance = kUnset; // cclik.ITERATION_TOLERANCE
  std::vector<double> guard_shrink;    // cclik.GUARD_SHRINK
};

// The pairs checked in one step: indices, distances, nearest points and normals (NearPairs).
struct Near {
  std::vector<int> pairs;
  std::vector<double> distance;
  std::vector<Eigen::Vector3d> p_a, p_b, normal;
  std::size_t size() const { return pairs.size(); }
  void clear();
  void push(int pair, double d, const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& n);
  void append(const Near& other);
};

// One step's request: the active descriptors in profile order with their p_d and v_d (Eq. 5).
struct Request {
  std::vector<int> tasks;
  Mat p_d, v_d;                     // tasks x 3
  std::vector<std::uint8_t> has_v;  // 0: hold a latched position (no feed-forward velocity)
  int selected = -1;                // descriptor index of the speech selection (Section V), -1: none
  std::vector<int> head_index;      // q indices set directly (head joints, Section VI)
  std::vector<double> head_value;
  double dt = 0.005;
};

// One step's result (CCLIK.step's StepResult, less what Python adds).
struct Outcome {
  Vec q, qd, qdd, weights;
  Near near;
  Vec errors;  // per request task: |p_d - p| (NaN for orientation-only tasks)
  int clamped = 0;
  bool velocity_scaled = false, guard_acted = false, held = false;
  std::optional<double> min_distance_after;  // none when no pair could be under the activation distance
};

class Step {
 public:
  Step(const std::string& model_text, const std::string& geometry_text, Setup setup);
  void reset(const Vec& q);
  // Take over another solver's whole state (CCLIK.reset's variables): lets tests step the Python
  // reference and this step from exactly the same state.
  void set_state(const Vec& q, const Vec& qd, const Vec& prev_grad_h, const Mat& prev_grad_f,
                 const std::vector<int>& prev_near, const Vec& lower_bound, const Near& exact_at_q, bool covered);
  Outcome step(const Request& request);
  const Setup& setup() const { return s_; }
  int n_pairs() const { return static_cast<int>(geom_.collisionPairs.size()); }

 private:
  // Eqs. 1-5
  void task_rows(const Request& r, Mat& J, Vec& b, Vec& errors);
  // the task Jacobian alone at ``data``'s posture (row-weighted as in task_rows)
  void task_jacobian(pinocchio::Data& data, const Request& r, Mat& J);
  // the stacked task displacement from ``data0``'s posture to ``data1``'s (CCLIK._task_displacement)
  Vec task_displacement(const pinocchio::Data& data0, const pinocchio::Data& data1, const Request& r) const;
  // further iterations within the step (CCLIK._iterate); returns the joints saturated in them
  int iterate(const Request& r, const Vec& b, const Vec& w, Vec& qd_ik, const Vec& lo_v, const Vec& hi_v);
  // Eqs. 9-15 per near pair: the ∂d/∂q rows (Eq. 10) and the switched W_COL_j (Eq. 11)
  void collision_weights(const Near& near, Mat& dd, Mat& w_col);
  // exact distances of ``candidates``; details of those < within
  void scan(pinocchio::Data& data, const std::vector<int>& candidates, double within, std::vector<double>& dist,
            Near& found);
  void near_pairs(double within, Near& out);
  // exact check of the pairs the motion bound cannot rule out at q
  void check(const Vec& q, const Vec& floor, Near& found, Near& bad, Vec& lb);
  void commit(const Near& found, const Vec& lb);
  Vec guard(const Vec& q_new, const Near& near, const Mat& dd, const Vec& band_lo, const Vec& band_hi, bool& acted);

  pinocchio::Model model_;
  pinocchio::GeometryModel geom_;
  std::unique_ptr<pinocchio::Data> data_, check_data_, iter_data_;
  std::unique_ptr<pinocchio::GeometryData> gdata_;
  Setup s_;
  int n_;  // IK joints
  std::vector<Eigen::Matrix3d> reference_rotation_;
  pinocchio::Data::Matrix6x frame_jacobian_;

  // state (CCLIK.reset)
  Vec q_, qd_, prev_grad_h_;
  Mat prev_grad_f_;  // pairs x n
  std::vector<int> prev_near_;
  Vec lower_bound_;
  Near exact_at_q_;
  bool covered_ = false;
};

}  // namespace kagami
