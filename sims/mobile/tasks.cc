// The four mobile-manipulation tasks: scenes, reset laws, observations, success tests.
#include "sims/mobile/tasks.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>

#include "sims/registry.h"

namespace symflow::sims::mobile {
namespace {

std::string num(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}
std::string vec3(double x, double y, double z) { return num(x) + " " + num(y) + " " + num(z); }
void yaw_quat(double yaw, double* q) {
  q[0] = std::cos(0.5 * yaw), q[1] = 0, q[2] = 0, q[3] = std::sin(0.5 * yaw);
}

// The reflection of a position (3) and a 6-D orientation (6) block.
void pose_reflection(eq::SignedPerm& p, int at, bool with_rot) {
  static const int8_t s[9] = {1, -1, 1, 1, -1, 1, -1, 1, -1};
  for (int i = 0; i < (with_rot ? 9 : 3); ++i) p.sign[at + i] = s[i];
}
std::vector<std::string> pose_names(const std::string& p, bool with_rot) {
  std::vector<std::string> n = {p + "_x", p + "_y", p + "_z"};
  if (with_rot)
    for (const char* c : {"_r1_x", "_r1_y", "_r1_z", "_r2_x", "_r2_y", "_r2_z"}) n.push_back(p + c);
  return n;
}

std::string table_xml(double hx, double hy, double top) {
  return "<body name=\"table\" pos=\"0.8 0 " + num(top) + "\"><geom type=\"box\" pos=\"0 0 " +
         num(-0.5 * top) + "\" size=\"" + vec3(hx, hy, 0.5 * top) +
         "\" rgba=\"0.55 0.4 0.25 1\"/></body>";
}

// Writes a free body's pose (world) as base-frame position (3) and 6-D orientation (6).
}  // namespace

// ---------------------------------------------------------------------------------------------
class BoxLiftEnv : public MobileEnv {
 public:
  BoxLiftEnv() : MobileEnv("box_lift", "default", 150) { init(); }
  std::unique_ptr<Env> clone() const override { return clone_into(std::make_unique<BoxLiftEnv>()); }

