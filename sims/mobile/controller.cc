// Whole-body differential IK: see controller.h for the problem solved at every physics step.
#include "sims/mobile/controller.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace symflow::sims::mobile {
namespace {

// IK joint k -> robot joint index (qpos/qvel/ctrl): base 0..2, lift 3, left arm 4..10, right
// arm 13..19.
constexpr int ik_joint(int k) { return k < 11 ? k : k + 2; }

}  // namespace

void rot_from_6d(const double* r6, double* rot) {
  // Columns b1, b2, b3 of the result; r6 = (r1, r2).
  double b1[3] = {r6[0], r6[1], r6[2]};
  double n1 = std::sqrt(b1[0] * b1[0] + b1[1] * b1[1] + b1[2] * b1[2]);
  if (!(n1 > 1e-9)) b1[0] = 1, b1[1] = 0, b1[2] = 0, n1 = 1;
  for (double& v : b1) v /= n1;
  const double d = b1[0] * r6[3] + b1[1] * r6[4] + b1[2] * r6[5];
  double b2[3] = {r6[3] - d * b1[0], r6[4] - d * b1[1], r6[5] - d * b1[2]};
  double n2 = std::sqrt(b2[0] * b2[0] + b2[1] * b2[1] + b2[2] * b2[2]);
  if (!(n2 > 1e-9)) {
    // Any unit vector orthogonal to b1.
    static const double ex[3] = {1, 0, 0}, ey[3] = {0, 1, 0};
    const double* e = std::abs(b1[0]) < 0.9 ? ex : ey;
    const double dd = b1[0] * e[0] + b1[1] * e[1] + b1[2] * e[2];
    for (int i = 0; i < 3; ++i) b2[i] = e[i] - dd * b1[i];
    n2 = std::sqrt(b2[0] * b2[0] + b2[1] * b2[1] + b2[2] * b2[2]);
  }
  for (double& v : b2) v /= n2;
  const double b3[3] = {b1[1] * b2[2] - b1[2] * b2[1], b1[2] * b2[0] - b1[0] * b2[2],
                        b1[0] * b2[1] - b1[1] * b2[0]};
  for (int i = 0; i < 3; ++i) rot[3 * i] = b1[i], rot[3 * i + 1] = b2[i], rot[3 * i + 2] = b3[i];
}

void rot_to_6d(const double* rot, double* r6) {
  for (int i = 0; i < 3; ++i) r6[i] = rot[3 * i], r6[3 + i] = rot[3 * i + 1];
}

WholeBodyController::WholeBodyController(const mjModel* m, ControllerOptions opt)
    : m_(m), kin_(mj_makeData(m)), opt_(opt), jac_(6 * m->nv) {
  for (int h = 0; h < 2; ++h) {
    site_[h] = mj_name2id(m, mjOBJ_SITE, tcp_site_name(h));
    shoulder_[h] = mj_name2id(m, mjOBJ_BODY, h == 0 ? "l_link1" : "r_link1");
    if (site_[h] < 0)
      throw std::invalid_argument(std::string("WholeBodyController: model has no site '") +
                                  tcp_site_name(h) + "'");
  }
  if (m->nv < kRobotJoints || m->nu < kRobotJoints)
    throw std::invalid_argument("WholeBodyController: model has fewer than 22 robot joints");
}

WholeBodyController::~WholeBodyController() { mj_deleteData(kin_); }

void WholeBodyController::reset(const double* qpos_robot) {
  std::copy(qpos_robot, qpos_robot + kRobotJoints, q_des_.begin());
  for (int h = 0; h < 2; ++h) target_[h].grip = q_des_[kFingerStart[h]] / kFingerMax;
}

void WholeBodyController::set_action(const double* a, const double* base) {
  // The base's targets stay on a leash of the measured base pose: a base held back (by the
  // table it drove against) must not let the solve believe the hands are where they are not.
  for (int i = 0; i < 3; ++i) {
    const double leash = i < 2 ? opt_.base_leash : opt_.base_yaw_leash;
    q_des_[i] = base[i] + std::clamp(q_des_[i] - base[i], -leash, leash);
  }
  const double c = std::cos(base[2]), s = std::sin(base[2]);
  // Base frame -> world: p_w = (x, y, 0) + Rz p_b; R_w = Rz R_b.
  const double rz[9] = {c, -s, 0, s, c, 0, 0, 0, 1};
  for (int h = 0; h < 2; ++h) {
    const double* ah = a + 10 * h;
    HandTarget& t = target_[h];
    t.pos[0] = base[0] + c * ah[0] - s * ah[1];
    t.pos[1] = base[1] + s * ah[0] + c * ah[1];
    t.pos[2] = ah[2];
    double rb[9];
    rot_from_6d(ah + 3, rb);
    mju_mulMatMat(t.rot, rz, rb, 3, 3, 3);
    t.grip = std::clamp(ah[9], 0.0, 1.0);
    if (!std::isfinite(ah[9])) t.grip = 0.0;
  }
}

