// The Push-T feedback expert: every action is a function of the current state alone.
//
// The planner expert (pusht_expert.cc) commits to a push and a route of waypoints and follows
// them with counters and seeded draws the policy never sees. This one recomputes everything at
// every control step from (agent position, agent velocity, block pose), the quantities the
// policy observes (the velocity from two consecutive observations), so the expert's action
// chunk is a function of the policy's input and the flow-matching loss can approach zero.
//
// In the frame of the block's centre of gravity (CoG, T-local (0, 45); "local" below), with the
// pose errors el (goal CoG - CoG, local) and eth (goal angle - angle):
//  1. The push. Candidates are the two rotation pushes that turn the right way (bar bottom at
//     x = ±45 from below, bar top at the shoulder from above) and the three translations
//     through the CoG (stem side at the CoG height along x, bar bottom or stem top along y). A
//     candidate whose corridor (the strip behind its contact point along its direction) holds
//     the agent and that still has work left is continued; otherwise the priority rule picks:
//     rotation while |eth| > angle_tol (the face whose side effect reduces the y error, or the
//     nearer one when that error is small), else the translation axis with the larger error.
//     A push whose standoff point lies outside the agent's reach (block at a wall) is skipped.
//  2. The action. In the corridor: the contact point advanced by the remaining push length
//     (|eth| / 0.009 rad per px for rotations, capped at 60 px; the error for translations), a
//     proportional law the closed loop turns into a push that ends where the error vanishes.
//     Touching the block elsewhere: back off 15 px radially. On the push line behind the
//     standoff point, or with a clear straight way there: the standoff point; with a clear way
//     to the push line's entry point (on a circle of ~112 px about the CoG), that point.
//     Otherwise around the block along its outline at a clearance, the shorter way round unless
//     a wall closes it.
// Everything is decided in the block's frame with no preferred side, so the g_r state gives
// the mirrored action (tested).
#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>

#include "sims/pusht.h"

