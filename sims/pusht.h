// Push-T on Box2D 2.4: a rebuild of the planar pushing task of Diffusion Policy (Chi et al. 2023),
// made exactly mirror-symmetric about the goal's axis x + y = 512 (docs/pusht.md).
//
// Units: the task speaks pixels (field 512 x 512); everything public here is in GOAL-CENTRED
// pixel coordinates (u, v) = (x - 256, y - 256). Box2D runs in metres, 100 px = 1 m, with the
// world origin on the goal, so the reflection (u, v) -> (-v, -u) is exact on Box2D's floats.
//
// Observation (variant "default"): agent (u, v), block origin (u, v), cos θ, sin θ (6 numbers).
// Variant "keypoints" appends the 8 corners of the block T, (u, v) each (6 + 16 = 22 numbers).
// Action: the agent's target position (u, v), clamped to [-kActionLimit, kActionLimit]^2.
//
// Snapshot layout (8 numbers, all exact copies of Box2D's floats):
//   [agent_u, agent_v, agent_vu, agent_vv, cog_u, cog_v, theta, steps]
// positions in px, velocities in px/s, cog = the block's centre of gravity (local (0, 45)),
// theta in rad (not wrapped), steps = control steps taken.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "common/rng.h"
#include "sims/env.h"

class b2World;
class b2Body;

namespace symflow::sims {

namespace pusht {
constexpr double kPi = 3.14159265358979323846;
constexpr double kPxPerMetre = 100.0;  // Box2D caps motion at 2 units a step: work in metres
constexpr double kGoalCentre = 256.0;  // field pixel of the goal origin (x and y)
constexpr double kWallInner = 249.0;   // inner wall faces at u, v = ±249 (x, y = 7 and 505)
constexpr double kWallThickness = 20.0;
constexpr double kAgentRadius = 15.0;
constexpr double kActionLimit = 234.0;  // = kWallInner - kAgentRadius: the disc stays inside
constexpr double kGoalTheta = kPi / 4;  // goal pose: (u, v, θ) = (0, 0, π/4)
constexpr double kCogY = 45.0;          // centre of gravity in the T's local frame: (0, 45)
constexpr double kTArea = 6300.0;       // bar 120 x 30 + stem 30 x 90
constexpr double kSuccessCoverage = 0.95;
constexpr int kMaxSteps = 300;
constexpr int kSubsteps = 10;  // physics 100 Hz, control 10 Hz
constexpr double kDt = 0.01;
constexpr double kKp = 100.0, kKd = 20.0;  // agent law: v += (kKp (a - p) - kKd v) dt
constexpr double kAgentReset = 200.0;      // agent reset u, v ~ U[-200, 200)
constexpr double kBlockReset = 150.0;      // block origin reset u, v ~ U[-150, 150)
constexpr int kSnapshotSize = 8;

// A pose of a T: its origin (the middle of the bar's outer edge) in goal-centred px and angle.
struct Pose {
  double u = 0, v = 0, theta = 0;
};
inline Pose goal_pose() { return {0.0, 0.0, kGoalTheta}; }

// The 8 corners of the T polygon in its local frame, counter-clockwise; corner i and
// kMirrorCorner[i] are mirror partners under local x -> -x.
extern const std::array<std::array<double, 2>, 8> kLocalCorners;
extern const std::array<int, 8> kMirrorCorner;

// The corners of a T at pose p in goal-centred px, (8 x 2).
std::array<std::array<double, 2>, 8> corners(const Pose& p);
// area(T(a) ∩ T(b)) / area(T), by Boost.Geometry polygon intersection.
double overlap(const Pose& a, const Pose& b);
// Coverage of the goal by the block: overlap(block, goal_pose()).
inline double coverage(const Pose& block) { return overlap(block, goal_pose()); }
// Distance from a point (u, v) to the T at pose p (0 inside).
double distance_to_t(const Pose& p, double u, double v);
// Distance from the segment (u0, v0)-(u1, v1) to the T at pose p (0 if it crosses the T).
double segment_distance_to_t(const Pose& p, double u0, double v0, double u1, double v1);
// An angle wrapped to (-π, π].
inline double wrap_angle(double a) {
  a = std::fmod(a + kPi, 2 * kPi);
  if (a <= 0) a += 2 * kPi;
  return a - kPi;
}
// Rotation of the block per px pushed on the bar at x = ±45 from its CoG (the experts' estimate:
// 0.597 * 45 / 3000 rad).
constexpr double kRotationPerPx = 0.009;
// Mirror of a pose under g_r: (u, v, θ) -> (-v, -u, π/2 - θ).
inline Pose mirror(const Pose& p) { return {-p.v, -p.u, kPi / 2 - p.theta}; }
}  // namespace pusht

class PushTEnv final : public Env {
 public:
  explicit PushTEnv(bool keypoints);
  ~PushTEnv() override;
  PushTEnv(const PushTEnv&) = delete;
  PushTEnv& operator=(const PushTEnv&) = delete;

  std::string task() const override { return "pusht"; }
  std::string variant() const override { return keypoints_ ? "keypoints" : "default"; }
  const std::vector<std::string>& obs_names() const override { return obs_names_; }
  const std::vector<std::string>& act_names() const override { return act_names_; }
  eq::SignedPerm obs_reflection() const override;
  eq::SignedPerm act_reflection() const override;