 protected:
  std::string scene_xml() const override {
    const auto& h = BoxLiftSpec::half;
    const double ixx = BoxLiftSpec::mass / 3 * (h[1] * h[1] + h[2] * h[2]);
    const double iyy = BoxLiftSpec::mass / 3 * (h[0] * h[0] + h[2] * h[2]);
    const double izz = BoxLiftSpec::mass / 3 * (h[0] * h[0] + h[1] * h[1]);
    return table_xml(0.32, 0.5, BoxLiftSpec::table_top) +
           "<body name=\"box\" pos=\"0.6 -0.2 0.82\"><freejoint name=\"box\"/>" +
           "<inertial pos=\"0 0 0\" mass=\"" + num(BoxLiftSpec::mass) + "\" diaginertia=\"" +
           vec3(ixx, iyy, izz) + "\"/><geom type=\"box\" size=\"" + vec3(h[0], h[1], h[2]) +
           "\" rgba=\"0.9 0.75 0.3 1\"/></body>";
  }
  ControllerOptions controller_options() const override {
    ControllerOptions o;
    o.nominal_arm = kNominalArmDown;  // the hands press the side faces pointing down
    o.nominal_lift = 0.35;
    return o;
  }
  std::array<double, 7> home_arm() const override { return kNominalArmDown; }
  double home_lift() const override { return kLiftMax; }  // hands start above the box
  // The robot starts 20-45 cm further back than where it works, up to 8 cm to either side,
  // turned up to 0.25 rad, the torso 20-35 cm up, every arm joint within 0.15 rad of home.
  StartSpread start_spread() const override { return {-0.45, -0.20, 0.08, 0.25, 0.20, 0.35, 0.15}; }
  void bind() override {
    table_ = mj_name2id(model_.get(), mjOBJ_BODY, "table");
    box_ = mj_name2id(model_.get(), mjOBJ_BODY, "box");
    box_q_ = model_->jnt_qposadr[mj_name2id(model_.get(), mjOBJ_JOINT, "box")];
    box_geom_ = model_->body_geomadr[box_];
  }
  std::vector<std::string> extra_obs_names() const override {
    std::vector<std::string> n = pose_names("box", true);
    for (const char* c : {"box_half_x", "box_half_y", "box_half_z"}) n.push_back(c);
    return n;
  }
  eq::SignedPerm extra_obs_reflection() const override {
    eq::SignedPerm p = eq::SignedPerm::identity(12);
    pose_reflection(p, 0, true);
    return p;
  }
  // [table x, table y, seconds held above the goal height, box half sizes x y z, mass,
  //  friction]
  eq::SignedPerm task_state_reflection() const override {
    eq::SignedPerm p = eq::SignedPerm::identity(8);
    p.sign[1] = -1;
    return p;
  }
  void sample(Rng& rng) override {
    using S = BoxLiftSpec;
    task_state_[0] = 0.66, task_state_[1] = -0.15, task_state_[2] = 0;
    for (int i = 0; i < 3; ++i) task_state_[3 + i] = uniform(rng, S::half_lo[i], S::half_hi[i]);
    task_state_[6] = uniform(rng, S::mass_lo, S::mass_hi);
    task_state_[7] = uniform(rng, S::friction_lo, S::friction_hi);
    double* q = data_->qpos + box_q_;
    q[0] = 0.52 + uniform(rng, -0.10, 0.10);
    q[1] = -0.10 + uniform(rng, -0.08, 0.08);
    q[2] = BoxLiftSpec::table_top + task_state_[5] + 5e-4;
    yaw_quat(uniform(rng, -0.55, 0.55), q + 3);
  }
  void apply_task_state() override {
    set_body_pose(model_.get(), table_, task_state_[0], task_state_[1], BoxLiftSpec::table_top, 0);
    mjModel* m = model_.get();
    const double* h = task_state_.data() + 3;
    const double mass = task_state_[6];
    for (int i = 0; i < 3; ++i) m->geom_size[3 * box_geom_ + i] = h[i];
    m->geom_rbound[box_geom_] = std::sqrt(h[0] * h[0] + h[1] * h[1] + h[2] * h[2]);
    m->geom_friction[3 * box_geom_] = task_state_[7];
    m->body_mass[box_] = mass;
    m->body_inertia[3 * box_] = mass / 3 * (h[1] * h[1] + h[2] * h[2]);
    m->body_inertia[3 * box_ + 1] = mass / 3 * (h[0] * h[0] + h[2] * h[2]);
    m->body_inertia[3 * box_ + 2] = mass / 3 * (h[0] * h[0] + h[1] * h[1]);
  }
  void extra_obs(double* out) const override {
    double rb[9];
    to_base(data_->xpos + 3 * box_, out);
    rot_to_base(data_->xmat + 9 * box_, rb);
    rot_to_6d(rb, out + 3);
    for (int i = 0; i < 3; ++i) out[9 + i] = task_state_[3 + i];
  }
  bool update_success() override {
    const double* r = data_->xmat + 9 * box_;
    const double* h = task_state_.data() + 3;
    const double bottom = data_->xpos[3 * box_ + 2] - std::abs(r[6]) * h[0] -
                          std::abs(r[7]) * h[1] - std::abs(r[8]) * h[2];
    double& held = task_state_[2];
    held = bottom - BoxLiftSpec::table_top >= BoxLiftSpec::lift_goal ? held + control_dt() : 0.0;
    return held >= BoxLiftSpec::hold_goal - 1e-9;
  }
  double reward() const override { return std::min(1.0, task_state_[2] / BoxLiftSpec::hold_goal); }

 private:
  int table_ = -1, box_ = -1, box_q_ = -1, box_geom_ = -1;
};

// ---------------------------------------------------------------------------------------------
class CabinetEnv : public MobileEnv {
 public:
  explicit CabinetEnv(const std::string& variant)
      : MobileEnv("cabinet_open", variant, 150), wide_(variant == "wide") {
    init();
  }
  std::unique_ptr<Env> clone() const override {
    return clone_into(std::make_unique<CabinetEnv>(variant_));
  }