namespace symflow::sims {

using namespace pusht;

namespace {


struct Push {
  double a0[2];   // agent centre at contact, local px
  double dir[2];  // push direction, local (unit)
  double dist;    // remaining push length, px
};

// A point (local) relative to a push: s along its direction from the contact point (negative
// behind it), h across it.
struct LineCoords {
  double s, h;
};
LineCoords line_coords(const Push& p, const double pl[2]) {
  const double dx = pl[0] - p.a0[0], dy = pl[1] - p.a0[1];
  return {dx * p.dir[0] + dy * p.dir[1], dx * p.dir[1] - dy * p.dir[0]};
}

}  // namespace

void PushTFeedbackExpert::reset(const Env& env, uint64_t) {
  if (!dynamic_cast<const PushTEnv*>(&env))
    throw std::invalid_argument("PushTFeedbackExpert::reset: the environment is not a PushTEnv");
}

void PushTFeedbackExpert::act(const Env& env_base, double* action) {
  const auto* env = dynamic_cast<const PushTEnv*>(&env_base);
  if (!env)
    throw std::invalid_argument("PushTFeedbackExpert::act: the environment is not a PushTEnv");
  const Pose pose = env->block_pose();
  const auto cog = env->block_cog();
  const auto agent = env->agent_position();
  const auto vel = env->agent_velocity();
  const double c = std::cos(pose.theta), s = std::sin(pose.theta);
  auto to_world = [&](const double l[2], double out[2]) {
    out[0] = cog[0] + c * l[0] - s * l[1];
    out[1] = cog[1] + s * l[0] + c * l[1];
  };
  auto to_local_vec = [&](double x, double y, double out[2]) {
    out[0] = c * x + s * y;
    out[1] = -s * x + c * y;
  };
  const double gc = std::cos(kGoalTheta), gs = std::sin(kGoalTheta);
  double el[2], pl[2], vl[2];
  to_local_vec(-gs * kCogY - cog[0], gc * kCogY - cog[1], el);
  to_local_vec(agent[0] - cog[0], agent[1] - cog[1], pl);
  to_local_vec(vel[0], vel[1], vl);
  const double eth = wrap_angle(kGoalTheta - pose.theta);

  // Whether a world point is within the agent's reach, `margin` px inside the action limit.
  auto in_reach = [](const double w[2], double margin = 0.0) {
    const double lim = kActionLimit - margin;
    return std::abs(w[0]) <= lim && std::abs(w[1]) <= lim;
  };
  auto reachable = [&](const double l[2]) {  // the same for a local point, 1 px inside
    double w[2];
    to_world(l, w);
    return in_reach(w, 1.0);
  };
  auto standoff_point = [&](const Push& p, double out[2]) {
    out[0] = p.a0[0] - p.dir[0] * opt_.standoff;
    out[1] = p.a0[1] - p.dir[1] * opt_.standoff;
  };

  // ---- candidates ----
  const double side = eth > 0 ? 1.0 : -1.0;  // +: counter-clockwise
  const double rot_dist = std::min(std::abs(eth) / kRotationPerPx, opt_.max_push);
  const Push bottom{{45 * side, -60}, {0, 1}, rot_dist};
  const Push shoulder{{-45 * side, 0}, {0, -1}, rot_dist};
  const double sx = el[0] > 0 ? 1.0 : -1.0;
  // The side contact sits 0.5 px above the CoG height, so the disc clears the bar's top face.
  const Push along_x{{-30 * sx, 0.5}, {sx, 0}, std::abs(el[0])};
  const Push up{{0, -60}, {0, 1}, std::max(el[1], 0.0)};
  const Push down{{0, 90}, {0, -1}, std::max(-el[1], 0.0)};

  const bool rotate = std::abs(eth) > opt_.angle_tol;
  // In a push's corridor: behind its contact point within the standoff, on its line. A rotation
  // push in contact may slide along the bar (the contact point moves as the block turns).
  auto is_rotation = [&](const Push* p) { return p == &bottom || p == &shoulder; };
  auto in_corridor = [&](const Push& p) {
    const LineCoords lc = line_coords(p, pl);
    const double tol = is_rotation(&p) && lc.s > -3.0 ? 15.0 : opt_.corridor;
    return lc.s > -(opt_.standoff + 4.0) && lc.s < 3.0 && std::abs(lc.h) < tol;
  };

  const Push* chosen = nullptr;
  // Continue a push the agent is already making, while it has work left.
  // A rotation push also translates the block along its local y (bottom: +y, shoulder: -y): it
  // is continued only while that keeps the y error within drift_tol.
  if (std::abs(eth) > 0.5 * opt_.angle_tol) {
    if (in_corridor(bottom) && el[1] > -opt_.drift_tol) chosen = &bottom;
    else if (in_corridor(shoulder) && el[1] < opt_.drift_tol) chosen = &shoulder;
  }
  // A translation in progress is continued through the small turns it causes.
  if (!chosen && std::abs(eth) < opt_.turn_slack * opt_.angle_tol) {
    if (std::abs(el[0]) > opt_.pos_tol && in_corridor(along_x)) chosen = &along_x;
    else if (el[1] > opt_.pos_tol && in_corridor(up)) chosen = &up;
    else if (-el[1] > opt_.pos_tol && in_corridor(down)) chosen = &down;
  }
  if (!chosen) {
    // Priority order: the rotations while the angle is off, then the translations, the larger
    // axis error first. A push with no work left or
    // whose standoff point is out of reach (the block at a wall) is skipped.
    const Push* rot_first = &shoulder;
    if (std::abs(el[1]) > opt_.pos_tol) {
      if (el[1] > 0) rot_first = &bottom;
    } else {
      const double db = std::hypot(pl[0] - bottom.a0[0], pl[1] - bottom.a0[1]);
      const double ds = std::hypot(pl[0] - shoulder.a0[0], pl[1] - shoulder.a0[1]);
      if (db < ds) rot_first = &bottom;
    }
    const Push* rot_second = rot_first == &bottom ? &shoulder : &bottom;
    const Push* y_push = el[1] > 0 ? &up : &down;
    const bool x_first = std::abs(el[0]) > std::abs(el[1]);
    const Push* t_first = x_first ? &along_x : y_push;
    const Push* t_second = x_first ? y_push : &along_x;
    std::array<const Push*, 4> order;
    if (rotate)
      order = {rot_first, rot_second, t_first, t_second};
    else
      order = {t_first, t_second, rot_first, rot_second};
    for (const Push* p : order) {
      if (is_rotation(p) ? !rotate : p->dist <= opt_.pos_tol) continue;
      double q[2];
      standoff_point(*p, q);
      if (reachable(q)) {
        chosen = p;
        break;
      }
    }
    if (!chosen) chosen = order[0];
  }
  const Push& push = *chosen;

  // ---- the action, local ----
  double target[2];
  const LineCoords lc = line_coords(push, pl);
  const double vh = vl[0] * push.dir[1] - vl[1] * push.dir[0];  // velocity across the line
  double q[2];
  standoff_point(push, q);
  const double clear = kAgentRadius + 4.0;
  double qw[2], pw[2] = {agent[0], agent[1]};
  to_world(q, qw);
  const double agent_clearance = distance_to_t(pose, agent[0], agent[1]);  // 0 inside the T
  if (in_corridor(push) && std::abs(vh) < 30.0) {
    // Push: the contact point advanced by the remaining length, on the push line.
    target[0] = push.a0[0] + push.dir[0] * push.dist;
    target[1] = push.a0[1] + push.dir[1] * push.dist;
  } else if (lc.s < 0 && std::abs(lc.h) < 4.0) {
    // On the push line behind the contact (possibly sliding along a face): to the standoff.
    target[0] = q[0];
    target[1] = q[1];
  } else if (agent_clearance < kAgentRadius + 3.0) {
    // Touching the block outside the corridor: back off radially.
    const double r = std::max(std::hypot(pl[0], pl[1]), 1e-9);
    target[0] = pl[0] + pl[0] / r * 15.0;
    target[1] = pl[1] + pl[1] / r * 15.0;
  } else if ((lc.s < -opt_.standoff && std::abs(lc.h) < 10.0) ||
             segment_distance_to_t(pose, pw[0], pw[1], qw[0], qw[1]) >= clear) {
    target[0] = q[0];
    target[1] = q[1];
  } else {
    // To the push line's entry point on the travel circle if the way there is clear, else
    // around the block towards it.
    const double b = push.a0[0] * push.dir[0] + push.a0[1] * push.dir[1];
    const double cc = push.a0[0] * push.a0[0] + push.a0[1] * push.a0[1] -
                      opt_.circle_radius * opt_.circle_radius;
    double t = std::max(opt_.standoff, b + std::sqrt(std::max(0.0, b * b - cc)));
    // The entry point stays inside the agent's reach: nearer the contact if need be.
    double w[2], ww[2];
    for (;;) {
      w[0] = push.a0[0] - push.dir[0] * t;
      w[1] = push.a0[1] - push.dir[1] * t;
      to_world(w, ww);
      if (t <= opt_.standoff || in_reach(ww)) break;
      t = std::max(opt_.standoff, t - 4.0);
    }
    if (segment_distance_to_t(pose, pw[0], pw[1], ww[0], ww[1]) >= clear) {
      target[0] = w[0];
      target[1] = w[1];
    } else {
      // Around the block, following its outline at a clearance, the shorter way round unless
      // that way is walled off (the block near a wall) and the other is not.
      double phi = std::atan2(pl[1], pl[0]);
      double dphi = wrap_angle(std::atan2(w[1], w[0]) - phi);
      // A way round is walled off where the agent cannot pass between the block and a wall:
      // at some angle on the way, the nearest point clear of the block lies outside its reach.
      auto arc_leaves_field = [&](double delta) {
        const int n = 1 + static_cast<int>(std::abs(delta) / 0.15);
        for (int k = 1; k <= n; ++k) {
          const double a = phi + delta * k / n;
          bool passable = false;
          for (double r = 60.0; r <= 120.0; r += 6.0) {
            const double l[2] = {r * std::cos(a), r * std::sin(a)};
            double wpt[2];
            to_world(l, wpt);
            if (distance_to_t(pose, wpt[0], wpt[1]) < kAgentRadius + 3.0) continue;
            passable = in_reach(wpt);
            break;
          }
          if (!passable) return true;
        }
        return false;
      };
      const double other = dphi > 0 ? dphi - 2 * kPi : dphi + 2 * kPi;
      if (arc_leaves_field(dphi) && !arc_leaves_field(other)) dphi = other;
      const double sign = dphi > 0 ? 1.0 : -1.0;
      // Outward normal of the outline at the agent: the gradient of the distance (world).
      constexpr double e = 0.5;
      double n[2] = {distance_to_t(pose, agent[0] + e, agent[1]) -
                         distance_to_t(pose, agent[0] - e, agent[1]),
                     distance_to_t(pose, agent[0], agent[1] + e) -
                         distance_to_t(pose, agent[0], agent[1] - e)};
      const double nn = std::hypot(n[0], n[1]);
      if (nn > 1e-9) {
        n[0] /= nn;
        n[1] /= nn;
      } else {  // on a ridge of the distance: radially
        const double r = std::max(std::hypot(pw[0] - cog[0], pw[1] - cog[1]), 1e-9);
        n[0] = (pw[0] - cog[0]) / r;
        n[1] = (pw[1] - cog[1]) / r;
      }
      const double tang[2] = {-n[1] * sign, n[0] * sign};
      const double radial = opt_.orbit_clearance - agent_clearance;
      double tw0[2] = {agent[0] + opt_.orbit_step * tang[0] + radial * n[0],
                       agent[1] + opt_.orbit_step * tang[1] + radial * n[1]};
      to_local_vec(tw0[0] - cog[0], tw0[1] - cog[1], target);
    }
  }
  double tw[2];
  to_world(target, tw);
  action[0] = std::clamp(tw[0], -kActionLimit, kActionLimit);
  action[1] = std::clamp(tw[1], -kActionLimit, kActionLimit);
}

}  // namespace symflow::sims
