// The Push-T scripted expert: a phase machine over pushes planned in the block's frame.
//
// Each plan picks one push, in the frame of the block's centre of gravity (CoG, T-local (0, 45);
// below "local" means CoG-centred, rotated with the block):
//   - rotation (while |θ error| > angle_tol): push the bar at x = ±45, from below (+y, also moves
//     the block +y) or from above on the shoulder (-y, also moves it -y); of the two faces that
//     turn the right way, the one whose side effect reduces the position error (or, when that
//     error is small, the nearer one). About 0.009 rad per px pushed.
//   - translation: push through the CoG along the local axis with the larger error (stem sides
//     at the CoG height for x, bar bottom or stem top for y): pure translation, no friction.
// and a route to it: back off from the last contact, go out to a circle of ~112 px around the CoG
// if the straight way is blocked, travel along it, come in along the push line, push, and HOLD
// the target until the agent has settled (the PD agent lags its target by ~0.2 v).
// Everything is decided in the block's frame, so a mirrored state gives a mirrored plan; the
// seeded variation's lateral parts change sign in g_r, so the mirrored episode of a seed gets the
// mirrored noise too.
#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>

#include "sims/pusht.h"

namespace symflow::sims {

using namespace pusht;

namespace {

struct Push {
  double a0[2];   // agent centre at first contact, local px
  double dir[2];  // push direction, local
  double dist;    // agent travel past first contact, px
};


}  // namespace

double PushTExpert::uniform() { return uniform01(rng_); }

void PushTExpert::reset(const Env& env, uint64_t seed) {
  const auto* pt = dynamic_cast<const PushTEnv*>(&env);
  if (!pt) throw std::invalid_argument("PushTExpert::reset: the environment is not a PushTEnv");
  rng_.seed(seed * 0xD1B54A32D192ED03ull + 0x8CB92BA72F3D8DD7ull);
  lateral_sign_ = pt->config() == MirrorSide::kGr ? -1.0 : 1.0;
  route_.clear();
  next_ = 0;
  at_waypoint_ = 0;
  plans_ = 0;
}

// The chosen push in the world with this plan's variation: what build_route() needs.
// (plan() keeps choosing the push and computing its geometry in one function: the compiler fuses
// multiply-adds differently when the push's fields cross a function boundary, which changes the
// last bits of the waypoints, and of every collected demonstration with them.)
struct PushTExpert::Approach {
  double q[2];      // standoff point before the contact
  double end[2];    // end of the push
  double w[2];      // entry point on the travel circle (with lateral jitter)
  int hold;         // steps held at the push end
  double radius;    // travel circle radius, px
  double arc_step;  // rad per control step along the circle
};

void PushTExpert::plan(const PushTEnv& env) {
  ++plans_;
  const Pose pose = env.block_pose();
  const auto cog = env.block_cog();
  const auto agent = env.agent_position();
  const double c = std::cos(pose.theta), s = std::sin(pose.theta);
  auto to_world = [&](double lx, double ly, double out[2]) {
    out[0] = cog[0] + c * lx - s * ly;
    out[1] = cog[1] + s * lx + c * ly;
  };
  const double gc = std::cos(kGoalTheta), gs = std::sin(kGoalTheta);
  const double ep_w[2] = {-gs * kCogY - cog[0], gc * kCogY - cog[1]};  // goal CoG - CoG
  const double el[2] = {c * ep_w[0] + s * ep_w[1], -s * ep_w[0] + c * ep_w[1]};
  const double eth = wrap_angle(kGoalTheta - pose.theta);
  const double n = opt_.noise;

  // Candidate pushes; the agent position in the local frame for the nearest-face tie break.
  const double pl[2] = {c * (agent[0] - cog[0]) + s * (agent[1] - cog[1]),
                        -s * (agent[0] - cog[0]) + c * (agent[1] - cog[1])};
  Push push{};
  if (std::abs(eth) > opt_.angle_tol) {
    const double side = eth > 0 ? 1.0 : -1.0;  // +: counter-clockwise
    // Bottom at x = +45 side, or shoulder at x = -45 side (both turn by `side`).
    Push bottom{{45 * side, -60}, {0, 1}, 0};
    Push shoulder{{-45 * side, 0}, {0, -1}, 0};
    bool use_bottom;
    if (std::abs(el[1]) > 8.0) {
      use_bottom = el[1] > 0;
    } else {
      const double db = std::hypot(pl[0] - bottom.a0[0], pl[1] - bottom.a0[1]);
      const double ds = std::hypot(pl[0] - shoulder.a0[0], pl[1] - shoulder.a0[1]);
      use_bottom = db < ds;
    }
    push = use_bottom ? bottom : shoulder;
    const double frac = 1.0 - 0.15 * n * uniform();
    push.dist = std::min(std::abs(eth) / kRotationPerPx * frac, 60.0);
  } else {
    uniform();  // keep the stream aligned between plan kinds
    // Through the CoG along the axis with the larger error. The side contact sits 0.5 px above
    // the CoG height, so the disc clears the bar's top face.
    if (std::abs(el[0]) > std::abs(el[1])) {
      const double sx = el[0] > 0 ? 1.0 : -1.0;
      push = Push{{-30 * sx, 0.5}, {sx, 0}, std::abs(el[0])};
    } else if (el[1] > 0) {
      push = Push{{0, -60}, {0, 1}, el[1]};
    } else {
      push = Push{{0, 90}, {0, -1}, -el[1]};
    }
  }

  // World geometry of the push.
  double a0[2], dir[2], q[2], end[2];
  to_world(push.a0[0], push.a0[1], a0);
  dir[0] = c * push.dir[0] - s * push.dir[1];
  dir[1] = s * push.dir[0] + c * push.dir[1];
  const double standoff = 12.0 + 8.0 * n * uniform();
  const int hold = 2 + static_cast<int>(3.0 * n * uniform());  // 2..4 steps at the push end
  const double radius = opt_.circle_radius + 8.0 * n * (uniform() - 0.5);
  const double arc_step = opt_.arc_step * (1.0 + 0.2 * n * (uniform() - 0.5));
  const double lateral = 4.0 * n * (uniform() - 0.5) * lateral_sign_;  // entry-point jitter, px
  for (int i = 0; i < 2; ++i) {
    q[i] = a0[i] - dir[i] * standoff;
    end[i] = a0[i] + dir[i] * push.dist;
  }
  // Entry point on the circle along the push line: |a0 - t dir - cog| = radius, t > standoff.
  const double w0[2] = {a0[0] - cog[0], a0[1] - cog[1]};
  const double b = w0[0] * dir[0] + w0[1] * dir[1];
  const double cc = w0[0] * w0[0] + w0[1] * w0[1] - radius * radius;
  const double t = std::max(standoff, b + std::sqrt(std::max(0.0, b * b - cc)));
  // Lateral jitter of the entry point, perpendicular to the push (local +x rotated).
  const double perp[2] = {c, s};
  double w[2] = {a0[0] - dir[0] * t + perp[0] * lateral, a0[1] - dir[1] * t + perp[1] * lateral};

  build_route(pose, cog, agent,
              Approach{{q[0], q[1]}, {end[0], end[1]}, {w[0], w[1]}, hold, radius, arc_step});
}

// The waypoints to the push: back off from a contact, around the travel circle if the straight
// way is blocked, in along the push line, push, hold.
void PushTExpert::build_route(const Pose& pose, const std::array<double, 2>& cog,
                              const std::array<double, 2>& agent, const Approach& a) {
  auto clampf = [](double x) { return std::clamp(x, -kActionLimit, kActionLimit); };
  route_.clear();
  next_ = 0;
  at_waypoint_ = 0;
  auto add = [&](double u, double v, double tol, bool settle, int hold_steps) {
    route_.push_back({clampf(u), clampf(v), tol, settle, hold_steps});
  };

  const double clear = kAgentRadius + 4.0;
  double p[2] = {agent[0], agent[1]};
  // Back off from a contact first (the agent may be touching the block after the last push).
  if (distance_to_t(pose, p[0], p[1]) < kAgentRadius + 3.0) {
    const double dx = p[0] - cog[0], dy = p[1] - cog[1], r = std::hypot(dx, dy);
    p[0] += dx / r * 15.0;
    p[1] += dy / r * 15.0;
    add(p[0], p[1], 8.0, false, 1);
  }
  if (segment_distance_to_t(pose, p[0], p[1], a.w[0], a.w[1]) < clear) {
    // Blocked: out to the circle, along it, to the entry point.
    const double dx = p[0] - cog[0], dy = p[1] - cog[1];
    double phi = std::atan2(dy, dx);
    const double phi1 = std::atan2(a.w[1] - cog[1], a.w[0] - cog[0]);
    const double dphi = wrap_angle(phi1 - phi);
    // PD tracking of a target moving at angular speed Ω shrinks the circle by ω²/(ω²+Ω²),
    // ω = sqrt(kp) = 10 rad/s: command a larger radius.
    const double om = a.arc_step / (kSubsteps * kDt);
    const double rcmd = a.radius * (kKp + om * om) / kKp;
    if (std::hypot(dx, dy) < a.radius - 2.0)
      add(cog[0] + a.radius * std::cos(phi), cog[1] + a.radius * std::sin(phi), 12.0, false, 1);
    const int steps = static_cast<int>(std::ceil(std::abs(dphi) / a.arc_step));
    for (int k = 1; k <= steps; ++k) {
      phi += dphi / steps;
      add(cog[0] + rcmd * std::cos(phi), cog[1] + rcmd * std::sin(phi), 1e9, false, 1);
    }
  }
  add(a.w[0], a.w[1], 10.0, false, 1);
  add(a.q[0], a.q[1], 1.5, true, 1);
  add(a.end[0], a.end[1], 0.3, true, a.hold);
}

void PushTExpert::act(const Env& env_base, double* action) {
  const auto* env = dynamic_cast<const PushTEnv*>(&env_base);
  if (!env) throw std::invalid_argument("PushTExpert::act: the environment is not a PushTEnv");
  if (next_ >= route_.size()) plan(*env);
  const auto p = env->agent_position();
  const auto v = env->agent_velocity();
  for (int guard = 0; guard < 4; ++guard) {
    const Waypoint& w = route_[next_];
    const bool near = std::hypot(p[0] - w.u, p[1] - w.v) < w.tol;
    const bool slow = !w.settle || std::hypot(v[0], v[1]) < 8.0;
    // A waypoint is left once reached and held, or after 15 steps (an unreachable target).
    if ((near && slow && at_waypoint_ >= w.hold) || at_waypoint_ >= 15) {
      ++next_;
      at_waypoint_ = 0;
      if (next_ >= route_.size()) plan(*env);
      continue;
    }
    break;
  }
  const Waypoint& w = route_[next_];
  ++at_waypoint_;
  action[0] = w.u;
  action[1] = w.v;
}

}  // namespace symflow::sims
