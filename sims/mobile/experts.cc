// Scripted experts of the mobile-manipulation tasks.
//
// Every expert acts only through the 20-D action, computed from the observation. It plans in
// the canonical (e) frame: in a g_r episode it reflects the observation into the e frame,
// plans there with the same seeded variation, and reflects the action back. So its action in a
// mirrored state is exactly the mirrored action, and e and g_r demonstrations are mirror
// images of each other up to the simulator's rounding.
//
// A plan is a list of phases; each phase moves both hands from where the previous phase left
// their commands to goal poses along a minimum-jerk path (orientation by slerp), with a gripper
// command, over a seeded duration. Goal poses are computed from the observation when the phase
// starts.
#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <functional>
#include <stdexcept>

#include "common/rng.h"
#include "sims/mobile/tasks.h"
#include "sims/registry.h"

namespace symflow::sims::mobile {
namespace {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

struct Pose {
  Vec3 p = Vec3::Zero();
  Mat3 R = Mat3::Identity();
};

// Hand h's pose from an observation (base frame).
Pose hand_pose(const double* o, int h) {
  Pose x;
  x.p = Vec3(o[10 * h], o[10 * h + 1], o[10 * h + 2]);
  double r[9];
  rot_from_6d(o + 10 * h + 3, r);
  x.R = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(r);
  return x;
}

// Tool frame with approach axis x (horizontal) and tool z pointing down.
Mat3 tool_frame(const Vec3& approach) {
  Vec3 x = Vec3(approach.x(), approach.y(), 0).normalized();
  Vec3 z(0, 0, -1);
  Mat3 R;
  R.col(0) = x;
  R.col(1) = z.cross(x);
  R.col(2) = z;
  return R;
}

Mat3 rot_z(double a) { return Eigen::AngleAxisd(a, Vec3::UnitZ()).toRotationMatrix(); }

Pose interp(const Pose& a, const Pose& b, double s) {
  Pose r;
  r.p = a.p + s * (b.p - a.p);
  Eigen::Quaterniond qa(a.R), qb(b.R);
  r.R = qa.slerp(s, qb).toRotationMatrix();
  return r;
}

double min_jerk(double t) {
  t = std::clamp(t, 0.0, 1.0);
  return t * t * t * (10 - 15 * t + 6 * t * t);
}

void write_hand(const Pose& x, double grip, double* a) {
  for (int i = 0; i < 3; ++i) a[i] = x.p[i], a[3 + i] = x.R(i, 0), a[6 + i] = x.R(i, 1);
  a[9] = grip;
}

// One phase: goal poses for both hands, grippers and a duration.
struct Phase {
  Pose goal[2];
  double grip[2] = {1, 1};
  double duration = 1.0;
  // After its duration the phase waits (at most `settle_max` s) until both tool centres are
  // within `settle_tol` (m) of their goals: a goal beyond the arms' reach is reached only once
  // the base has driven up to it.
  double settle_tol = 0, settle_max = 0;
};

class ScriptedExpert : public Expert {
 public:
  void reset(const Env& env, uint64_t seed) override {
    const auto* me = dynamic_cast<const MobileEnv*>(&env);
    if (!me)
      throw std::invalid_argument("mobile expert: env '" + env.task() + "' is not a MobileEnv");
    mirror_ = me->config() == MirrorSide::kGr;
    dt_ = env.control_dt();
    obs_refl_ = env.obs_reflection();
    act_refl_ = env.act_reflection();
    rng_.seed(seed * 0xD1B54A32D192ED03ull + 17);
    obs_.assign(env.obs_dim(), 0.0);
    can_.assign(env.obs_dim(), 0.0);
    phase_ = -1;
    t_ = 0;
    started_ = false;
    seeded();
  }