  // Draws the e state from the seed (block origin strictly in u + v < 0, agent not touching the
  // T, the T inside the walls); g_r is the exact mirror of e's state for the same seed.
  void reset(uint64_t seed, MirrorSide config) override;
  void observe(double* obs) const override;
  // Throws std::invalid_argument on a NaN or infinite action component.
  StepResult step(const double* action) override;
  bool success() const override { return coverage() > pusht::kSuccessCoverage; }
  int steps() const override { return steps_; }
  int max_steps() const override { return pusht::kMaxSteps; }
  double control_dt() const override { return pusht::kSubsteps * pusht::kDt; }

  std::vector<double> snapshot() const override;
  void restore(const std::vector<double>& state) override;
  std::vector<double> mirror_state(const std::vector<double>& state) const override;

  std::unique_ptr<Env> clone() const override;
  // Field, walls, goal T (translucent, outlined), block T, agent trail and disc; y grows downward.
  Image render(int width, int height) const override;

  // Privileged access for the expert, tests and drawing.
  MirrorSide config() const { return config_; }
  pusht::Pose block_pose() const;                // T origin and angle
  std::array<double, 2> block_cog() const;       // centre of gravity, px
  std::array<double, 2> agent_position() const;  // px
  std::array<double, 2> agent_velocity() const;  // px/s
  double coverage() const { return pusht::coverage(block_pose()); }
  // Agent positions since reset (reset point first); restore() starts a new trail.
  const std::vector<std::array<double, 2>>& trail() const { return trail_; }
  // Whether render() draws the trail (default true).
  void set_draw_trail(bool on) { draw_trail_ = on; }

 private:
  void build_world(const std::vector<double>& state);

  bool keypoints_;
  std::vector<std::string> obs_names_, act_names_;
  MirrorSide config_ = MirrorSide::kE;
  int steps_ = 0;
  std::unique_ptr<b2World> world_;
  b2Body* agent_ = nullptr;
  b2Body* block_ = nullptr;
  std::vector<std::array<double, 2>> trail_;
  bool draw_trail_ = true;
};

// The planner expert (sims/pusht_expert.cc; make_expert(env, "planner")): a phase machine over
// pushes in the block's frame, with a plan, counters and seeded draws the policy never sees.
class PushTExpert final : public Expert {
 public:
  struct Options {
    double angle_tol = 0.02;       // rad: rotate until |θ error| is below this
    double pos_tol = 0.6;          // px: translate until the centre-of-gravity error is below this
    double circle_radius = 112.0;  // px: travel circle around the centre of gravity
    double arc_step = 0.35;        // rad per control step along the circle
    double noise = 1.0;            // scale of the seeded variation (0: deterministic per state)
  };
  PushTExpert() : PushTExpert(Options()) {}
  explicit PushTExpert(Options opt) : opt_(opt) {}
  void reset(const Env& env, uint64_t seed) override;
  void act(const Env& env, double* action) override;

 private:
  struct Waypoint {
    double u, v;  // target, px
    double tol;   // advance when the agent is within tol px (and slow, if settle)
    bool settle;  // also require a low speed
    int hold;     // minimum steps at this waypoint
  };
  // plan() picks the next push (one seeded draw) and its world geometry with this plan's
  // variation (five draws); build_route() turns that into waypoints (pusht_expert.cc).
  struct Approach;
  void plan(const PushTEnv& env);
  void build_route(const pusht::Pose& pose, const std::array<double, 2>& cog,
                   const std::array<double, 2>& agent, const Approach& a);
  double uniform();  // in [0, 1), from the expert's own seeded stream

  Options opt_;
  Rng rng_;
  double lateral_sign_ = 1.0;  // -1 in g_r: the seeded noise is mirrored with the state
  std::vector<Waypoint> route_;
  size_t next_ = 0;
  int at_waypoint_ = 0;
  int plans_ = 0;
};

// The feedback expert (sims/pusht_feedback_expert.cc): every action is a function of the
// current state (agent position and velocity, block pose) alone, with no plan, counter or seeded
// draw, so what it does is predictable from what a policy observes. Its variety comes from the
// initial states and, in collection, from noise injected into the executed actions
// (fm::CollectOptions::action_noise). The default Push-T expert.
class PushTFeedbackExpert final : public Expert {
 public:
  struct Options {
    double angle_tol = 0.02;       // rad: rotation pushes while |θ error| is above this
    double pos_tol = 0.6;          // px: translation pushes while an axis error is above this
    double turn_slack = 3.0;       // a translation in progress goes on while |θ error| is under
                                   // turn_slack * angle_tol
    double drift_tol = 15.0;       // px: local y error a rotation push may leave
    double standoff = 12.0;        // px: start of a push, behind the contact point
    double corridor = 2.5;         // px: lateral tolerance of the agent on a push line
    double max_push = 30.0;        // px: cap of a rotation push's remaining length
    double circle_radius = 112.0;  // px: entry points of the push lines, from the CoG
    double orbit_clearance = 27.0;  // px: agent centre to the block's outline when going round
    double orbit_step = 30.0;       // px: target lead along the outline
  };
  PushTFeedbackExpert() : PushTFeedbackExpert(Options()) {}
  explicit PushTFeedbackExpert(Options opt) : opt_(opt) {}
  void reset(const Env& env, uint64_t seed) override;  // checks the env; no state to reset
  void act(const Env& env, double* action) override;

 private:
  Options opt_;
};

}  // namespace symflow::sims