 protected:
  std::string scene_xml() const override {
    const auto& hl = CabinetSpec::hinge_local;
    const auto& hh = CabinetSpec::handle_from_hinge;
    const std::string wood = "\" rgba=\"0.7 0.7 0.65 1\"/>";
    // Carcass: 0.4 deep, 0.44 wide, its compartment from 0.53 to 1.07 m; door centre at the
    // hinge height.
    const double zc = hl[2];
    auto box = [&](double x, double y, double z, double sx, double sy, double sz) {
      return "<geom type=\"box\" pos=\"" + vec3(x, y, z) + "\" size=\"" + vec3(sx, sy, sz) + wood;
    };
    std::string s = "<body name=\"cabinet\" pos=\"0.98 -0.25 0\">";
    s += box(0, 0, 0.5 * (zc - 0.28), 0.2, 0.22, 0.5 * (zc - 0.28));  // plinth
    s += box(0.19, 0, zc, 0.01, 0.22, 0.28);                          // back
    s += box(0, 0.21, zc, 0.2, 0.01, 0.28);                           // sides
    s += box(0, -0.21, zc, 0.2, 0.01, 0.28);
    s += box(0, 0, zc + 0.27, 0.2, 0.22, 0.01);  // top
    s += "<body name=\"door\" pos=\"" + vec3(hl[0], hl[1], hl[2]) + "\">";
    s += "<joint name=\"door\" type=\"hinge\" axis=\"0 0 1\" limited=\"true\" range=\"0 2.0\" "
         "damping=\"0.5\" frictionloss=\"0.1\"/>";
    s += "<inertial pos=\"0 0.21 0\" mass=\"2\" diaginertia=\"0.07 0.05 0.03\"/>";
    s += "<geom type=\"box\" pos=\"0 0.21 0\" size=\"0.01 0.21 0.27\" rgba=\"0.45 0.55 0.7 1\"/>";
    for (double z : {-0.07, 0.07})
      s += "<geom type=\"box\" pos=\"" + vec3(0.5 * (hh[0] - 0.01), hh[1], z) + "\" size=\"" +
           vec3(0.5 * (-hh[0] - 0.01), 0.008, 0.008) + "\" rgba=\"0.2 0.2 0.2 1\"/>";
    s += "<geom type=\"capsule\" fromto=\"" + vec3(hh[0], hh[1], -0.08) + " " +
         vec3(hh[0], hh[1], 0.08) + "\" size=\"" + num(CabinetSpec::handle_radius) +
         "\" rgba=\"0.2 0.2 0.2 1\"/>";
    s += "<site name=\"handle\" pos=\"" + vec3(hh[0], hh[1], hh[2]) + "\" size=\"0.01\"/>";
    s += "</body></body>";
    return s;
  }
  void bind() override {
    cabinet_ = mj_name2id(model_.get(), mjOBJ_BODY, "cabinet");
    door_ = mj_name2id(model_.get(), mjOBJ_BODY, "door");
    handle_ = mj_name2id(model_.get(), mjOBJ_SITE, "handle");
    door_q_ = model_->jnt_qposadr[mj_name2id(model_.get(), mjOBJ_JOINT, "door")];
  }
  std::vector<std::string> extra_obs_names() const override {
    std::vector<std::string> n = pose_names("handle", false), h = pose_names("hinge", false);
    n.insert(n.end(), h.begin(), h.end());
    n.push_back("door_angle");
    return n;
  }
  eq::SignedPerm extra_obs_reflection() const override {
    eq::SignedPerm p = eq::SignedPerm::identity(7);
    p.sign[1] = p.sign[4] = -1;
    return p;
  }
  // [cabinet x, y, yaw, handedness (+1: hinge on the cabinet's right as built, -1: mirrored),
  //  height offset (m; the plinth grows or shrinks, so the handle is 0.8 m + it above the floor)]
  eq::SignedPerm task_state_reflection() const override {
    eq::SignedPerm p = eq::SignedPerm::identity(5);
    p.sign[1] = p.sign[2] = p.sign[3] = -1;
    return p;
  }
  // narrow: the robot starts 20-40 cm further back than the cabinet's nominal working distance,
  // up to 5 cm to either side, turned up to 0.2 rad; wide: 40-70 cm back, 6 cm, 0.2 rad, so the
  // base has to drive up to the cabinet in every episode.
  StartSpread start_spread() const override {
    if (wide_) return {-0.70, -0.40, 0.06, 0.2, -1, -1, 0.1};
    return {-0.40, -0.20, 0.05, 0.2, -1, -1, 0.1};
  }
  void sample(Rng& rng) override {
    const double dp = wide_ ? 0.10 : 0.05, dyaw = wide_ ? 0.3 : 0.15, dz = wide_ ? 0.1 : 0.06;
    task_state_[0] = 0.98 + uniform(rng, -dp, dp);
    task_state_[1] = -0.25 + uniform(rng, -dp, dp);
    task_state_[2] = uniform(rng, -dyaw, dyaw);
    task_state_[3] = 1;
    task_state_[4] = uniform(rng, -dz, dz);
  }
  void apply_task_state() override {
    const double dz = task_state_[4], zc = CabinetSpec::hinge_local[2];
    set_body_pose(model_.get(), cabinet_, task_state_[0], task_state_[1], dz, task_state_[2]);
    // The plinth reaches from the floor to the compartment: local z from -dz to zc - 0.28.
    const int g = model_->body_geomadr[cabinet_];
    model_->geom_pos[3 * g + 2] = 0.5 * (zc - 0.28 - dz);
    model_->geom_size[3 * g + 2] = 0.5 * (zc - 0.28 + dz);
    model_->geom_rbound[g] = std::sqrt(model_->geom_size[3 * g] * model_->geom_size[3 * g] +
                                       model_->geom_size[3 * g + 1] * model_->geom_size[3 * g + 1] +
                                       model_->geom_size[3 * g + 2] * model_->geom_size[3 * g + 2]);
    const int hand = task_state_[3] < 0 ? -1 : 1;
    if (hand != built_hand_) {
      mirror_subtree_local(model_.get(), cabinet_);
      built_hand_ = hand;
    }
  }
  void extra_obs(double* out) const override {
    to_base(data_->site_xpos + 3 * handle_, out);
    to_base(data_->xpos + 3 * door_, out + 3);
    out[6] = data_->qpos[door_q_];
  }
  bool update_success() override { return data_->qpos[door_q_] >= CabinetSpec::goal; }
  double reward() const override {
    return std::clamp(data_->qpos[door_q_] / CabinetSpec::goal, 0.0, 1.0);
  }

