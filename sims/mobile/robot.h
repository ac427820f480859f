// The TIAGo++-like bimanual mobile manipulator, generated as MJCF text so that the right half is
// the exact mirror image of the left half, and its reflection on joint space.
//
// Layout of the robot's joints (the robot is the first kinematic tree of every model, so these
// are its indices in qpos, qvel and ctrl alike; one position actuator per joint):
//   0 base_x (slide)  1 base_y (slide)  2 base_yaw (hinge z)  3 lift (slide z, 0..0.35 m)
//   4..10  l_j1..l_j7   11 l_fa  12 l_fb   (left arm, then its two fingers)
//   13..19 r_j1..r_j7   20 r_fa  21 r_fb   (right arm, then its two fingers)
//
// Mirror construction (M = diag(1, -1, 1), the reflection in the sagittal x-z plane): a right
// body sits at the mirror (x, -y, z) of its left twin with the mirrored orientation M R M
// (quaternion (w, -x, y, -z)); a right hinge axis is -M a (x and z components negated, y kept);
// a right slide axis is M a. So a mirrored pose has the same joint values on both arms: the
// joint-space reflection is the arm swap with base_y and base_yaw negated. The left arm is the
// published TIAGo++ left arm (MuJoCo Menagerie pal_tiago_dual: link offsets, rotated joint
// frames, masses and inertias; robot.cc), the right arm its exact mirror image.
#pragma once

#include <mujoco/mujoco.h>

#include <array>
#include <memory>
#include <string>
#include <vector>

#include "equivariance/signed_perm.h"

namespace symflow::sims::mobile {

inline constexpr int kBaseX = 0, kBaseY = 1, kBaseYaw = 2, kLift = 3;
inline constexpr int kArmJoints = 7;
inline constexpr int kArmStart[2] = {4, 13};      // first arm joint of the left / right arm
inline constexpr int kFingerStart[2] = {11, 20};  // first finger joint of the left / right hand
inline constexpr int kRobotJoints = 22;           // qpos = qvel = ctrl entries of the robot
inline constexpr double kFingerMax = 0.045;       // finger travel (m), 0 = closed
inline constexpr double kLiftMax = 0.35;
inline constexpr double kShoulderY = 0.19;
inline constexpr double kBaseRadius = 0.27;
// Tool centre: between the fingers at mid finger length; the fingertips' front faces are
// kFingertipAhead further along the tool x (approach) axis.
inline constexpr double kFingertipAhead = 0.035;
inline constexpr double kFingerHalfWidth = 0.02;   // finger half extent along the tool z axis
inline constexpr double kFingerHalfThick = 0.012;  // finger half extent along the tool y axis
// Closed fingers' outer faces are this far from the tool centre along the tool y axis: the
// pads of the two-handed box squeeze (the wrist links are thinner, the palm as wide).
inline constexpr double kHandHalfThick = 2 * kFingerHalfThick;

// Arm joint limits (rad), TIAGo-like; equal for both arms.
inline constexpr std::array<double, 7> kArmLo = {-1.1781, -1.1781, -0.785398, -0.392699,
                                                 -2.0944, -1.41372, -2.0944};
inline constexpr std::array<double, 7> kArmHi = {1.5708, 1.5708, 3.92699, 2.35619,
                                                 2.0944, 1.41372, 2.0944};

// Site names of the two tool centres.
inline const char* tcp_site_name(int hand) { return hand == 0 ? "l_tcp" : "r_tcp"; }

// The physics options every model uses: 500 Hz, Euler, Newton solver, elliptic friction cone
// with impratio 10 (what holds a box between two pads without creep in MuJoCo 2.2.2).
inline constexpr double kTimestep = 0.002;

// <body name="base"> ... </body>: the whole robot, to be placed first in <worldbody>.
std::string robot_body_xml();
// <position .../> lines of the 22 robot actuators (inside <actuator>).
std::string robot_actuator_xml();
// A complete MJCF document: options, defaults, floor, lights, the robot, then `world_extra`
// (the task's bodies, placed after the robot so the robot's indices above hold).
std::string model_xml(const std::string& world_extra);

// Compiles MJCF text from memory; throws std::runtime_error with MuJoCo's message.
struct ModelDeleter {
  void operator()(mjModel* m) const { mj_deleteModel(m); }
};
struct DataDeleter {
  void operator()(mjData* d) const { mj_deleteData(d); }
};
using ModelPtr = std::unique_ptr<mjModel, ModelDeleter>;
using DataPtr = std::unique_ptr<mjData, DataDeleter>;
ModelPtr load_model_xml(const std::string& xml, const std::string& what);

// The reflection on the 22 robot joints (positions and velocities alike).
eq::SignedPerm robot_joint_reflection();

// Mirror of a whole qpos / qvel of a model whose robot is built as above. Free joints: position
// (x, -y, z), quaternion (w, -x, y, -z), linear velocity M v, angular velocity -M w (the free
// joint's angular velocity is in the body frame, where the same rule holds). Other non-robot
// hinge and slide joints keep their value: the task mirrors their geometry in the model (see
// mirror_subtree_local).
void mirror_qpos(const mjModel* m, const double* qpos, double* out);  // (nq)
void mirror_qvel(const mjModel* m, const double* qvel, double* out);  // (nv)

// Mirrors, in the model, everything below body `root` in root's own frame (local y -> -y):
// child body positions and orientations, inertial frames, geoms, sites, joint anchors and axes.
// An involution: applying it twice restores the model exactly.
void mirror_subtree_local(mjModel* m, int root);

// Pose helpers. Quaternions are MuJoCo's (w, x, y, z).
inline void mirror_point(const double* p, double* out) {
  out[0] = p[0], out[1] = -p[1], out[2] = p[2];
}
inline void mirror_quat(const double* q, double* out) {
  out[0] = q[0], out[1] = -q[1], out[2] = q[2], out[3] = -q[3];
}

}  // namespace symflow::sims::mobile