  void act(const Env& env, double* action) override {
    env.observe(obs_.data());
    if (mirror_)
      obs_refl_.apply(obs_.data(), can_.data());
    else
      can_ = obs_;
    const double* o = can_.data();
    if (!started_) {
      for (int h = 0; h < 2; ++h) cmd_[h] = from_[h] = hand_pose(o, h);
      grip_[0] = grip_from_[0] = o[9], grip_[1] = grip_from_[1] = o[19];
      started_ = true;
      next_phase(o);
    }
    // Advance through finished phases (a settling phase also waits for the hands).
    while (phase_ >= 0 && t_ >= cur_.duration) {
      if (t_ < cur_.duration + cur_.settle_max && !settled(o)) break;
      t_ = cur_.settle_max > 0 ? 0.0 : t_ - cur_.duration;
      next_phase(o);
    }
    if (phase_ >= 0) {
      if (replan(phase_)) {
        Phase ph = cur_;
        plan(phase_, o, ph);
        for (int h = 0; h < 2; ++h) cur_.goal[h] = ph.goal[h];
      }
      const double s = min_jerk(t_ / cur_.duration);
      for (int h = 0; h < 2; ++h) {
        cmd_[h] = interp(from_[h], cur_.goal[h], s);
        grip_[h] = grip_from_[h] + s * (cur_.grip[h] - grip_from_[h]);
      }
    }
    track(o);  // closed-loop adjustments of a task (e.g. the door arc)
    double a[kActionDim];
    for (int h = 0; h < 2; ++h) write_hand(cmd_[h], grip_[h], a + 10 * h);
    if (mirror_)
      act_refl_.apply(a, action);
    else
      std::copy(a, a + kActionDim, action);
    t_ += dt_;
  }

 protected:
  virtual void seeded() = 0;  // draws this episode's variation from rng_
  // Fills the next phase from the canonical observation; returns false when the plan ended.
  virtual bool plan(int phase, const double* o, Phase& ph) = 0;
  virtual void track(const double* /*o*/) {}
  // True if the goals of `phase` follow the observation at every step (objects not yet held:
  // their base-frame pose changes when the base moves).
  virtual bool replan(int /*phase*/) const { return false; }

  double U(double lo, double hi) { return symflow::uniform(rng_, lo, hi); }
  // Starts the plan again from its first phase, from where the hands are commanded now (a
  // recovery: the plan's goals are computed from the observation when each phase starts).
  void restart(const double* o) {
    phase_ = -1;
    t_ = 0;
    next_phase(o);
  }
  // Keep a hand where it is currently commanded.
  Pose hold(int h) const { return cmd_[h]; }

  Pose cmd_[2];
  double grip_[2] = {1, 1};
  int phase_ = -1;
  double t_ = 0, dt_ = 0.1;

 private:
  void next_phase(const double* o) {
    for (int h = 0; h < 2; ++h) from_[h] = cmd_[h], grip_from_[h] = grip_[h];
    Phase ph;
    for (int h = 0; h < 2; ++h) ph.goal[h] = cmd_[h], ph.grip[h] = grip_[h];
    if (phase_ >= -1 && plan(phase_ + 1, o, ph)) {
      ++phase_;
      cur_ = ph;
    } else {
      phase_ = -2;  // plan over: hold the last commands
    }
  }

  bool settled(const double* o) const {
    for (int h = 0; h < 2; ++h)
      if ((hand_pose(o, h).p - cur_.goal[h].p).norm() > cur_.settle_tol) return false;
    return true;
  }

