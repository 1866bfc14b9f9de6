// See cclik.hpp. Each block names the CCLIK method of kagami/retarget/cclik.py it mirrors.
#include "cclik.hpp"

#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>

#include <Eigen/Cholesky>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/geometry.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/collision/distance.hpp>
#include <pinocchio/serialization/geometry.hpp>
#include <pinocchio/serialization/model.hpp>
#include <pinocchio/spatial/explog.hpp>

namespace kagami {

namespace {
// weights.joint_limit_gradient (Eq. 7)
double joint_limit_gradient(double q, double lo, double hi) {
  const double r = hi - lo, a = hi - q, b = q - lo;
  return r * r * (2.0 * q - hi - lo) / (4.0 * a * a * b * b);
}

// weights.switched_weights (Eqs. 8 and 11), ``tie``: weights.SWITCH_TIE
double switched(double g, double prev, double tie) {
  const double mag = std::abs(g), before = std::abs(prev);
  return mag - before >= -tie * before ? 1.0 + mag : 1.0;
}

// weights.collision_potential_derivative (Eq. 13), ``min_distance``: weights.MIN_DISTANCE
double collision_potential_derivative(double d, double rho, double alpha, double beta, double min_distance) {
  d = std::max(d, min_distance);
  return -rho * std::exp(-alpha * d) * std::pow(d, -beta) * (beta / d + alpha);
}

// saturation.damped_solve (Eq. 6): W^-1 J^T (J W^-1 J^T + damping^2 I)^-1 b
Vec damped_solve(const Mat& J, const Vec& b, const Vec& w, double damping) {
  const Mat winv_jt = (J.array().rowwise() / w.transpose().array()).matrix().transpose();
  Mat A = J * winv_jt;
  A.diagonal().array() += damping * damping;
  return winv_jt * Eigen::LLT<Mat>(A).solve(b);
}

// saturation.worst_excess
int worst_excess(const Vec& qd, const Vec& lo, const Vec& hi, const Vec& scale, const std::vector<bool>& free) {
  int worst = -1;
  double most = 0.0;
  for (Eigen::Index j = 0; j < qd.size(); ++j) {
    if (!free[j]) continue;
    const double e = std::max(qd[j] - hi[j], lo[j] - qd[j]) / scale[j];
    if (e > most) {
      most = e;
      worst = static_cast<int>(j);
    }
  }
  return worst;
}

// saturation.saturate_in_null_space (Flacco et al.): fix the worst joint at its bound, re-solve the rest
int saturate_in_null_space(const Mat& J, const Vec& b, const Vec& w, double damping, Vec& qd, const Vec& lo,
                           const Vec& hi, const Vec& scale) {
  const Eigen::Index n = qd.size();
  std::vector<bool> free(n, true);
  Vec rhs = b;
  int n_sat = 0;
  while (true) {
    const int j = worst_excess(qd, lo, hi, scale, free);
    if (j < 0) return n_sat;
    qd[j] = std::min(std::max(qd[j], lo[j]), hi[j]);
    free[j] = false;
    ++n_sat;
    rhs -= J.col(j) * qd[j];
    std::vector<Eigen::Index> cols;
    for (Eigen::Index c = 0; c < n; ++c)
      if (free[c]) cols.push_back(c);
    if (cols.empty()) return n_sat;
    Mat Jf(J.rows(), static_cast<Eigen::Index>(cols.size()));
    Vec wf(static_cast<Eigen::Index>(cols.size()));
    for (std::size_t i = 0; i < cols.size(); ++i) {
      Jf.col(static_cast<Eigen::Index>(i)) = J.col(cols[i]);
      wf[static_cast<Eigen::Index>(i)] = w[cols[i]];
    }
    const Vec qf = damped_solve(Jf, rhs, wf, damping);
    for (std::size_t i = 0; i < cols.size(); ++i) qd[cols[i]] = qf[static_cast<Eigen::Index>(i)];
  }
}
}  // namespace

void Near::clear() {
  pairs.clear();
  distance.clear();
  p_a.clear();
  p_b.clear();
  normal.clear();
}

void Near::push(int pair, double d, const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& n) {
  pairs.push_back(pair);
  distance.push_back(d);
  p_a.push_back(a);
  p_b.push_back(b);
  normal.push_back(n);
}

void Near::append(const Near& o) {
  pairs.insert(pairs.end(), o.pairs.begin(), o.pairs.end());
  distance.insert(distance.end(), o.distance.begin(), o.distance.end());
  p_a.insert(p_a.end(), o.p_a.begin(), o.p_a.end());
  p_b.insert(p_b.end(), o.p_b.begin(), o.p_b.end());
  normal.insert(normal.end(), o.normal.begin(), o.normal.end());
}

Step::Step(const std::string& model_text, const std::string& geometry_text, Setup setup) : s_(std::move(setup)) {
  model_.loadFromString(model_text);
  geom_.loadFromString(geometry_text);
  n_ = static_cast<int>(s_.ik.size());
  const auto nq = model_.nq, nv = model_.nv;
  auto need = [](bool ok, const char* what) {
    if (!ok) throw std::invalid_argument(std::string("native CCLIK setup: ") + what);
  };
  need(nq == nv, "the model must have nq == nv (1-DoF joints, fixed base)");
  need(s_.lo_ik.size() == n_ && s_.hi_ik.size() == n_ && s_.vmax_ik.size() == n_, "IK limit sizes");
  need(s_.lo_clamp.size() == nq && s_.hi_clamp.size() == nq, "clamp sizes");
  for (int c : s_.ik) need(c >= 0 && c < nv, "IK index out of range");
  const auto nt = s_.task_frame.size();
  need(s_.task_position.size() == nt && s_.task_orientation.size() == nt && s_.task_weight.size() == nt,
       "task sizes");
  for (int f : s_.task_frame) need(f >= 0 && f < static_cast<int>(model_.nframes), "frame id out of range");
  need(s_.chain.rows() == static_cast<Eigen::Index>(nt) && s_.chain.cols() == n_, "chain mask shape");
  need(s_.support_cols.rows() == model_.njoints && s_.support_cols.cols() == n_, "support mask shape");
  need(s_.joint_of.size() == geom_.geometryObjects.size(), "joint_of size");
  need(s_.motion.rows() == n_pairs() && s_.motion.cols() == nv, "motion bound shape");
  for (double c : {s_.damping, s_.kp, s_.kp_orientation, s_.rho, s_.alpha, s_.beta, s_.selection_hold_weight,
                   s_.activation_distance, s_.safety_margin, s_.min_distance, s_.switch_tie, s_.guard_tolerance,
                   s_.guard_overshoot, s_.band_tolerance, s_.min_gradient_norm2})
    need(std::isfinite(c), "every gain, distance and tolerance must be set (finite)");
  need(s_.guard_slides >= 0, "guard_slides must be set (>= 0)");
  for (double scale : s_.guard_shrink) need(scale > 0.0 && scale < 1.0, "guard_shrink scales must be in (0, 1)");
  data_ = std::make_unique<pinocchio::Data>(model_);
  check_data_ = std::make_unique<pinocchio::Data>(model_);
  gdata_ = std::make_unique<pinocchio::GeometryData>(geom_);
  for (auto& req : gdata_->distanceRequests) {  // as collision.SelfCollision.__init__
    req.enable_signed_distance = true;
    req.gjk_variant = coal::GJKVariant::NesterovAcceleration;
  }
  frame_jacobian_ = pinocchio::Data::Matrix6x::Zero(6, nv);
  reset(pinocchio::neutral(model_));
}

// CCLIK.reset
void Step::reset(const Vec& q) {
  if (q.size() != model_.nq) throw std::invalid_argument("reset: q has the wrong size");
  q_ = q.cwiseMax(s_.lo_clamp).cwiseMin(s_.hi_clamp);
  qd_ = Vec::Zero(model_.nv);
  prev_grad_h_.resize(n_);
  for (int i = 0; i < n_; ++i) prev_grad_h_[i] = joint_limit_gradient(q_[s_.ik[i]], s_.lo_ik[i], s_.hi_ik[i]);
  prev_grad_f_ = Mat::Zero(n_pairs(), n_);
  prev_near_.clear();
  lower_bound_ = Vec::Constant(n_pairs(), -std::numeric_limits<double>::infinity());
  exact_at_q_.clear();
  covered_ = false;
  pinocchio::computeJointJacobians(model_, *data_, q_);
  pinocchio::updateFramePlacements(model_, *data_);
  reference_rotation_.clear();
  for (int f : s_.task_frame) reference_rotation_.push_back(data_->oMf[f].rotation());
}

void Step::set_state(const Vec& q, const Vec& qd, const Vec& prev_grad_h, const Mat& prev_grad_f,
                     const std::vector<int>& prev_near, const Vec& lower_bound, const Near& exact_at_q, bool covered) {
  const bool ok = q.size() == model_.nq && qd.size() == model_.nv && prev_grad_h.size() == n_ &&
                  prev_grad_f.rows() == n_pairs() && prev_grad_f.cols() == n_ && lower_bound.size() == n_pairs();
  if (!ok) throw std::invalid_argument("set_state: wrong sizes");
  for (int k : prev_near)
    if (k < 0 || k >= n_pairs()) throw std::invalid_argument("set_state: pair index out of range");
  for (int k : exact_at_q.pairs)
    if (k < 0 || k >= n_pairs()) throw std::invalid_argument("set_state: pair index out of range");
  q_ = q;
  qd_ = qd;
  prev_grad_h_ = prev_grad_h;
  prev_grad_f_ = prev_grad_f;
  prev_near_ = prev_near;
  lower_bound_ = lower_bound;
  exact_at_q_ = exact_at_q;
  covered_ = covered;
}

// CCLIK._task_velocity and jacobian.task_jacobian (Eqs. 1-5), with the profile's row weights
void Step::task_rows(const Request& r, Mat& J, Vec& b, Vec& errors) {
  int rows = 0;
  bool weighted = false;
  for (int t : r.tasks) {
    rows += 3 * (s_.task_position[t] + s_.task_orientation[t]);
    weighted |= s_.task_weight[t] != 1.0;
  }
  J.resize(rows, n_);
  b.resize(rows);
  errors = Vec::Constant(static_cast<Eigen::Index>(r.tasks.size()), std::numeric_limits<double>::quiet_NaN());
  const double kp = std::min(s_.kp, 1.0 / r.dt);  // capped at 1/dt (CCLIK._task_velocity)
  int row = 0;
  for (std::size_t k = 0; k < r.tasks.size(); ++k) {
    const int t = r.tasks[k], f = s_.task_frame[t];
    const double w = weighted ? s_.task_weight[t] : 1.0;
    frame_jacobian_.setZero();
    pinocchio::getFrameJacobian(model_, *data_, f, pinocchio::LOCAL_WORLD_ALIGNED, frame_jacobian_);
    const auto& oMf = data_->oMf[f];
    if (s_.task_orientation[t]) {
      const Eigen::Vector3d e_w = pinocchio::log3(Eigen::Matrix3d(reference_rotation_[t] * oMf.rotation().transpose()));
      for (int i = 0; i < 3; ++i) {
        for (int c = 0; c < n_; ++c) J(row + i, c) = w * frame_jacobian_(3 + i, s_.ik[c]);
        b[row + i] = w * (s_.kp_orientation * e_w[i]);
      }
      row += 3;
    }
    if (s_.task_position[t]) {
      const Eigen::Vector3d e = r.p_d.row(k).transpose() - oMf.translation();
      errors[k] = e.norm();
      for (int i = 0; i < 3; ++i) {
        for (int c = 0; c < n_; ++c) J(row + i, c) = w * frame_jacobian_(i, s_.ik[c]);
        b[row + i] = w * (r.has_v[k] ? r.v_d(k, i) + kp * (e[i] - r.dt * r.v_d(k, i)) : kp * e[i]);
      }
      row += 3;
    }
  }
}

// SelfCollision.scan
void Step::scan(pinocchio::Data& data, const std::vector<int>& candidates, double within, std::vector<double>& dist,
                Near& found) {
  dist.clear();
  found.clear();
  if (candidates.empty()) return;
  pinocchio::updateGeometryPlacements(model_, data, geom_, *gdata_);
  for (int k : candidates) {
    const coal::DistanceResult& res = pinocchio::computeDistance(geom_, *gdata_, static_cast<std::size_t>(k));
    const double d = res.min_distance;
    dist.push_back(d);
    if (d < within) found.push(k, d, res.nearest_points[0], res.nearest_points[1], res.normal);
  }
}

// CCLIK._near
void Step::near_pairs(double within, Near& out) {
  out = exact_at_q_;
  if (covered_ && within == s_.activation_distance) return;
  std::vector<int> fresh;
  std::vector<bool> known(n_pairs(), false);
  for (int k : exact_at_q_.pairs) known[k] = true;
  for (int k = 0; k < n_pairs(); ++k)
    if (lower_bound_[k] < within && !known[k]) fresh.push_back(k);
  if (fresh.empty()) return;
  std::vector<double> dist;
  Near found;
  scan(*data_, fresh, within, dist, found);
  for (std::size_t i = 0; i < fresh.size(); ++i) lower_bound_[fresh[i]] = dist[i];
  out.append(found);
}

// CCLIK._collision_weights and SelfCollision.gradients (Eqs. 9-15)
void Step::collision_weights(const Near& near, Mat& dd, Mat& w_col) {
  const int k = static_cast<int>(near.size());
  dd.resize(k, n_);
  w_col.resize(k, n_);
  const auto& J = data_->J;  // world frame joint Jacobians [linear; angular]
  for (int p = 0; p < k; ++p) {
    const auto& pair = geom_.collisionPairs[near.pairs[p]];
    const int ja = s_.joint_of[pair.first], jb = s_.joint_of[pair.second];
    const Eigen::Vector3d& n = near.normal[p];
    const Eigen::Vector3d la = near.p_a[p].cross(n), lb = near.p_b[p].cross(n);
    for (int c = 0; c < n_; ++c) {
      const auto col = J.col(s_.ik[c]);
      const double va = s_.support_cols(ja, c) ? n.dot(col.head<3>()) + la.dot(col.tail<3>()) : 0.0;
      const double vb = s_.support_cols(jb, c) ? n.dot(col.head<3>()) + lb.dot(col.tail<3>()) : 0.0;
      dd(p, c) = vb - va;
    }
  }
  Mat grad_f(k, n_);
  for (int p = 0; p < k; ++p)
    grad_f.row(p) = collision_potential_derivative(near.distance[p], s_.rho, s_.alpha, s_.beta, s_.min_distance) *
                     dd.row(p);
  for (int p = 0; p < k; ++p)  // the previous step's ∇f of the pair (zero if it was not near)
    for (int c = 0; c < n_; ++c) w_col(p, c) = switched(grad_f(p, c), prev_grad_f_(near.pairs[p], c), s_.switch_tie);
  for (int q : prev_near_) prev_grad_f_.row(q).setZero();
  for (int p = 0; p < k; ++p) prev_grad_f_.row(near.pairs[p]) = grad_f.row(p);
  prev_near_ = near.pairs;
}

// CCLIK._check
void Step::check(const Vec& q, const Vec& floor, Near& found, Near& bad, Vec& lb) {
  pinocchio::forwardKinematics(model_, *check_data_, q);
  lb = lower_bound_ - s_.motion * (q - q_).cwiseAbs();
  std::vector<int> candidates;
  for (int k = 0; k < n_pairs(); ++k)
    if (lb[k] < s_.activation_distance) candidates.push_back(k);
  std::vector<double> dist;
  scan(*check_data_, candidates, s_.activation_distance, dist, found);
  for (std::size_t i = 0; i < candidates.size(); ++i) lb[candidates[i]] = dist[i];
  bad.clear();
  for (std::size_t i = 0; i < found.size(); ++i)
    if (found.distance[i] < floor[found.pairs[i]] - s_.guard_tolerance)
      bad.push(found.pairs[i], found.distance[i], found.p_a[i], found.p_b[i], found.normal[i]);
}

void Step::commit(const Near& found, const Vec& lb) {
  lower_bound_ = lb;
  exact_at_q_ = found;
  covered_ = true;
}

// CCLIK._guard: slide along the violating pairs' gradients, then shrink, down to holding
Vec Step::guard(const Vec& q_new, const Near& near, const Mat& dd, const Vec& band_lo, const Vec& band_hi,
                bool& acted) {
  Vec floor = Vec::Constant(n_pairs(), s_.safety_margin);
  std::vector<int> row(n_pairs(), -1);
  for (std::size_t i = 0; i < near.size(); ++i) {
    floor[near.pairs[i]] = std::min(s_.safety_margin, near.distance[i]);
    row[near.pairs[i]] = static_cast<int>(i);
  }
  Near found, bad;
  Vec lb;
  check(q_new, floor, found, bad, lb);
  acted = false;
  if (bad.size() == 0) {
    commit(found, lb);
    return q_new;
  }
  acted = true;
  Vec candidate = q_new;
  for (int iter = 0; iter < s_.guard_slides; ++iter) {
    Vec ik_step(n_);
    std::vector<bool> at_hi(n_), at_lo(n_);
    for (int c = 0; c < n_; ++c) {
      const int j = s_.ik[c];
      ik_step[c] = candidate[j] - q_[j];
      at_hi[c] = candidate[j] >= band_hi[j] - s_.band_tolerance;
      at_lo[c] = candidate[j] <= band_lo[j] + s_.band_tolerance;
    }
    bool moved = false;
    for (std::size_t b = 0; b < bad.size(); ++b) {
      const int k = bad.pairs[b], i = row[k];
      if (i < 0) continue;
      Vec gd(n_);
      for (int c = 0; c < n_; ++c) {
        const double g = dd(i, c);
        gd[c] = ((g > 0 && at_hi[c]) || (g < 0 && at_lo[c])) ? 0.0 : g;
      }
      const double norm2 = gd.dot(gd);
      if (norm2 > s_.min_gradient_norm2) {
        ik_step += gd * ((floor[k] + s_.guard_overshoot - bad.distance[b]) / norm2);
        moved = true;
      }
    }
    if (!moved) break;
    for (int c = 0; c < n_; ++c) candidate[s_.ik[c]] = q_[s_.ik[c]] + ik_step[c];
    candidate = candidate.cwiseMax(band_lo).cwiseMin(band_hi);
    check(candidate, floor, found, bad, lb);
    if (bad.size() == 0) {
      commit(found, lb);
      return candidate;
    }
  }
  const Vec step = candidate - q_;
  for (double scale : s_.guard_shrink) {
    Vec trial = q_ + scale * step;
    check(trial, floor, found, bad, lb);
    if (bad.size() == 0) {
      commit(found, lb);
      return trial;
    }
  }
  exact_at_q_.clear();
  covered_ = false;
  return q_;
}

// CCLIK.step
Outcome Step::step(const Request& r) {
  const int nt = static_cast<int>(s_.task_frame.size());
  if (r.p_d.rows() != static_cast<Eigen::Index>(r.tasks.size()) || r.v_d.rows() != r.p_d.rows() ||
      r.has_v.size() != r.tasks.size() || (r.tasks.size() && (r.p_d.cols() != 3 || r.v_d.cols() != 3)))
    throw std::invalid_argument("step: p_d and v_d must be tasks x 3, has_v one per task");
  for (int t : r.tasks)
    if (t < 0 || t >= nt) throw std::invalid_argument("step: task index out of range");
  if (r.selected < -1 || r.selected >= nt) throw std::invalid_argument("step: selected out of range");
  if (r.head_index.size() != r.head_value.size()) throw std::invalid_argument("step: head index/value sizes");
  for (int i : r.head_index)
    if (i < 0 || i >= model_.nq) throw std::invalid_argument("step: head index out of range");
  if (!(r.dt > 0.0)) throw std::invalid_argument("step: dt must be > 0");

  Outcome out;
  pinocchio::computeJointJacobians(model_, *data_, q_);
  pinocchio::updateFramePlacements(model_, *data_);

  // Eqs. 1-5
  Mat J;
  Vec b;
  task_rows(r, J, b, out.errors);

  // Eqs. 7-8
  Vec w_jl(n_), grad_h(n_);
  for (int i = 0; i < n_; ++i) {
    grad_h[i] = joint_limit_gradient(q_[s_.ik[i]], s_.lo_ik[i], s_.hi_ik[i]);
    w_jl[i] = switched(grad_h[i], prev_grad_h_[i], s_.switch_tie);
  }
  prev_grad_h_ = grad_h;

  // Eqs. 9-18
  if (s_.collision_enabled) near_pairs(s_.activation_distance, out.near);
  Mat dd, w_col;
  collision_weights(out.near, dd, w_col);
  const int nc = static_cast<int>(out.near.size());
  Vec w;
  if (nc == 0) {
    w = w_jl;
  } else {
    const double a = 1.0 / (nc + 1);
    w = a * w_jl + (1.0 - a) * (w_col.colwise().sum().transpose() / nc);
  }
  if (r.selected >= 0)
    for (int c = 0; c < n_; ++c)
      if (!s_.chain(r.selected, c)) w[c] *= s_.selection_hold_weight;
  out.weights = w;

  // Eq. 6
  Vec qd_ik = Vec::Zero(n_);
  if (b.size()) {
    const Mat winv_jt = (J.array().rowwise() / w.transpose().array()).matrix().transpose();
    Mat A = J * winv_jt;
    A.diagonal().array() += s_.damping * s_.damping;
    qd_ik = winv_jt * Eigen::LLT<Mat>(A).solve(b);
  }

  out.held = !std::isfinite(qd_ik.sum());
  for (double v : r.head_value) out.held = out.held || !std::isfinite(v);
  if (out.held) qd_ik.setZero();
  const Vec band_lo = s_.lo_clamp.cwiseMin(q_), band_hi = s_.hi_clamp.cwiseMax(q_);
  Vec lo_v(n_), hi_v(n_);  // each IK joint's velocity box: its limit and what keeps it in the band
  for (int c = 0; c < n_; ++c) {
    const int j = s_.ik[c];
    lo_v[c] = std::max(-s_.vmax_ik[c], (band_lo[j] - q_[j]) / r.dt);
    hi_v[c] = std::min(s_.vmax_ik[c], (band_hi[j] - q_[j]) / r.dt);
  }
  out.velocity_scaled = false;
  if (b.size() && !out.held)
    out.velocity_scaled = saturate_in_null_space(J, b, w, s_.damping, qd_ik, lo_v, hi_v, s_.vmax_ik) > 0;

  Vec q_new = q_;
  for (int c = 0; c < n_; ++c) q_new[s_.ik[c]] += qd_ik[c] * r.dt;
  if (!out.held)
    for (std::size_t h = 0; h < r.head_index.size(); ++h) q_new[r.head_index[h]] = r.head_value[h];
  const Vec unclamped = q_new;
  q_new = q_new.cwiseMax(band_lo).cwiseMin(band_hi);
  out.clamped = static_cast<int>((q_new.array() != unclamped.array()).count());

  if (s_.collision_enabled && n_pairs()) {
    // the guard's box: the band, and for the IK joints their velocity limit over dt
    Vec guard_lo = band_lo, guard_hi = band_hi;
    for (int c = 0; c < n_; ++c) {
      const int j = s_.ik[c];
      guard_lo[j] = std::max(guard_lo[j], q_[j] - s_.vmax_ik[c] * r.dt);
      guard_hi[j] = std::min(guard_hi[j], q_[j] + s_.vmax_ik[c] * r.dt);
    }
    q_new = guard(q_new, out.near, dd, guard_lo, guard_hi, out.guard_acted);
  }

  out.qd = (q_new - q_) / r.dt;
  out.qdd = (out.qd - qd_) / r.dt;
  q_ = q_new;
  qd_ = out.qd;
  out.q = q_new;
  if (exact_at_q_.size()) {
    double least = exact_at_q_.distance[0];
    for (double d : exact_at_q_.distance) least = std::min(least, d);
    out.min_distance_after = least;
  }
  return out;
}

}  // namespace kagami
