// The four mobile-manipulation tasks (TASKS.md section 3) on the bimanual robot. Each is a
// MobileEnv; the constants here are shared with the scripted experts (sims/mobile/experts.cc).
//
//   reach        both tool centres within 3 cm of their targets; variants narrow (+-5 cm
//                boxes, default) and wide (+-20 cm, needs base motion).
//   box_lift     a 0.35 x 0.25 x 0.2 m, 1 kg box on a table to the robot's right-front with a
//                random yaw; success: box bottom 15 cm above the table, held 1 s.
//   cabinet_open cabinet front-right, hinge on its right, opened with the right hand;
//                success: door >= 1.0 rad; variants narrow (default) and wide cabinet poses.
//   can_in_bowl  static base; can and bowl on the left, left hand; success: the can rests
//                inside the bowl and the hand has let go.
// In g_r every task is the mirror image (left and right swapped).
#pragma once

#include <memory>
#include <string>

#include "sims/mobile/mobile_env.h"

namespace symflow::sims::mobile {

inline constexpr double kTableTop = 0.72;  // table height (m) of can_in_bowl

struct BoxLiftSpec {
  // The box of the model before a reset resizes it (half sizes, m; the hands press the +-y
  // faces) and the ranges a reset draws from: width (y) 25-45 cm, depth (x) 25-35 cm, height
  // 16-24 cm, mass 0.5-2 kg, friction coefficient 0.6-1.2 (box against pads and table).
  // A coffee-table height: TIAGo++'s shoulders (0.695-1.045 m up) cannot hold the hands pointing
  // down much above a metre, and the boxes are lifted from here by 21-26 cm.
  static constexpr double table_top = 0.62;
  static constexpr double half[3] = {0.175, 0.125, 0.1};
  static constexpr double half_lo[3] = {0.125, 0.125, 0.08}, half_hi[3] = {0.175, 0.225, 0.12};
  static constexpr double mass = 1.0, mass_lo = 0.5, mass_hi = 2.0;
  static constexpr double friction_lo = 0.6, friction_hi = 1.2;
  static constexpr double lift_goal = 0.15;  // bottom above the table (m)
  static constexpr double hold_goal = 1.0;   // seconds
};

struct CabinetSpec {
  // Hinge axis in the cabinet frame (front face towards -x); the handle's offset from the
  // hinge in the door frame. In e the hinge is on the cabinet's right (-y).
  static constexpr double hinge_local[3] = {-0.215, -0.21, 0.8};
  static constexpr double handle_from_hinge[3] = {-0.065, 0.36, 0.0};
  static constexpr double handle_radius = 0.012;
  static constexpr double goal = 1.0;  // door angle (rad)
};

struct CanBowlSpec {
  // The can of the model before a reset resizes it, and the ranges a reset draws from.
  static constexpr double can_radius = 0.03, can_half_height = 0.06, can_mass = 0.25;
  static constexpr double can_radius_lo = 0.025, can_radius_hi = 0.035;
  static constexpr double can_half_height_lo = 0.05, can_half_height_hi = 0.07;
  static constexpr double can_mass_lo = 0.15, can_mass_hi = 0.4;
  static constexpr double bowl_inner_radius = 0.085, bowl_floor = 0.012, bowl_wall_top = 0.07;
};

// Factory used by make_mobile_env(); throws std::invalid_argument on an unknown task/variant.
std::unique_ptr<MobileEnv> make_mobile_task(const std::string& task, const std::string& variant);

}  // namespace symflow::sims::mobile
