// The Env of the bimanual mobile manipulator: one MuJoCo model (robot + a task's scene), the
// whole-body controller, base-frame observations, the reflection, snapshot / restore / mirror.
// Each task (sims/mobile/tasks.cc) derives from MobileEnv and fills in its scene, its reset
// law, its extra observations and its success test.
//
// Observation (obs_dim = 20 + the task's extras), all in the robot base frame:
//   per hand (left, then right): tool-centre position (3), first two columns of the tool
//   rotation (6), gripper opening 0..1 (1); then the task's objects.
// Action (20): per hand target position (3), 6-D orientation (6), gripper command 0..1 (1).
// Reflection g_r: hand blocks swap; positions p -> M p; 6-D (r1, r2) -> (M r1, -M r2); scalars
// stay; M = diag(1, -1, 1).
//
// One control step (10 Hz) = 50 physics steps at 500 Hz; before each physics step the
// controller integrates its joint targets; gravity and Coriolis forces of the robot are
// compensated by hand between mj_step1 and mj_step2 (MuJoCo 2.2.2 has no gravcomp).
#pragma once

#include <mujoco/mujoco.h>

#include <array>
#include <memory>
#include <string>
#include <vector>

#include "common/rng.h"
#include "sims/env.h"
#include "sims/mobile/controller.h"
#include "sims/mobile/robot.h"

namespace symflow::sims {
class MujocoRenderer;
}

namespace symflow::sims::mobile {

inline constexpr int kHandObs = 10;
inline constexpr int kSubsteps = 50;
// Home pose at reset: tool centres at (0.52, +-0.36, 0.95) m in the base frame, pointing forward
// (tool z down), 18 cm above can_in_bowl's can tops; every joint at least 0.31 rad from a limit.
inline constexpr double kHomeLift = 0.25;
inline constexpr std::array<double, 7> kHomeArm = {0.480, 0.322, 1.239, 2.047,
                                                   1.758, 0.944, 1.026};

// The robot's start at reset, drawn uniformly per episode in e (g_r: the mirror image of the
// draw): base position (x in [x_lo, x_hi], y in [-y, y]) and heading ([-yaw, yaw]) in the world,
// torso lift in [lift_lo, lift_hi] (clamped to the joint range; lift_lo < 0 means "the task's home
// lift"), and every arm joint of either arm independently home +- arm (rad, within its limits).
struct StartSpread {
  double x_lo = 0, x_hi = 0, y = 0, yaw = 0;
  double lift_lo = -1, lift_hi = -1;
  double arm = 0;
};

// The reflection on one hand block of 10 (pos 3, 6-D orientation 6, gripper 1) placed at
// `offset` of the other hand: used to build obs and act reflections.
void append_hand_reflection(eq::SignedPerm& p, int at, int from);

class MobileEnv : public Env {
 public:
  ~MobileEnv() override;

  std::string task() const override { return task_; }
  std::string variant() const override { return variant_; }
  const std::vector<std::string>& obs_names() const override { return obs_names_; }
  const std::vector<std::string>& act_names() const override { return act_names_; }
  eq::SignedPerm obs_reflection() const override { return obs_refl_; }
  eq::SignedPerm act_reflection() const override { return act_refl_; }

  void reset(uint64_t seed, MirrorSide config) override;
  void observe(double* obs) const override;
  StepResult step(const double* action) override;
  bool success() const override { return success_; }
  int steps() const override { return steps_; }
  int max_steps() const override { return max_steps_; }
  double control_dt() const override { return kSubsteps * kTimestep; }

  std::vector<double> snapshot() const override;
  void restore(const std::vector<double>& state) override;
  std::vector<double> mirror_state(const std::vector<double>& state) const override;
  Image render(int width, int height) const override;

  // Extras for tests, experts and benchmarks.
  MirrorSide config() const { return config_; }
  uint64_t seed() const { return seed_; }
  const mjModel* model() const { return model_.get(); }
  const mjData* data() const { return data_; }
  mjData* mutable_data() { return data_; }
  const WholeBodyController& controller() const { return *ctrl_; }
  // Raw physics steps with the current ctrl and no controller (the benchmark's reference).
  void raw_physics_steps(int n);
  // Tool-centre pose of a hand in the world frame from the current data.
  void tcp_world(int hand, double* pos, double* rot) const;
  // How far a hand's gripper is open from the current data: 0 closed, 1 fully open.
  double grip_opening(int hand) const;

 protected:
  MobileEnv(std::string task, std::string variant, int max_steps);
  // Called once by the derived constructor: builds the model from scene_xml(), binds ids,
  // names and reflections.
  void init();
  std::unique_ptr<Env> clone_into(std::unique_ptr<MobileEnv> fresh) const;

  // ---- Task hooks ----
  virtual std::string scene_xml() const = 0;  // task bodies inside <worldbody>
  virtual ControllerOptions controller_options() const { return {}; }
  // Arm joints (equal for both arms) and lift of the home pose at reset.
  virtual std::array<double, 7> home_arm() const { return kHomeArm; }
  virtual double home_lift() const { return kHomeLift; }
  // How the robot's start varies around the home pose at the origin (uniform draws; see
  // reset()). The default: no variation.
  virtual StartSpread start_spread() const { return {}; }
  virtual void bind() = 0;  // look up body / joint ids in model_
  // Names of the task's observation entries and their reflection (indices local to them).
  virtual std::vector<std::string> extra_obs_names() const = 0;
  virtual eq::SignedPerm extra_obs_reflection() const = 0;
  // Task state: numbers that are not in mjData (static object poses, targets, timers, ...) and
  // their reflection.
  virtual eq::SignedPerm task_state_reflection() const = 0;
  // Samples the `e` episode: fills task_state_ and the objects' qpos in data_ (robot already
  // at its home pose).
  virtual void sample(Rng& rng) = 0;
  // Writes task_state_ into the model (static body poses, mirrored geometry).
  virtual void apply_task_state() = 0;
  virtual void extra_obs(double* out) const = 0;  // (extra_obs_names().size())
  // After each control step: update timers in task_state_, return the success test.
  virtual bool update_success() = 0;
  // After each physics substep (data_'s contacts are that substep's): for tasks that watch
  // events too brief for a control step to see, e.g. a touch. The default does nothing.
  virtual void after_physics_substep() {}
  virtual double reward() const { return success_ ? 1.0 : 0.0; }

  // Helpers for tasks: pose of world point / rotation in the base frame.
  void to_base(const double* p_world, double* p_base) const;
  void rot_to_base(const double* r_world, double* r_base) const;
  static void set_body_pose(mjModel* m, int body, double x, double y, double z, double yaw);

  std::string task_, variant_;
  int max_steps_;
  ModelPtr model_;
  mjData* data_ = nullptr;
  std::unique_ptr<WholeBodyController> ctrl_;
  std::vector<double> task_state_;
  MirrorSide config_ = MirrorSide::kE;
  uint64_t seed_ = 0;
  int steps_ = 0;
  bool success_ = false;

 private:
  void refresh();  // kinematics + observation cache after a state change
  void check_state(const char* when, int substep) const;

  std::vector<std::string> obs_names_, act_names_;
  eq::SignedPerm obs_refl_, act_refl_;
  std::vector<double> obs_;
  std::vector<double> qpos_keep_;  // refresh(): qpos as it was before mj_kinematics
  std::array<int, mjNWARNING> warn_seen_{};
  mutable std::unique_ptr<MujocoRenderer> renderer_;  // created by the first render()
};

}  // namespace symflow::sims::mobile