void WholeBodyController::set_targets(const HandTarget& left, const HandTarget& right) {
  target_[0] = left;
  target_[1] = right;
}

// One update()'s problem, built step by step.
struct WholeBodyController::Step {
  using Mat = Eigen::Matrix<double, 12, kIkJoints>;
  using Sq = Eigen::Matrix<double, kIkJoints, kIkJoints>;
  using Vec = Eigen::Matrix<double, kIkJoints, 1>;
  Mat J;                           // position rows, then rotation rows (times rot_weight), per hand
  Eigen::Matrix<double, 12, 1> e;  // pose errors capped to the speed limits
  Vec d, post;      // damping diagonal; posture step towards the nominal posture
  double reach_excess = 0;  // how far (m) a hand target lies outside the comfortable band
  double base_gain = 0;     // 0: the base stays; 1: it takes part at its base cost
  Vec dq;  // the joint step
};

void WholeBodyController::update(double dt, double* ctrl) {
  Step s;
  linearize_hands(dt, s);
  add_damping_and_posture(dt, s);
  solve_within_limits(s);
  integrate(dt, s, ctrl);
}

void WholeBodyController::linearize_hands(double dt, Step& s) {
  // Forward kinematics of the desired configuration on the kinematics-only copy.
  for (int i = 0; i < kRobotJoints; ++i) kin_->qpos[i] = q_des_[i];
  mj_kinematics(m_, kin_);
  mj_comPos(m_, kin_);

  Step::Mat& J = s.J;
  Eigen::Matrix<double, 12, 1>& e = s.e;
  double* jp = jac_.data();
  double* jr = jac_.data() + 3 * m_->nv;
  for (int h = 0; h < 2; ++h) {
    mj_jacSite(m_, kin_, jp, jr, site_[h]);
    for (int r = 0; r < 3; ++r)
      for (int k = 0; k < kIkJoints; ++k) {
        J(6 * h + r, k) = jp[r * m_->nv + ik_joint(k)];
        J(6 * h + 3 + r, k) = opt_.rot_weight * jr[r * m_->nv + ik_joint(k)];
      }
    const double* sh = kin_->xpos + 3 * shoulder_[h];
    const double dx = target_[h].pos[0] - sh[0], dy = target_[h].pos[1] - sh[1];
    const double dist = std::hypot(dx, dy);
    // How far the target lies across the body from its shoulder (base frame, sideways).
    const double yaw = q_des_[kBaseYaw];
    const double lateral = -std::sin(yaw) * dx + std::cos(yaw) * dy;
    const double inward = h == 0 ? -lateral : lateral;
    s.reach_excess = std::max({s.reach_excess, dist - opt_.reach_far, opt_.reach_near - dist,
                               inward - opt_.reach_inward});
    const double* xp = kin_->site_xpos + 3 * site_[h];
    const double* xr = kin_->site_xmat + 9 * site_[h];
    double ep[3] = {target_[h].pos[0] - xp[0], target_[h].pos[1] - xp[1],
                    target_[h].pos[2] - xp[2]};
    // Rotation error: the rotation vector of R_target R_current^T (world frame).
    double rerr[9], q[4], w[3];
    mju_mulMatMatT(rerr, target_[h].rot, xr, 3, 3, 3);
    mju_mat2Quat(q, rerr);
    mju_quat2Vel(w, q, 1.0);
    const double np = std::sqrt(ep[0] * ep[0] + ep[1] * ep[1] + ep[2] * ep[2]);
    const double nw = std::sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
    last_err_[h] = np;
    const double sp = np > opt_.max_lin_speed * dt ? opt_.max_lin_speed * dt / np : 1.0;
    const double sw = nw > opt_.max_ang_speed * dt ? opt_.max_ang_speed * dt / nw : 1.0;
    for (int r = 0; r < 3; ++r) {
      e(6 * h + r) = sp * ep[r];
      e(6 * h + 3 + r) = opt_.rot_weight * sw * w[r];
    }
  }
}

