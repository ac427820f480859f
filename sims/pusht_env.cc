// Push-T environment on Box2D 2.4.1 (see sims/pusht.h for units and layouts, docs/pusht.md for
// every difference from the pymunk original).
#include <box2d/box2d.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "sims/pusht.h"
#include "sims/registry.h"

namespace symflow::sims {

using namespace pusht;

namespace {

float to_m(double px) { return static_cast<float>(px / kPxPerMetre); }
double to_px(float m) { return static_cast<double>(m) * kPxPerMetre; }  // exact in double

}  // namespace

PushTEnv::PushTEnv(bool keypoints) : keypoints_(keypoints) {
  obs_names_ = {"agent_u", "agent_v", "block_u", "block_v", "block_cos", "block_sin"};
  if (keypoints_)
    for (int i = 0; i < 8; ++i) {
      obs_names_.push_back("kp" + std::to_string(i) + "_u");
      obs_names_.push_back("kp" + std::to_string(i) + "_v");
    }
  act_names_ = {"target_u", "target_v"};
  // A valid world before the first reset: goal pose, agent in a corner.
  std::vector<double> s = {-200, -200, 0, 0, 0, 0, kGoalTheta, 0};
  const double c = std::cos(kGoalTheta), sn = std::sin(kGoalTheta);
  s[4] = -sn * kCogY;
  s[5] = c * kCogY;
  restore(s);
}

PushTEnv::~PushTEnv() = default;

eq::SignedPerm PushTEnv::obs_reflection() const {
  // (u, v) -> (-v, -u) for points, (cos θ, sin θ) -> (sin θ, cos θ); keypoint j of the mirrored
  // state is the mirror of keypoint kMirrorCorner[j].
  eq::SignedPerm p;
  p.perm = {1, 0, 3, 2, 5, 4};
  p.sign = {-1, -1, -1, -1, 1, 1};
  if (keypoints_)
    for (int j = 0; j < 8; ++j) {
      const int src = 6 + 2 * kMirrorCorner[j];
      p.perm.push_back(src + 1);
      p.perm.push_back(src);
      p.sign.push_back(-1);
      p.sign.push_back(-1);
    }
  p.validate("pusht obs_reflection");
  return p;
}

eq::SignedPerm PushTEnv::act_reflection() const {
  eq::SignedPerm p;
  p.perm = {1, 0};
  p.sign = {-1, -1};
  return p;
}

void PushTEnv::build_world(const std::vector<double>& s) {
  world_ = std::make_unique<b2World>(b2Vec2(0.0f, 0.0f));
  world_->SetAllowSleeping(false);
  // No warm starting: the solver then keeps no contact impulses between steps, so the world is
  // a pure function of the snapshot and restore() reproduces a live world bit for bit.
  world_->SetWarmStarting(false);

  // Walls: four static boxes, inner faces at ±kWallInner, overlapping at the corners, so that the
  // set of walls is symmetric under u -> -u, v -> -v and (u, v) -> (-v, -u).
  b2BodyDef wdef;
  b2Body* walls = world_->CreateBody(&wdef);
  const double half_len = kWallInner + kWallThickness, mid = kWallInner + kWallThickness / 2;
  const double boxes[4][4] = {{-mid, 0, kWallThickness / 2, half_len},
                              {mid, 0, kWallThickness / 2, half_len},
                              {0, -mid, half_len, kWallThickness / 2},
                              {0, mid, half_len, kWallThickness / 2}};
  for (const auto& b : boxes) {
    b2PolygonShape shape;
    shape.SetAsBox(to_m(b[2]), to_m(b[3]), b2Vec2(to_m(b[0]), to_m(b[1])), 0.0f);
    b2FixtureDef f;
    f.shape = &shape;
    f.friction = 0.0f;
    f.restitution = 0.0f;
    walls->CreateFixture(&f);
  }

  // Block: its Box2D body origin is the centre of gravity (T-local (0, 45)), so the body position
  // equals Box2D's swept centre exactly and a snapshot of it restores without rounding.
  b2BodyDef bdef;
  bdef.type = b2_dynamicBody;
  bdef.position.Set(to_m(s[4]), to_m(s[5]));
  bdef.angle = static_cast<float>(s[6]);
  block_ = world_->CreateBody(&bdef);
  const double parts[2][4] = {{0, 15 - kCogY, 60, 15},   // bar: centre (0, 15), half 60 x 15
                              {0, 75 - kCogY, 15, 45}};  // stem: centre (0, 75), half 15 x 45
  for (const auto& b : parts) {
    b2PolygonShape shape;
    shape.SetAsBox(to_m(b[2]), to_m(b[3]), b2Vec2(to_m(b[0]), to_m(b[1])), 0.0f);
    b2FixtureDef f;
    f.shape = &shape;
    f.density = 1.0f;
    f.friction = 0.0f;
    f.restitution = 0.0f;
    block_->CreateFixture(&f);
  }
  // Mass 1 kg; the original's moment 3000 px^2 kg about the centre of gravity = 0.3 kg m^2
  // (0.5025 kg m^2 about the T origin).
  b2MassData md;
  md.mass = 1.0f;
  md.center.Set(0.0f, 0.0f);
  md.I = 0.3f;
  block_->SetMassData(&md);

  // Agent: a kinematic disc (it pushes the block but nothing pushes it, as in the original).
  b2BodyDef adef;
  adef.type = b2_kinematicBody;
  adef.position.Set(to_m(s[0]), to_m(s[1]));
  adef.linearVelocity.Set(to_m(s[2]), to_m(s[3]));
  adef.bullet = false;
  agent_ = world_->CreateBody(&adef);
  b2CircleShape disc;
  disc.m_radius = to_m(kAgentRadius);
  b2FixtureDef af;
  af.shape = &disc;
  af.friction = 0.0f;
  af.restitution = 0.0f;
  agent_->CreateFixture(&af);
}

void PushTEnv::reset(uint64_t seed, MirrorSide config) {
  Rng rng(seed * 0x2545F4914F6CDD1Dull + 0x632BE59BD9B4E019ull);  // common/rng.h: portable draws
  double au = 0, av = 0;
  Pose block;
  bool ok = false;
  for (int attempt = 0; attempt < 10000 && !ok; ++attempt) {
    au = uniform(rng, -kAgentReset, kAgentReset);
    av = uniform(rng, -kAgentReset, kAgentReset);
    block.u = uniform(rng, -kBlockReset, kBlockReset);
    block.v = uniform(rng, -kBlockReset, kBlockReset);
    block.theta = uniform(rng, -kPi, kPi);
    if (block.u + block.v == 0.0) continue;  // on the axis: neither side
    if (block.u + block.v > 0.0) {           // e lives in u + v < 0: mirror the whole draw
      block = mirror(block);
      const double t = au;
      au = -av;
      av = -t;
    }
    // Reject an agent touching the T (an embedded kinematic disc jitters) and a T through a wall.
    if (distance_to_t(block, au, av) < kAgentRadius + 1.0) continue;
    ok = true;
    for (const auto& q : corners(block))
      if (std::abs(q[0]) > kWallInner - 1.0 || std::abs(q[1]) > kWallInner - 1.0) ok = false;
  }
  if (!ok) throw std::runtime_error("pusht reset: no valid initial state after 10000 draws");
  const double c = std::cos(block.theta), s = std::sin(block.theta);
  // Round the e state to Box2D's floats first, then mirror that state: g_r starts in the exact
  // mirror of e's positions (the angle π/2 - θ is rounded once more).
  std::vector<double> st = {to_px(to_m(au)),
                            to_px(to_m(av)),
                            0.0,
                            0.0,
                            to_px(to_m(block.u - s * kCogY)),
                            to_px(to_m(block.v + c * kCogY)),
                            static_cast<double>(static_cast<float>(block.theta)),
                            0.0};
  if (config == MirrorSide::kGr) st = mirror_state(st);
  restore(st);
  config_ = config;
}

pusht::Pose PushTEnv::block_pose() const {
  const b2Vec2 p = block_->GetPosition();
  const double th = block_->GetAngle();
  const double c = std::cos(th), s = std::sin(th);
  return {to_px(p.x) + s * kCogY, to_px(p.y) - c * kCogY, th};
}

std::array<double, 2> PushTEnv::block_cog() const {
  const b2Vec2 p = block_->GetPosition();
  return {to_px(p.x), to_px(p.y)};
}

std::array<double, 2> PushTEnv::agent_position() const {
  const b2Vec2 p = agent_->GetPosition();
  return {to_px(p.x), to_px(p.y)};
}

std::array<double, 2> PushTEnv::agent_velocity() const {
  const b2Vec2 v = agent_->GetLinearVelocity();
  return {to_px(v.x), to_px(v.y)};
}

void PushTEnv::observe(double* obs) const {
  const auto a = agent_position();
  const Pose b = block_pose();
  obs[0] = a[0];
  obs[1] = a[1];
  obs[2] = b.u;
  obs[3] = b.v;
  obs[4] = std::cos(b.theta);
  obs[5] = std::sin(b.theta);
  if (keypoints_) {
    const auto k = corners(b);
    for (int j = 0; j < 8; ++j) {
      obs[6 + 2 * j] = k[j][0];
      obs[7 + 2 * j] = k[j][1];
    }
  }
}

StepResult PushTEnv::step(const double* action) {
  double target[2];
  for (int i = 0; i < 2; ++i) {
    if (!std::isfinite(action[i]))
      throw std::invalid_argument("pusht step: action[" + std::to_string(i) + "] (" +
                                  act_names_[i] + ") is " + std::to_string(action[i]) +
                                  "; expected a finite target in goal-centred px");
    // Documented clamp: the disc's centre stays at least its radius inside the walls.
    target[i] = std::clamp(action[i], -kActionLimit, kActionLimit) / kPxPerMetre;
  }
  for (int k = 0; k < kSubsteps; ++k) {
    // Quasi-static pushing, as in the original: the block keeps no velocity between substeps.
    block_->SetLinearVelocity(b2Vec2(0.0f, 0.0f));
    block_->SetAngularVelocity(0.0f);
    const b2Vec2 p = agent_->GetPosition(), v = agent_->GetLinearVelocity();
    // v += (kp (a - p) - kd v) dt, in double from the floats Box2D holds.
    const double vx = v.x + (kKp * (target[0] - p.x) - kKd * v.x) * kDt;
    const double vy = v.y + (kKp * (target[1] - p.y) - kKd * v.y) * kDt;
    agent_->SetLinearVelocity(b2Vec2(static_cast<float>(vx), static_cast<float>(vy)));
    world_->Step(static_cast<float>(kDt), 8, 3);
  }
  ++steps_;
  trail_.push_back(agent_position());
  StepResult r;
  const double cov = coverage();
  r.reward = std::clamp(cov / kSuccessCoverage, 0.0, 1.0);
  r.success = cov > kSuccessCoverage;
  r.done = r.success || steps_ >= kMaxSteps;
  return r;
}

std::vector<double> PushTEnv::snapshot() const {
  const auto a = agent_position(), v = agent_velocity(), c = block_cog();
  return {a[0],
          a[1],
          v[0],
          v[1],
          c[0],
          c[1],
          static_cast<double>(block_->GetAngle()),
          static_cast<double>(steps_)};
}

void PushTEnv::restore(const std::vector<double>& state) {
  if (static_cast<int>(state.size()) != kSnapshotSize)
    throw std::invalid_argument("pusht restore: snapshot has " + std::to_string(state.size()) +
                                " numbers, expected 8 (agent u v vu vv, cog u v, theta, steps)");
  for (size_t i = 0; i < state.size(); ++i)
    if (!std::isfinite(state[i]))
      throw std::invalid_argument("pusht restore: snapshot element " + std::to_string(i) +
                                  " is not finite");
  build_world(state);
  steps_ = static_cast<int>(state[7]);
  trail_.assign(1, agent_position());
}

std::vector<double> PushTEnv::mirror_state(const std::vector<double>& s) const {
  if (static_cast<int>(s.size()) != kSnapshotSize)
    throw std::invalid_argument("pusht mirror_state: snapshot has " + std::to_string(s.size()) +
                                " numbers, expected 8");
  return {-s[1], -s[0], -s[3], -s[2], -s[5], -s[4], kPi / 2 - s[6], s[7]};
}

std::unique_ptr<Env> PushTEnv::clone() const {
  auto e = std::make_unique<PushTEnv>(keypoints_);
  e->restore(snapshot());
  e->config_ = config_;
  e->trail_ = trail_;
  e->draw_trail_ = draw_trail_;
  return e;
}

std::unique_ptr<Env> make_pusht_env(const std::string& variant) {
  if (variant.empty() || variant == "default") return std::make_unique<PushTEnv>(false);
  if (variant == "keypoints") return std::make_unique<PushTEnv>(true);
  throw std::invalid_argument("pusht: unknown variant '" + variant +
                              "' (variants: default, keypoints)");
}

std::unique_ptr<Expert> make_pusht_expert(const Env& env, const std::string& expert) {
  if (!dynamic_cast<const PushTEnv*>(&env))
    throw std::invalid_argument("make_pusht_expert: the environment is not a PushTEnv");
  if (expert.empty() || expert == "default" || expert == "feedback")
    return std::make_unique<PushTFeedbackExpert>();
  if (expert == "planner") return std::make_unique<PushTExpert>();
  throw std::invalid_argument("unknown expert '" + expert +
                              "' for task 'pusht' (expected feedback or planner)");
}

}  // namespace symflow::sims
