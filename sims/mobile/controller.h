// Whole-body differential-IK controller of the bimanual mobile manipulator.
//
// The policy's 20-D action (per hand: target position 3, 6-D orientation 6, gripper 1, in the
// robot base frame) is tracked by damped least squares over the differential-drive base
// (forward motion along its heading and yaw; it cannot move sideways), the torso lift and the
// two arms. The solve integrates joint targets on a kinematics-only copy of
// the robot (q_des) and sends q_des to the position actuators, so a pad commanded inside an
// object keeps squeezing it (a "current position + step" command would cap the force).
//
// One update() per physics step solves
//   dq = A⁻¹ Jᵀ e + (p - A⁻¹ Jᵀ J p),  A = Jᵀ J + D,  p = β dt (q_nom - q_des) on arms + lift
// with J (12 x 18) the tool-centre Jacobians of both hands (position rows, then rotation rows
// scaled by rot_weight), e the pose errors capped to max speeds times dt, D the damping
// (larger on the base: the cost on base motion) and p the posture step projected onto the
// damped null space of the task without the base. The base columns are weighted by how far the
// targets lie outside the arms' comfortable reach (a band of horizontal distances from the
// shoulders): inside it the base stays, so a residual error never makes it creep. Joints that
// would leave their limits are fixed at the limit and the rest is solved again. Everything is
// symmetric under the reflection (equal left/right weights, a mirror-invariant nominal posture,
// the unicycle commutes with y -> -y, yaw -> -yaw), so mirrored targets from a mirrored state give
// mirrored joint targets up to rounding.
#pragma once

#include <mujoco/mujoco.h>

#include <array>
#include <vector>

#include "sims/mobile/robot.h"

namespace symflow::sims::mobile {

inline constexpr int kIkJoints = 18;  // base x, y, yaw, lift, left arm 7, right arm 7
inline constexpr int kActionDim = 20;

// Nominal arm postures of the published TIAGo++ arm (found with this controller's own IK, base
// fixed, lift held). Forward: tool centre 0.6 m ahead, 0.25 m to the side, 0.8 m up at lift 0.25,
// pointing forward (tool z down), every joint at least 0.56 rad from its limits. Down: 0.45 m
// ahead, 0.2 m to the side, 0.95 m up at lift 0.35, pointing down (tool z forward), 0.30 rad.
inline constexpr std::array<double, 7> kNominalArmForward = {0.755, 0.674, 1.377, 1.793,
                                                             1.190, 0.852, 1.183};
inline constexpr std::array<double, 7> kNominalArmDown = {0.929, -0.813, 1.977, 1.811,
                                                          0.793, -1.119, 0.800};

struct ControllerOptions {
  double damping = 1e-4;           // λ² on every joint
  double base_cost = 0.3;          // extra λ² on base x and y (m² per m² of error)
  double base_yaw_cost = 0.7;      // extra λ² on the base yaw
  bool base_enabled = true;        // false: base x, y, yaw stay where reset() put them
  // The arms' comfortable reach: while both targets lie horizontally between reach_near and
  // reach_far (m) from their shoulders the base stays; beyond the band by reach_blend or more
  // it takes part at base_cost (smoothly in between).
  // A target more than reach_inward (m) across the body from its shoulder (sideways, in the
  // base frame) is outside the band too: the base then turns towards it.
  double reach_near = 0.40, reach_far = 0.6, reach_blend = 0.05, reach_inward = 0.25;
  double rot_weight = 0.3;         // weight of the orientation rows (m per rad)
  double posture_gain = 0.5;       // β: posture error corrected per second, in the null space
  double max_lin_speed = 0.6;      // tool-centre target speed cap (m/s)
  double max_ang_speed = 2.0;      // tool orientation speed cap (rad/s)
  double max_joint_speed = 2.0;    // arm and lift joint speed cap (rad/s or m/s)
  double max_base_speed = 0.5;     // base forward speed cap (m/s)
  double max_base_yaw_speed = 1.0; // base yaw rate cap (rad/s)
  double base_leash = 0.06;        // largest base target offset from the measured base (m)
  double base_yaw_leash = 0.1;     // and in yaw (rad), reapplied every control step
  double max_finger_speed = 0.12;  // finger target speed (m/s)
  // Nominal posture of the posture term (equal for both arms, so mirror-invariant) and lift.
  std::array<double, 7> nominal_arm = kNominalArmForward;
  double nominal_lift = 0.25;
};

// Targets of one hand in the world frame.
struct HandTarget {
  double pos[3] = {0, 0, 0};
  double rot[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};  // row-major rotation matrix
  double grip = 1.0;                            // 1 open .. 0 closed
};

// Gram-Schmidt of the 6-D orientation (r1, r2 = first two columns) into a rotation matrix
// (row-major). Degenerate input (|r1| or the part of r2 orthogonal to r1 below 1e-9) gives the
// identity's corresponding columns.
void rot_from_6d(const double* r6, double* rot);
// The first two columns of a row-major rotation matrix: (r1, r2).
void rot_to_6d(const double* rot, double* r6);

class WholeBodyController {
 public:
  WholeBodyController(const mjModel* m, ControllerOptions opt = {});
  ~WholeBodyController();
  WholeBodyController(const WholeBodyController&) = delete;
  WholeBodyController& operator=(const WholeBodyController&) = delete;

  const ControllerOptions& options() const { return opt_; }

  // q_des := the robot joints of qpos (kRobotJoints entries); finger targets likewise.
  void reset(const double* qpos_robot);
  // Sets the targets from a 20-D action in the base frame given by base pose (x, y, yaw).
  void set_action(const double* action, const double* base_pose);
  void set_targets(const HandTarget& left, const HandTarget& right);
  // One IK step over dt seconds; writes the 22 robot actuator targets to ctrl.
  void update(double dt, double* ctrl);

  const double* q_des() const { return q_des_.data(); }  // (kRobotJoints)
  void set_q_des(const double* q) { std::copy(q, q + kRobotJoints, q_des_.begin()); }
  const HandTarget& target(int hand) const { return target_[hand]; }
  // Tool-centre pose of q_des (world frame): position error norm of each hand after the
  // last update, for tracking diagnostics.
  double last_pos_error(int hand) const { return last_err_[hand]; }

 private:
  // update() in named steps, on one Step (controller.cc: the Jacobians, errors and solution):
  struct Step;
  // Forward kinematics of q_des; the hands' Jacobian rows and pose errors (capped to the speed
  // limits); last_err_.
  void linearize_hands(double dt, Step& s);
  // The damping (with the cost on base motion), the posture step and the base gain.
  void add_damping_and_posture(double dt, Step& s) const;
  // The damped least-squares step, joints that would cross a limit fixed there (up to 3 passes).
  void solve_within_limits(Step& s) const;
  // Speed caps, q_des += dq, the finger targets; writes ctrl.
  void integrate(double dt, const Step& s, double* ctrl);

  const mjModel* m_;
  mjData* kin_;  // kinematics-only copy (qpos = q_des)
  ControllerOptions opt_;
  int site_[2], shoulder_[2];
  std::array<double, kRobotJoints> q_des_{};
  HandTarget target_[2];
  double last_err_[2] = {0, 0};
  std::vector<double> jac_;  // (2 x 3 x nv): position then rotation Jacobian of one site
};

}  // namespace symflow::sims::mobile