void WholeBodyController::add_damping_and_posture(double dt, Step& s) const {
  // Damping with the cost on base motion; the posture step, towards the nominal arm posture
  // and lift, is projected onto the (damped) null space of the task:
  //   dq = A⁻¹ Jᵀ e + (p - Aa⁻¹ Jaᵀ Ja p),  A = JᵀJ + D,  p = β dt (q_nom - q_des).
  s.d = Step::Vec::Constant(opt_.damping);
  s.post = Step::Vec::Zero();
  s.d(0) += opt_.base_cost, s.d(1) += opt_.base_cost, s.d(2) += opt_.base_yaw_cost;
  const auto& nom = opt_.nominal_arm;
  for (int k = 3; k < kIkJoints; ++k) {
    const double qn = k == 3 ? opt_.nominal_lift : nom[(k - 4) % 7];
    s.post(k) = opt_.posture_gain * dt * (qn - q_des_[ik_joint(k)]);
  }
  // The differential-drive base: column 0 is the forward motion (along the heading of q_des),
  // column 1 (sideways) does not exist, column 2 is the yaw.
  const double c = std::cos(q_des_[kBaseYaw]), sn = std::sin(q_des_[kBaseYaw]);
  s.J.col(0) = c * s.J.col(0) + sn * s.J.col(1);
  s.J.col(1).setZero();
  // The cost of base motion depends on where the targets are: prohibitive while both lie
  // within the arms' comfortable reach (horizontally between reach_near and reach_far from
  // their shoulders), falling to base_cost over the next reach_blend metres either way. So the
  // base drives only towards a target the arms cannot comfortably reach, and a residual pose
  // error the arms cannot remove (a joint limit, an unreachable orientation) never moves it:
  // with targets given in the base frame it would otherwise creep without end.
  const double x = s.reach_excess / opt_.reach_blend;
  const double w = std::clamp(x, 0.0, 1.0);
  s.base_gain = opt_.base_enabled ? w * w * (3 - 2 * w) : 0.0;
  s.J.leftCols<3>() *= s.base_gain;
}

void WholeBodyController::solve_within_limits(Step& s) const {
  using Mat = Step::Mat;
  using Sq = Step::Sq;
  using Vec = Step::Vec;
  const Mat& J = s.J;
  // Solve, then fix joints that would cross a limit at the limit and solve again (twice).
  std::array<bool, kIkJoints> fixed{};
  Vec& dq = s.dq;
  dq = Vec::Zero();
  for (int pass = 0; pass < 3; ++pass) {
    Mat Jf = J;
    Eigen::Matrix<double, 12, 1> ef = s.e;
    Vec p = s.post;
    for (int k = 0; k < kIkJoints; ++k)
      if (fixed[k]) {
        ef -= J.col(k) * dq(k);
        Jf.col(k).setZero();
        p(k) = 0;
      }
    Sq A = Jf.transpose() * Jf;
    A.diagonal() += s.d;
    Vec sol = A.ldlt().solve(Jf.transpose() * ef);
    // The posture step is projected with the base columns removed, so that it never moves
    // the base.
    Mat Ja = Jf;
    Ja.leftCols<3>().setZero();
    Sq Aa = Ja.transpose() * Ja;
    Aa.diagonal() += s.d;
    sol += p - Aa.ldlt().solve(Ja.transpose() * (Ja * p));
    bool changed = false;
    for (int k = 0; k < kIkJoints; ++k) {
      if (fixed[k]) continue;
      dq(k) = sol(k);
      const int j = ik_joint(k);
      if (k < 3) {  // the base has no limits
        dq(k) *= s.base_gain;
        continue;
      }
      if (m_->jnt_limited[j]) {
        const double lo = m_->jnt_range[2 * j], hi = m_->jnt_range[2 * j + 1];
        if (q_des_[j] + dq(k) > hi) dq(k) = hi - q_des_[j], fixed[k] = true, changed = true;
        if (q_des_[j] + dq(k) < lo) dq(k) = lo - q_des_[j], fixed[k] = true, changed = true;
      }
    }
    if (!changed) break;
  }
}

void WholeBodyController::integrate(double dt, const Step& s, double* ctrl) {
  // Speed caps per joint, then integrate.
  // The base as a unicycle: the forward step along the heading at the step's start, then the
  // turn (no sideways motion).
  const double fwd = std::clamp(s.dq(0), -opt_.max_base_speed * dt, opt_.max_base_speed * dt);
  const double heading = q_des_[kBaseYaw];
  q_des_[kBaseX] += fwd * std::cos(heading);
  q_des_[kBaseY] += fwd * std::sin(heading);
  const double yaw_cap = opt_.max_base_yaw_speed * dt;
  q_des_[kBaseYaw] += std::clamp(s.dq(2), -yaw_cap, yaw_cap);
  for (int k = 3; k < kIkJoints; ++k) {
    const double cap = opt_.max_joint_speed * dt;
    const int j = ik_joint(k);
    q_des_[j] += std::clamp(s.dq(k), -cap, cap);
    if (m_->jnt_limited[j])
      q_des_[j] = std::clamp(q_des_[j], m_->jnt_range[2 * j], m_->jnt_range[2 * j + 1]);
  }
  // Fingers: rate-limited towards the commanded opening, both fingers alike.
  for (int h = 0; h < 2; ++h) {
    const double goal = target_[h].grip * kFingerMax, cap = opt_.max_finger_speed * dt;
    for (int f = 0; f < 2; ++f) {
      double& q = q_des_[kFingerStart[h] + f];
      q += std::clamp(goal - q, -cap, cap);
    }
  }
  for (int i = 0; i < kRobotJoints; ++i) ctrl[i] = q_des_[i];
}

}  // namespace symflow::sims::mobile