  bool mirror_ = false, started_ = false;
  eq::SignedPerm obs_refl_, act_refl_;
  Rng rng_;
  std::vector<double> obs_, can_;
  Pose from_[2];
  double grip_from_[2] = {1, 1};
  Phase cur_;
};

// ---------------------------------------------------------------------------------------------
class BoxLiftExpert : public ScriptedExpert {
 protected:
  void seeded() override {
    clearance_ = U(0.05, 0.08), dz_ = U(-0.03, 0.0), along_ = U(-0.015, 0.015);
    depth_ = U(0.035, 0.045), lift_ = U(0.21, 0.26);
    for (double& s : speed_) s = U(0.85, 1.2);
  }
  bool replan(int phase) const override { return phase >= 1 && phase <= 2; }
  bool plan(int phase, const double* o, Phase& ph) override {
    const double hb[3] = {o[29], o[30], o[31]};  // the box's half sizes (observed)
    if (phase <= 3) {
      // Box geometry from the observation: centre, face normal u (towards +y), long axis v
      // (away from the robot).
      c_ = Vec3(o[20], o[21], o[22]);
      double r[9];
      rot_from_6d(o + 23, r);
      Mat3 Rb = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(r);
      u_ = Rb.col(1), v_ = Rb.col(0);
      if (u_.y() < 0) u_ = -u_;
      if (v_.x() < 0) v_ = -v_;
      u_.z() = 0, v_.z() = 0;
      u_.normalize(), v_.normalize();
    }
    // Hands point down beside the side faces (tool x down, tool y = u, tool z = v): the
    // closed fingers' outer faces are the pads and the wrist stays above the box top.
    Mat3 R;
    R.col(0) = Vec3(0, 0, -1), R.col(1) = u_, R.col(2) = v_;
    auto side = [&](double off, double z) {
      for (int h = 0; h < 2; ++h) {
        const double s = h == 0 ? 1 : -1;
        ph.goal[h].p = c_ + s * u_ * (hb[1] + kHandHalfThick + off) + v_ * along_ + Vec3(0, 0, z);
        ph.goal[h].R = R;
        ph.grip[h] = 0;
      }
    };
    switch (phase) {
      case 0:  // up, clear of the box top, where the hands are
        for (int h = 0; h < 2; ++h) {
          ph.goal[h] = cmd_[h];
          ph.goal[h].p.z() = std::max(cmd_[h].p.z(), c_.z() + hb[2] + 0.12);
          ph.grip[h] = 0;
        }
        ph.duration = 0.8 * speed_[0];
        return true;
      case 1:  // above the two side faces, clear of the box top
        side(clearance_, hb[2] + 0.09);
        ph.duration = 2.2 * speed_[0];
        ph.settle_tol = 0.03, ph.settle_max = 6;
        return true;
      case 2:  // down beside the faces
        side(clearance_, dz_);
        ph.duration = 1.0 * speed_[1];
        ph.settle_tol = 0.015, ph.settle_max = 2;
        return true;
      case 3:  // squeeze: pads 1.4-2 cm inside the faces
        side(-depth_, dz_);
        ph.duration = 1.0 * speed_[2];
        return true;
      case 4:  // let the squeeze build up
        side(-depth_, dz_);
        ph.duration = 0.5;
        return true;
      case 5:  // lift
        side(-depth_, dz_ + lift_);
        ph.duration = 2.0 * speed_[3];
        return true;
      default:
        return false;
    }
  }