 private:
  bool wide_;
  int cabinet_ = -1, door_ = -1, handle_ = -1, door_q_ = -1;
  int built_hand_ = 1;
};

// ---------------------------------------------------------------------------------------------
class ReachEnv : public MobileEnv {
 public:
  explicit ReachEnv(const std::string& variant)
      : MobileEnv("reach", variant, 100), wide_(variant == "wide") {
    init();
  }
  std::unique_ptr<Env> clone() const override {
    return clone_into(std::make_unique<ReachEnv>(variant_));
  }
  static constexpr double kTol = 0.03;

 protected:
  std::string scene_xml() const override {
    std::string s;
    for (const char* n : {"target_l", "target_r"})
      s += std::string("<body name=\"") + n + "\" pos=\"0.5 0 0.9\"><geom type=\"sphere\" " +
           "size=\"0.03\" contype=\"0\" conaffinity=\"0\" rgba=\"0.2 0.9 0.3 0.5\"/></body>";
    return s;
  }
  void bind() override {
    target_[0] = mj_name2id(model_.get(), mjOBJ_BODY, "target_l");
    target_[1] = mj_name2id(model_.get(), mjOBJ_BODY, "target_r");
  }
  std::vector<std::string> extra_obs_names() const override {
    std::vector<std::string> n = pose_names("target_l", false), r = pose_names("target_r", false);
    n.insert(n.end(), r.begin(), r.end());
    return n;
  }
  eq::SignedPerm extra_obs_reflection() const override { return swap_reflection(); }
  // [left target xyz, right target xyz] (world)
  eq::SignedPerm task_state_reflection() const override { return swap_reflection(); }
  // narrow: the robot starts 25-40 cm back and 5 cm aside, turned up to 0.15 rad; wide: 30-60
  // cm back, 10 cm aside, 0.3 rad.
  StartSpread start_spread() const override {
    if (wide_) return {-0.60, -0.30, 0.10, 0.3, -1, -1, 0.1};
    return {-0.40, -0.25, 0.05, 0.15, -1, -1, 0.1};
  }
  void sample(Rng& rng) override {
    // Both boxes lie right of the sagittal plane, so g_r's targets are out of e's distribution.
    const double d = wide_ ? 0.2 : 0.05;
    const double c[2][3] = {{0.50, 0.08, 0.95}, {0.55, -0.30, 0.82}};
    for (int h = 0; h < 2; ++h)
      for (int i = 0; i < 3; ++i) task_state_[3 * h + i] = c[h][i] + uniform(rng, -d, d);
  }
  void apply_task_state() override {
    for (int h = 0; h < 2; ++h)
      for (int i = 0; i < 3; ++i) model_->body_pos[3 * target_[h] + i] = task_state_[3 * h + i];
  }
  void extra_obs(double* out) const override {
    for (int h = 0; h < 2; ++h) to_base(task_state_.data() + 3 * h, out + 3 * h);
  }
  bool update_success() override {
    for (int h = 0; h < 2; ++h) {
      double p[3], r[9];
      tcp_world(h, p, r);
      const double* t = task_state_.data() + 3 * h;
      if (std::hypot(p[0] - t[0], p[1] - t[1], p[2] - t[2]) > kTol) return false;
    }
    return true;
  }

