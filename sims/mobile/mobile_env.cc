// MobileEnv: the shared part of every bimanual mobile-manipulation task.
#include "sims/mobile/mobile_env.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>

#include "sims/mujoco_render.h"

namespace symflow::sims::mobile {
namespace {

const char* kWarningNames[mjNWARNING] = {
    "mjWARN_INERTIA", "mjWARN_CONTACTFULL", "mjWARN_CNSTRFULL", "mjWARN_VGEOMFULL",
    "mjWARN_BADQPOS", "mjWARN_BADQVEL",     "mjWARN_BADQACC",   "mjWARN_BADCTRL"};

// Header entries of a snapshot before the MuJoCo arrays.
constexpr int kHeader = 4;  // time, steps, success, config

}  // namespace

void append_hand_reflection(eq::SignedPerm& p, int at, int from) {
  // pos (x, -y, z); r1 -> M r1 = (x, -y, z); r2 -> -M r2 = (-x, y, -z); gripper stays.
  static const int8_t s[kHandObs] = {1, -1, 1, 1, -1, 1, -1, 1, -1, 1};
  for (int i = 0; i < kHandObs; ++i) {
    p.perm[at + i] = from + i;
    p.sign[at + i] = s[i];
  }
}

MobileEnv::MobileEnv(std::string task, std::string variant, int max_steps)
    : task_(std::move(task)), variant_(std::move(variant)), max_steps_(max_steps) {}

MobileEnv::~MobileEnv() {
  if (data_) mj_deleteData(data_);
}

void MobileEnv::init() {
  model_ = load_model_xml(model_xml(scene_xml()), "task '" + task_ + "'");
  data_ = mj_makeData(model_.get());
  ctrl_ = std::make_unique<WholeBodyController>(model_.get(), controller_options());
  bind();
  const char* hands[2] = {"l_", "r_"};
  const char* comp[kHandObs] = {"tcp_x", "tcp_y", "tcp_z", "r1_x", "r1_y",
                                "r1_z",  "r2_x",  "r2_y",  "r2_z", "grip"};
  obs_names_.clear();
  act_names_.clear();
  for (const char* h : hands)
    for (const char* c : comp) {
      obs_names_.push_back(std::string(h) + c);
      act_names_.push_back(std::string(h) + "cmd_" + c);
    }
  const std::vector<std::string> extra = extra_obs_names();
  obs_names_.insert(obs_names_.end(), extra.begin(), extra.end());
  act_refl_ = eq::SignedPerm::identity(kActionDim);
  append_hand_reflection(act_refl_, 0, kHandObs);
  append_hand_reflection(act_refl_, kHandObs, 0);
  obs_refl_ = eq::SignedPerm::identity(obs_dim());
  append_hand_reflection(obs_refl_, 0, kHandObs);
  append_hand_reflection(obs_refl_, kHandObs, 0);
  const eq::SignedPerm ex = extra_obs_reflection();
  if (ex.size() != static_cast<int>(extra.size()))
    throw std::logic_error("task '" + task_ + "': extra observation reflection has size " +
                           std::to_string(ex.size()) + ", names " + std::to_string(extra.size()));
  for (int i = 0; i < ex.size(); ++i) {
    obs_refl_.perm[2 * kHandObs + i] = 2 * kHandObs + ex.perm[i];
    obs_refl_.sign[2 * kHandObs + i] = ex.sign[i];
  }
  obs_refl_.validate("task '" + task_ + "' observation reflection");
  act_refl_.validate("task '" + task_ + "' action reflection");
  const eq::SignedPerm tr = task_state_reflection();
  tr.validate("task '" + task_ + "' task-state reflection");
  task_state_.assign(tr.size(), 0.0);
  obs_.assign(obs_dim(), 0.0);
  qpos_keep_.assign(model_->nq, 0.0);
}

void MobileEnv::reset(uint64_t seed, MirrorSide config) {
  seed_ = seed;
  config_ = config;
  steps_ = 0;
  success_ = false;
  mjModel* m = model_.get();
  mj_resetData(m, data_);
  warn_seen_.fill(0);
  // The start: the home pose (base at the origin, the task's lift and arm posture, grippers
  // open; its own mirror image), varied by the task's start spread; then the task's objects.
  double* q = data_->qpos;
  Rng rng(seed * 0x9E3779B97F4A7C15ull + 0x5DEECE66Dull);
  const StartSpread sp = start_spread();
  q[kBaseX] = uniform(rng, sp.x_lo, sp.x_hi);
  q[kBaseY] = uniform(rng, -sp.y, sp.y);
  q[kBaseYaw] = uniform(rng, -sp.yaw, sp.yaw);
  q[kLift] = sp.lift_lo < 0 ? home_lift() : uniform(rng, sp.lift_lo, sp.lift_hi);
  q[kLift] = std::clamp(q[kLift], 0.0, kLiftMax);
  const std::array<double, 7> home = home_arm();
  for (int h = 0; h < 2; ++h) {
    for (int k = 0; k < kArmJoints; ++k)
      q[kArmStart[h] + k] =
          std::clamp(home[k] + uniform(rng, -sp.arm, sp.arm), kArmLo[k], kArmHi[k]);
    q[kFingerStart[h]] = q[kFingerStart[h] + 1] = kFingerMax;
  }
  std::fill(task_state_.begin(), task_state_.end(), 0.0);
  sample(rng);
  if (config == MirrorSide::kGr) {
    std::vector<double> tmp(m->nq);
    mirror_qpos(m, data_->qpos, tmp.data());
    std::copy(tmp.begin(), tmp.end(), data_->qpos);
    const std::vector<double> ts = task_state_;
    task_state_reflection().apply(ts.data(), task_state_.data());
  }
  apply_task_state();
  mj_forward(m, data_);
  // MuJoCo 2.2's mj_forward leaves the constraint solver's accelerations in qacc_warmstart, the
  // first guess of the next step's solve. The solver stops at a tolerance, so for a box resting
  // on the table (contacts within their margin) the e and g_r solves of mirror-image states ended
  // at different accelerations (angular 348 vs 393 rad/s^2 on box_lift seed 22): the reset state
  // was not the mirror image of e's, though its positions were. A reset is its positions; the
  // first step starts its solve from zero, as after mj_resetData, in e and g_r alike.
  mju_zero(data_->qacc_warmstart, m->nv);
  ctrl_->reset(data_->qpos);
  std::copy(data_->qpos, data_->qpos + kRobotJoints, data_->ctrl);
  refresh();
  check_state("reset", -1);
}

void MobileEnv::refresh() {
  // MuJoCo 2.2's mj_kinematics normalises the free joints' quaternions in qpos in place, and
  // normalising is not idempotent in floating point (the last bit moves). Called here after a
  // step, it made the state a snapshot records differ from the state the next step starts from:
  // a restored snapshot, normalised once more, replayed another episode (box_lift seed 9: the
  // box quaternion's w 0.99885202816643714 vs ...737 after one restore, 5e-4 in the solver's
  // warm start ten steps on). Only the step itself may change qpos.
  std::copy(data_->qpos, data_->qpos + model_->nq, qpos_keep_.begin());
  mj_kinematics(model_.get(), data_);
  std::copy(qpos_keep_.begin(), qpos_keep_.end(), data_->qpos);
  for (int h = 0; h < 2; ++h) {
    double p[3], r[9], rb[9];
    tcp_world(h, p, r);
    double* o = obs_.data() + kHandObs * h;
    to_base(p, o);
    rot_to_base(r, rb);
    rot_to_6d(rb, o + 3);
    o[9] = grip_opening(h);
  }
  extra_obs(obs_.data() + 2 * kHandObs);
}

void MobileEnv::observe(double* obs) const { std::copy(obs_.begin(), obs_.end(), obs); }

void MobileEnv::check_state(const char* when, int substep) const {
  const mjModel* m = model_.get();
  auto where = [&] {
    std::string s = "task '" + task_ + "' (" + config_name(config_) + ", seed " +
                    std::to_string(seed_) + ") at control step " + std::to_string(steps_);
    if (substep >= 0) s += ", physics substep " + std::to_string(substep);
    return s + " (" + when + ")";
  };
  for (int i = 0; i < m->nq; ++i)
    if (!std::isfinite(data_->qpos[i]))
      throw std::runtime_error(where() + ": qpos[" + std::to_string(i) + "] is " +
                               std::to_string(data_->qpos[i]) + "; the simulation is unstable");
  for (int i = 0; i < m->nv; ++i)
    if (!std::isfinite(data_->qvel[i]))
      throw std::runtime_error(where() + ": qvel[" + std::to_string(i) + "] is " +
                               std::to_string(data_->qvel[i]) + "; the simulation is unstable");
  for (int w = 0; w < mjNWARNING; ++w)
    if (data_->warning[w].number > warn_seen_[w])
      throw std::runtime_error(where() + ": MuJoCo raised " + kWarningNames[w] + " (info " +
                               std::to_string(data_->warning[w].lastinfo) +
                               "); the state is invalid or the simulation diverged");
}

StepResult MobileEnv::step(const double* action) {
  for (int i = 0; i < kActionDim; ++i)
    if (!std::isfinite(action[i]))
      throw std::invalid_argument("task '" + task_ + "' step " + std::to_string(steps_) +
                                  ": action[" + std::to_string(i) + "] (" + act_names_[i] +
                                  ") is not finite");
  check_state("before step", -1);
  mjModel* m = model_.get();
  const double base[3] = {data_->qpos[kBaseX], data_->qpos[kBaseY], data_->qpos[kBaseYaw]};
  ctrl_->set_action(action, base);
  for (int k = 0; k < kSubsteps; ++k) {
    ctrl_->update(kTimestep, data_->ctrl);
    mj_step1(m, data_);
    // Gravity and Coriolis compensation of the robot's own joints (objects are separate
    // kinematic trees, so their weight is not included).
    for (int i = 0; i < kRobotJoints; ++i) data_->qfrc_applied[i] = data_->qfrc_bias[i];
    mj_step2(m, data_);
    check_state("physics", k);
    after_physics_substep();
  }
  ++steps_;
  refresh();
  success_ = update_success();
  StepResult r;
  r.success = success_;
  r.reward = reward();
  r.done = success_ || steps_ >= max_steps_;
  return r;
}

void MobileEnv::raw_physics_steps(int n) {
  for (int k = 0; k < n; ++k) mj_step(model_.get(), data_);
}

double MobileEnv::grip_opening(int hand) const {
  return 0.5 * (data_->qpos[kFingerStart[hand]] + data_->qpos[kFingerStart[hand] + 1]) / kFingerMax;
}

void MobileEnv::tcp_world(int hand, double* pos, double* rot) const {
  const int s = mj_name2id(model_.get(), mjOBJ_SITE, tcp_site_name(hand));
  std::memcpy(pos, data_->site_xpos + 3 * s, 3 * sizeof(double));
  std::memcpy(rot, data_->site_xmat + 9 * s, 9 * sizeof(double));
}

void MobileEnv::to_base(const double* p, double* out) const {
  const double c = std::cos(data_->qpos[kBaseYaw]), s = std::sin(data_->qpos[kBaseYaw]);
  const double dx = p[0] - data_->qpos[kBaseX], dy = p[1] - data_->qpos[kBaseY];
  out[0] = c * dx + s * dy;
  out[1] = -s * dx + c * dy;
  out[2] = p[2];
}

void MobileEnv::rot_to_base(const double* r, double* out) const {
  const double c = std::cos(data_->qpos[kBaseYaw]), s = std::sin(data_->qpos[kBaseYaw]);
  for (int j = 0; j < 3; ++j) {
    out[j] = c * r[j] + s * r[3 + j];
    out[3 + j] = -s * r[j] + c * r[3 + j];
    out[6 + j] = r[6 + j];
  }
}

void MobileEnv::set_body_pose(mjModel* m, int body, double x, double y, double z, double yaw) {
  m->body_pos[3 * body] = x, m->body_pos[3 * body + 1] = y, m->body_pos[3 * body + 2] = z;
  m->body_quat[4 * body] = std::cos(0.5 * yaw);
  m->body_quat[4 * body + 1] = 0, m->body_quat[4 * body + 2] = 0;
  m->body_quat[4 * body + 3] = std::sin(0.5 * yaw);
}

std::vector<double> MobileEnv::snapshot() const {
  const mjModel* m = model_.get();
  std::vector<double> s;
  s.reserve(kHeader + m->nq + 3 * m->nv + m->na + m->nu + kRobotJoints + task_state_.size());
  s.push_back(data_->time);
  s.push_back(steps_);
  s.push_back(success_ ? 1 : 0);
  s.push_back(config_ == MirrorSide::kE ? 0 : 1);
  s.insert(s.end(), data_->qpos, data_->qpos + m->nq);
  s.insert(s.end(), data_->qvel, data_->qvel + m->nv);
  s.insert(s.end(), data_->act, data_->act + m->na);
  s.insert(s.end(), data_->ctrl, data_->ctrl + m->nu);
  s.insert(s.end(), data_->qacc_warmstart, data_->qacc_warmstart + m->nv);
  s.insert(s.end(), ctrl_->q_des(), ctrl_->q_des() + kRobotJoints);
  s.insert(s.end(), task_state_.begin(), task_state_.end());
  return s;
}

void MobileEnv::restore(const std::vector<double>& st) {
  const mjModel* m = model_.get();
  const size_t n =
      kHeader + m->nq + m->nv + m->na + m->nu + m->nv + kRobotJoints + task_state_.size();
  if (st.size() != n)
    throw std::invalid_argument("task '" + task_ + "' restore: state has " +
                                std::to_string(st.size()) + " numbers, expected " +
                                std::to_string(n) + " (a snapshot of this task)");
  const double* p = st.data();
  data_->time = *p++;
  steps_ = static_cast<int>(*p++);
  success_ = *p++ != 0;
  config_ = *p++ == 0 ? MirrorSide::kE : MirrorSide::kGr;
  std::copy(p, p + m->nq, data_->qpos), p += m->nq;
  std::copy(p, p + m->nv, data_->qvel), p += m->nv;
  std::copy(p, p + m->na, data_->act), p += m->na;
  std::copy(p, p + m->nu, data_->ctrl), p += m->nu;
  std::copy(p, p + m->nv, data_->qacc_warmstart), p += m->nv;
  ctrl_->set_q_des(p), p += kRobotJoints;
  std::copy(p, p + task_state_.size(), task_state_.begin());
  apply_task_state();
  for (int w = 0; w < mjNWARNING; ++w) warn_seen_[w] = data_->warning[w].number;
  refresh();
}

std::vector<double> MobileEnv::mirror_state(const std::vector<double>& st) const {
  const mjModel* m = model_.get();
  std::vector<double> out = st;
  if (st.size() != snapshot().size())
    throw std::invalid_argument("task '" + task_ + "' mirror_state: state has " +
                                std::to_string(st.size()) + " numbers, expected " +
                                std::to_string(snapshot().size()));
  out[3] = st[3] == 0 ? 1 : 0;  // the mirror of an e episode is a g_r episode
  size_t o = kHeader;
  mirror_qpos(m, st.data() + o, out.data() + o), o += m->nq;
  mirror_qvel(m, st.data() + o, out.data() + o), o += m->nv;
  o += m->na;  // no activations in these models
  const eq::SignedPerm r = robot_joint_reflection();
  r.apply(st.data() + o, out.data() + o), o += m->nu;         // ctrl: one actuator per robot joint
  mirror_qvel(m, st.data() + o, out.data() + o), o += m->nv;  // warm-start accelerations
  r.apply(st.data() + o, out.data() + o), o += kRobotJoints;  // q_des
  task_state_reflection().apply(st.data() + o, out.data() + o);
  return out;
}

std::unique_ptr<Env> MobileEnv::clone_into(std::unique_ptr<MobileEnv> fresh) const {
  fresh->seed_ = seed_;
  fresh->restore(snapshot());
  return fresh;
}

Image MobileEnv::render(int width, int height) const {
  // One renderer per env and image size (OpenGL contexts are per thread: render an env from
  // the thread that uses it).
  if (!renderer_ || renderer_->width() != width || renderer_->height() != height)
    renderer_ = std::make_unique<MujocoRenderer>(model_.get(), width, height);
  // From behind and above the robot, on the sagittal plane, so that a g_r frame is the
  // left-right mirror image of its e frame and the workspace is not hidden by the scene.
  FreeCamera cam;
  cam.azimuth = 0, cam.elevation = -55, cam.distance = 2.3;
  cam.lookat[0] = 0.55, cam.lookat[1] = 0, cam.lookat[2] = 0.7;
  return renderer_->render(data_, cam);
}

}  // namespace symflow::sims::mobile