 private:
  double clearance_ = 0, dz_ = 0, along_ = 0, depth_ = 0, lift_ = 0;
  double speed_[4] = {1, 1, 1, 1};
  Vec3 c_, u_, v_;
};

// ---------------------------------------------------------------------------------------------
class CabinetExpert : public ScriptedExpert {
 protected:
  void seeded() override {
    pre_ = U(0.11, 0.15), dz_ = U(-0.02, 0.02), omega_ = U(0.4, 0.55), final_ = U(1.2, 1.35);
    for (double& s : speed_) s = U(0.85, 1.2);
    pulling_ = false;
    retries_ = 0;
  }
  // Door frame yaw (base frame) from the handle and hinge positions.
  static double door_yaw(const double* o) {
    const auto& hh = CabinetSpec::handle_from_hinge;
    return std::atan2(o[21] - o[24], o[20] - o[23]) - std::atan2(hh[1], hh[0]);
  }
  bool replan(int phase) const override { return phase <= 1; }
  bool plan(int phase, const double* o, Phase& ph) override {
    const Vec3 handle(o[20], o[21], o[22]);
    const double yaw = door_yaw(o);
    const Vec3 n(std::cos(yaw), std::sin(yaw), 0);  // into the door
    Pose g;
    g.R = tool_frame(n);
    switch (phase) {
      case 0:  // in front of the handle, gripper open
        g.p = handle - pre_ * n + Vec3(0, 0, dz_);
        ph.goal[1] = g, ph.grip[1] = 1, ph.duration = 2.0 * speed_[0];
        ph.settle_tol = 0.02, ph.settle_max = 6;
        return true;
      case 1:  // fingers around the bar
        g.p = handle + Vec3(0, 0, dz_);
        ph.goal[1] = g, ph.grip[1] = 1, ph.duration = 1.0 * speed_[1];
        ph.settle_tol = 0.01, ph.settle_max = 2;
        return true;
      case 2:  // close
        ph.grip[1] = 0, ph.duration = 0.7 * speed_[2];
        return true;
      case 3:  // pull along the arc (track() drives the right hand)
        pulling_ = true;
        theta_cmd_ = best_theta_ = o[26];
        stalled_ = 0;
        ph.grip[1] = 0, ph.duration = 1e9;
        return true;
      default:
        return false;
    }
  }
  void track(const double* o) override {
    if (!pulling_) return;
    const double theta = o[26];
    // A slipped grasp: the door has not moved by 0.02 rad in the last second of pulling. Let
    // go, back off and grasp the handle again where it is now (twice at most).
    if (theta > best_theta_ + 0.02) best_theta_ = theta, stalled_ = 0;
    stalled_ += dt_;
    if (stalled_ > 1.0 && retries_ < 2 && theta < CabinetSpec::goal) {
      ++retries_;
      pulling_ = false;
      grip_[1] = 1;
      restart(o);
      return;
    }
    theta_cmd_ = std::min({theta_cmd_ + omega_ * dt_, theta + 0.15, final_});
    const Vec3 handle(o[20], o[21], o[22]), hinge(o[23], o[24], o[25]);
    const double ahead = theta_cmd_ - theta;
    Vec3 d = handle - hinge;
    d.z() = 0;
    cmd_[1].p = hinge + rot_z(ahead) * d + Vec3(0, 0, handle.z() - hinge.z() + dz_);
    cmd_[1].R = tool_frame(rot_z(door_yaw(o) + ahead) * Vec3::UnitX());
  }

 private:
  double pre_ = 0, dz_ = 0, omega_ = 0, final_ = 0, theta_cmd_ = 0;
  double best_theta_ = 0, stalled_ = 0;
  int retries_ = 0;
  double speed_[3] = {1, 1, 1};
  bool pulling_ = false;
};

// ---------------------------------------------------------------------------------------------
class ReachExpert : public ScriptedExpert {
 protected:
  void seeded() override {
    have_start_ = false;
    duration_ = U(1.8, 3.0);
    for (double& v : via_) v = U(-0.04, 0.04);
  }
  bool replan(int /*phase*/) const override { return true; }  // targets are fixed in the world
  bool plan(int phase, const double* o, Phase& ph) override {
    if (phase > 1) return false;
    if (!have_start_)
      for (int h = 0; h < 2; ++h) start_[h] = cmd_[h].p, have_start_ = true;
    for (int h = 0; h < 2; ++h) {
      ph.goal[h].p = Vec3(o[20 + 3 * h], o[21 + 3 * h], o[22 + 3 * h]);
      ph.goal[h].R = tool_frame(Vec3::UnitX());
      ph.grip[h] = 1;
      // First a seeded via point halfway (variation of the path), then the target.
      if (phase == 0)
        ph.goal[h].p =
            0.5 * (ph.goal[h].p + cmd_[h].p) + Vec3(via_[3 * h], via_[3 * h + 1], via_[3 * h + 2]);
    }
    ph.duration = 0.5 * duration_;
    return true;
  }
  // After the plan: keep the hands on the targets (they are fixed in the world, so their
  // base-frame position moves while the base does).
  void track(const double* o) override {
    if (phase_ != -2) return;
    for (int h = 0; h < 2; ++h) cmd_[h].p = Vec3(o[20 + 3 * h], o[21 + 3 * h], o[22 + 3 * h]);
  }