 private:
  static eq::SignedPerm swap_reflection() {
    eq::SignedPerm p = eq::SignedPerm::identity(6);
    for (int i = 0; i < 3; ++i) p.perm[i] = 3 + i, p.perm[3 + i] = i;
    p.sign[1] = p.sign[4] = -1;
    return p;
  }
  bool wide_;
  int target_[2] = {-1, -1};
};

// ---------------------------------------------------------------------------------------------
class CanInBowlEnv : public MobileEnv {
 public:
  CanInBowlEnv() : MobileEnv("can_in_bowl", "default", 150) { init(); }
  std::unique_ptr<Env> clone() const override {
    return clone_into(std::make_unique<CanInBowlEnv>());
  }

 protected:
  ControllerOptions controller_options() const override {
    ControllerOptions o;
    o.base_enabled = false;  // the real-robot analog keeps its base still
    return o;
  }
  std::string scene_xml() const override {
    using S = CanBowlSpec;
    std::string s = table_xml(0.3, 0.45, kTableTop);
    s += "<body name=\"bowl\" pos=\"0.55 0.05 " + num(kTableTop) + "\">";
    s += "<geom type=\"box\" pos=\"0 0 " + num(0.5 * S::bowl_floor) + "\" size=\"" +
         vec3(S::bowl_inner_radius + 0.006, S::bowl_inner_radius + 0.006, 0.5 * S::bowl_floor) +
         "\" rgba=\"0.3 0.6 0.8 1\"/>";
    const int n = 16;
    const double r = S::bowl_inner_radius + 0.006, hz = 0.5 * (S::bowl_wall_top - S::bowl_floor);
    for (int k = 0; k < n; ++k) {
      const double a = 2 * M_PI * k / n;
      s += "<geom type=\"box\" pos=\"" +
           vec3(r * std::cos(a), r * std::sin(a), S::bowl_floor + hz) + "\" quat=\"" +
           num(std::cos(0.5 * a)) + " 0 0 " + num(std::sin(0.5 * a)) + "\" size=\"" +
           vec3(0.006, 1.15 * M_PI * r / n, hz) + "\" rgba=\"0.3 0.6 0.8 1\"/>";
    }
    s += "</body>";
    // The can: a square-section collision prism (box-box contacts give a stable stance; MuJoCo
    // 2.2's convex collider gives a cylinder a single contact) inside a visual cylinder.
    const double a = S::can_radius * 0.85;
    const double ixy = S::can_mass / 3 * (a * a + S::can_half_height * S::can_half_height);
    s += "<body name=\"can\" pos=\"0.55 0.3 " + num(kTableTop + S::can_half_height) +
         "\"><freejoint name=\"can\"/><inertial pos=\"0 0 0\" mass=\"" + num(S::can_mass) +
         "\" diaginertia=\"" + vec3(ixy, ixy, S::can_mass / 3 * 2 * a * a) + "\"/>";
    s += "<geom type=\"box\" size=\"" + vec3(a, a, S::can_half_height) +
         "\" rgba=\"0.8 0.2 0.2 0.3\"/>";
    s += "<geom type=\"cylinder\" size=\"" + num(S::can_radius) + " " + num(S::can_half_height) +
         "\" contype=\"0\" conaffinity=\"0\" mass=\"0\" rgba=\"0.85 0.15 0.15 1\"/></body>";
    return s;
  }
  void bind() override {
    table_ = mj_name2id(model_.get(), mjOBJ_BODY, "table");
    bowl_ = mj_name2id(model_.get(), mjOBJ_BODY, "bowl");
    can_ = mj_name2id(model_.get(), mjOBJ_BODY, "can");
    can_q_ = model_->jnt_qposadr[mj_name2id(model_.get(), mjOBJ_JOINT, "can")];
    can_v_ = model_->jnt_dofadr[mj_name2id(model_.get(), mjOBJ_JOINT, "can")];
    // Which part of the robot each body is, for the first touch's diagnostics.
    const mjModel* m = model_.get();
    body_part_.assign(size_t(m->nbody), -1);
    body_side_.assign(size_t(m->nbody), -1);
    for (int side = 0; side < 2; ++side) {
      const std::string p = side == 0 ? "l_" : "r_";
      auto mark = [&](const std::string& name, int part) {
        const int b = mj_name2id(m, mjOBJ_BODY, (p + name).c_str());
        if (b < 0) throw std::logic_error("can_in_bowl: no robot body '" + p + name + "'");
        body_part_[size_t(b)] = part, body_side_[size_t(b)] = side;
      };
      mark("fa", 0), mark("fb", 0), mark("hand", 1);
      for (int k = 1; k <= 7; ++k) mark("link" + std::to_string(k), 1 + k);
    }
  }
  std::vector<std::string> extra_obs_names() const override {
    std::vector<std::string> n = pose_names("can", true), b = pose_names("bowl", false);
    n.insert(n.end(), b.begin(), b.end());
    n.push_back("can_radius");
    n.push_back("can_half_height");
    return n;
  }
  eq::SignedPerm extra_obs_reflection() const override {
    eq::SignedPerm p = eq::SignedPerm::identity(14);
    pose_reflection(p, 0, true);
    pose_reflection(p, 9, false);
    return p;
  }
  // [table x, y, bowl x, y, seconds the can has rested in the bowl, released; can radius,
  //  half height, mass; the can's initial x, y; the time the can first tipped over (-1 while
  //  it has not); the first touch: its time (-1 while none), part, arm, and the touching arm's
  //  tool centre point then (diagnostics())]
  eq::SignedPerm task_state_reflection() const override {
    eq::SignedPerm p = eq::SignedPerm::identity(kTaskState);
    p.sign[1] = p.sign[3] = p.sign[9] = -1;
    return p;
  }
  // The base stays (the real-robot analog); the torso starts 15-25 cm up and every arm joint
  // within 0.1 rad of home.
  StartSpread start_spread() const override { return {0, 0, 0, 0, 0.15, 0.25, 0.1}; }
  void sample(Rng& rng) override {
    using S = CanBowlSpec;
    task_state_[0] = 0.78, task_state_[1] = 0.15;
    task_state_[2] = 0.58 + uniform(rng, -0.04, 0.04);
    task_state_[3] = 0.04 + uniform(rng, -0.03, 0.03);
    task_state_[4] = 0;
    task_state_[5] = uniform(rng, S::can_radius_lo, S::can_radius_hi);
    task_state_[6] = uniform(rng, S::can_half_height_lo, S::can_half_height_hi);
    task_state_[7] = uniform(rng, S::can_mass_lo, S::can_mass_hi);
    double* q = data_->qpos + can_q_;
    q[0] = 0.60 + uniform(rng, -0.04, 0.04);
    q[1] = 0.30 + uniform(rng, -0.04, 0.04);
    q[2] = kTableTop + task_state_[6] + 5e-4;
    yaw_quat(uniform(rng, -0.4, 0.4), q + 3);
    task_state_[8] = q[0], task_state_[9] = q[1];
    std::fill(task_state_.begin() + 10, task_state_.begin() + 14, -1.0);
    std::fill(task_state_.begin() + 14, task_state_.end(), 0.0);
  }
  void apply_task_state() override {
    set_body_pose(model_.get(), table_, task_state_[0], task_state_[1], kTableTop, 0);
    set_body_pose(model_.get(), bowl_, task_state_[2], task_state_[3], kTableTop, 0);
    // The can's size and mass: the collision prism (0.85 r square section) and the visual
    // cylinder.
    mjModel* m = model_.get();
    const double r = task_state_[5], hh = task_state_[6], mass = task_state_[7], a = 0.85 * r;
    const int g = m->body_geomadr[can_];
    m->geom_size[3 * g] = m->geom_size[3 * g + 1] = a, m->geom_size[3 * g + 2] = hh;
    m->geom_rbound[g] = std::sqrt(2 * a * a + hh * hh);
    m->geom_size[3 * (g + 1)] = r, m->geom_size[3 * (g + 1) + 1] = hh;
    m->geom_rbound[g + 1] = std::sqrt(r * r + hh * hh);
    m->body_mass[can_] = mass;
    m->body_inertia[3 * can_] = m->body_inertia[3 * can_ + 1] = mass / 3 * (a * a + hh * hh);
    m->body_inertia[3 * can_ + 2] = mass / 3 * 2 * a * a;
  }
  void extra_obs(double* out) const override {
    double rb[9];
    to_base(data_->xpos + 3 * can_, out);
    rot_to_base(data_->xmat + 9 * can_, rb);
    rot_to_6d(rb, out + 3);
    const double b[3] = {task_state_[2], task_state_[3], kTableTop};
    to_base(b, out + 9);
    out[12] = task_state_[5], out[13] = task_state_[6];
  }
  void after_physics_substep() override {
    if (task_state_[11] < 0) record_first_touch();
  }
  bool update_success() override {
    if (task_state_[10] < 0 && can_tilt_deg() > kTipped) task_state_[10] = data_->time;
    const bool ok = can_set_in_bowl() && nearest_hand() >= 0.07;
    double& rest = task_state_[4];
    rest = ok ? rest + control_dt() : 0.0;
    return rest >= 0.5 - 1e-9;
  }
  // The stage the task is in, so that an episode's score (the largest reward of its steps) is
  // the furthest stage it reached: 0.25 the can lifted (its bottom kLifted above the table),
  // 0.5 the can's centre within the bowl's rim (the success test's horizontal condition) and
  // off the table, 0.75 the can set in the bowl (the success test without the hands' distance
  // and the 0.5 s of rest), 1 success. Distances and heights only: the same in a mirror twin.
  double reward() const override {
    if (success_) return 1.0;
    if (can_set_in_bowl()) return 0.75;
    const double bottom = can_bottom();
    if (can_within_rim() && bottom > 0.5 * CanBowlSpec::bowl_floor) return 0.5;
    return bottom > kLifted ? 0.25 : 0.0;
  }
  // Where an episode that never lifted the can stopped: tipped over (tilt near 90 degrees),
  // pushed away, or left standing with the hands beside it; and what the episode drew, and when
  // and how the robot first touched the can, to ask which episodes fail and why.
  std::vector<std::string> diagnostic_names() const override {
    return {"can_tilt_deg",        "can_moved_m",    "hand_can_m",     "can_radius_m",
            "can_half_height_m",   "can_mass_kg",    "tipped_at_s",    "touched_at_s",
            "touch_part",          "touch_near_arm", "touch_tcp_dz_m", "touch_tcp_dxy_m",
            "touch_tcp_speed_mps", "touch_grip_open"};
  }
  // The can axis' angle from the vertical, its centre's horizontal distance from where the
  // episode started it, the nearest tool centre point's distance from its centre; the can's
  // radius, half height and mass; the time its tilt first passed kTipped (-1 if it never did);
  // the time of the first physics substep with the robot touching the can (-1 if none had),
  // the part that touched it (0 a finger, 1 the palm, 1 + k arm link k; -1 none), whether it
  // was of the arm on the can's side of the robot (1; 0 the other arm; -1 none), and that
  // arm's tool centre point then: its height above the can's centre, its horizontal distance
  // from it and its speed, and how far its gripper was open (0 closed, 1 fully open; all 0 if
  // never touched).
  void diagnostics(double* out) const override {
    const double* c = data_->xpos + 3 * can_;
    out[0] = can_tilt_deg();
    out[1] = std::hypot(c[0] - task_state_[8], c[1] - task_state_[9]);
    out[2] = nearest_hand();
    std::copy(task_state_.begin() + 5, task_state_.begin() + 8, out + 3);
    std::copy(task_state_.begin() + 10, task_state_.end(), out + 6);
  }

 private:
  static constexpr int kTaskState = 18;
  void record_first_touch() {
    const mjModel* m = model_.get();
    for (int i = 0; i < data_->ncon; ++i) {
      const int b1 = m->geom_bodyid[data_->contact[i].geom1];
      const int b2 = m->geom_bodyid[data_->contact[i].geom2];
      const int robot = b1 == can_ ? b2 : b2 == can_ ? b1 : -1;
      if (robot < 0 || body_part_[size_t(robot)] < 0) continue;
      double c[3];
      to_base(data_->xpos + 3 * can_, c);
      const int can_side = c[1] >= 0 ? 0 : 1;  // the left arm (0) is on the base's +y side
      const int arm = body_side_[size_t(robot)];
      double p[3], r[9], v[6];
      tcp_world(arm, p, r);
      mj_objectVelocity(m, data_, mjOBJ_SITE, mj_name2id(m, mjOBJ_SITE, tcp_site_name(arm)), v,
                        0);  // [angular, linear], world-aligned
      const double* w = data_->xpos + 3 * can_;
      task_state_[11] = data_->time;
      task_state_[12] = body_part_[size_t(robot)];
      task_state_[13] = arm == can_side ? 1 : 0;
      task_state_[14] = p[2] - w[2];
      task_state_[15] = std::hypot(p[0] - w[0], p[1] - w[1]);
      task_state_[16] = std::hypot(v[3], v[4], v[5]);
      task_state_[17] = grip_opening(arm);
      return;
    }
  }
  static constexpr double kTipped = 45.0;  // degrees from the vertical
  double can_tilt_deg() const {
    return std::acos(std::clamp(data_->xmat[9 * can_ + 8], -1.0, 1.0)) * 180.0 / M_PI;
  }
  // The nearest tool centre point's distance from the can's centre (m).
  double nearest_hand() const {
    const double* c = data_->xpos + 3 * can_;
    double d = std::numeric_limits<double>::infinity();
    for (int h = 0; h < 2; ++h) {
      double p[3], r[9];
      tcp_world(h, p, r);
      d = std::min(d, std::hypot(p[0] - c[0], p[1] - c[1], p[2] - c[2]));
    }
    return d;
  }
  static constexpr double kLifted = 0.02;  // m
  // The can's bottom above the table top (m), if upright.
  double can_bottom() const { return data_->xpos[3 * can_ + 2] - task_state_[6] - kTableTop; }
  bool can_within_rim() const {
    const double* c = data_->xpos + 3 * can_;
    const double dxy = std::hypot(c[0] - task_state_[2], c[1] - task_state_[3]);
    return dxy < CanBowlSpec::bowl_inner_radius - task_state_[5] + 0.005;
  }
  // Inside the rim, on the bowl's floor, upright and at rest.
  bool can_set_in_bowl() const {
    const double* v = data_->qvel + can_v_;
    return can_within_rim() && can_bottom() < CanBowlSpec::bowl_floor + 0.02 &&
           data_->xmat[9 * can_ + 8] > 0.9 && std::hypot(v[0], v[1], v[2]) < 0.05;
  }