 private:
  double duration_ = 2;
  double via_[6] = {};
  Vec3 start_[2];  // hand positions when the episode started (for the via point)
  bool have_start_ = false;
};

// ---------------------------------------------------------------------------------------------
class CanInBowlExpert : public ScriptedExpert {
 protected:
  void seeded() override {
    pre_ = U(0.08, 0.10), dz_ = U(0.0, 0.015), over_ = U(0.14, 0.17);
    bx_ = U(-0.01, 0.01), by_ = U(-0.01, 0.01);
    for (double& s : speed_) s = U(0.85, 1.2);
  }
  bool plan(int phase, const double* o, Phase& ph) override {
    using S = CanBowlSpec;
    const Mat3 R = tool_frame(Vec3::UnitX());
    if (phase <= 1) can_ = Vec3(o[20], o[21], o[22]);
    const Vec3 bowl(o[29], o[30], o[31]);
    Pose& g = ph.goal[0];
    g.R = R;
    const double lift_z = can_.z() + dz_ + over_;
    const double place_z = bowl.z() + S::bowl_floor + 0.015 + o[33] + dz_;  // o[33]: half height
    switch (phase) {
      case 0:
        g.p = can_ - pre_ * Vec3::UnitX() + Vec3(0, 0, dz_ + 0.03);
        ph.grip[0] = 1, ph.duration = 2.0 * speed_[0];
        return true;
      case 1:
        g.p = can_ + Vec3(0, 0, dz_);
        ph.grip[0] = 1, ph.duration = 1.0 * speed_[1];
        return true;
      case 2:
        ph.grip[0] = 0, ph.duration = 0.7;
        return true;
      case 3:
        g.p = can_ + Vec3(0, 0, dz_ + over_);
        ph.grip[0] = 0, ph.duration = 1.2 * speed_[2];
        return true;
      case 4:
        g.p = Vec3(bowl.x() + bx_, bowl.y() + by_, lift_z);
        ph.grip[0] = 0, ph.duration = 1.6 * speed_[3];
        return true;
      case 5:
        g.p = Vec3(bowl.x() + bx_, bowl.y() + by_, place_z);
        ph.grip[0] = 0, ph.duration = 1.0 * speed_[4];
        return true;
      case 6:
        ph.grip[0] = 1, ph.duration = 0.7;
        return true;
      case 7:
        g.p = cmd_[0].p + Vec3(0, 0, 0.1);
        ph.grip[0] = 1, ph.duration = 0.9;
        return true;
      case 8:
        g.p = cmd_[0].p - Vec3(0.1, 0, 0);
        ph.grip[0] = 1, ph.duration = 0.8;
        return true;
      default:
        return false;
    }
  }

 private:
  double pre_ = 0, dz_ = 0, over_ = 0, bx_ = 0, by_ = 0;
  double speed_[5] = {1, 1, 1, 1, 1};
  Vec3 can_;
};

}  // namespace
}  // namespace symflow::sims::mobile

namespace symflow::sims {
std::unique_ptr<Expert> make_mobile_expert(const Env& env) {
  using namespace mobile;
  const std::string t = env.task();
  if (t == "box_lift") return std::make_unique<BoxLiftExpert>();
  if (t == "cabinet_open") return std::make_unique<CabinetExpert>();
  if (t == "reach") return std::make_unique<ReachExpert>();
  if (t == "can_in_bowl") return std::make_unique<CanInBowlExpert>();
  throw std::invalid_argument("no mobile-manipulation expert for task '" + t + "'");
}
}  // namespace symflow::sims