  int table_ = -1, bowl_ = -1, can_ = -1, can_q_ = -1, can_v_ = -1;
  std::vector<int> body_part_, body_side_;  // per body: touch_part and arm (0 left), or -1
};

// ---------------------------------------------------------------------------------------------
std::unique_ptr<MobileEnv> make_mobile_task(const std::string& task, const std::string& variant) {
  auto bad_variant = [&](const std::string& allowed) {
    return std::invalid_argument("task '" + task + "': unknown variant '" + variant +
                                 "' (variants: " + allowed + ")");
  };
  const bool def = variant.empty() || variant == "default";
  if (task == "box_lift") {
    if (!def) throw bad_variant("default");
    return std::make_unique<BoxLiftEnv>();
  }
  if (task == "can_in_bowl") {
    if (!def) throw bad_variant("default");
    return std::make_unique<CanInBowlEnv>();
  }
  if (task == "cabinet_open" || task == "reach") {
    if (!def && variant != "narrow" && variant != "wide") throw bad_variant("narrow, wide");
    const std::string v = def ? "narrow" : variant;
    if (task == "reach") return std::make_unique<ReachEnv>(v);
    return std::make_unique<CabinetEnv>(v);
  }
  throw std::invalid_argument("unknown mobile-manipulation task '" + task +
                              "' (tasks: reach, box_lift, cabinet_open, can_in_bowl)");
}

}  // namespace symflow::sims::mobile

namespace symflow::sims {
std::unique_ptr<Env> make_mobile_env(const std::string& task, const std::string& variant) {
  return mobile::make_mobile_task(task, variant);
}
}  // namespace symflow::sims
