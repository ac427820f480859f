// The toy_reach task (see toy_env.h).
#include "flowmatch/toy_env.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace symflow::fm {

ToyReachEnv::ToyReachEnv()
    : obs_names_{"agent_x", "agent_y", "goal_x", "goal_y"}, act_names_{"vel_x", "vel_y"} {}

eq::SignedPerm ToyReachEnv::obs_reflection() const {
  eq::SignedPerm p = eq::SignedPerm::identity(4);
  p.sign = {-1, 1, -1, 1};
  return p;
}

eq::SignedPerm ToyReachEnv::act_reflection() const {
  eq::SignedPerm p = eq::SignedPerm::identity(2);
  p.sign = {-1, 1};
  return p;
}

void ToyReachEnv::reset(uint64_t seed, sims::MirrorSide config) {
  Rng rng(seed * 0x9E3779B97F4A7C15ull + 17);
  agent_[0] = -0.1 + 0.2 * uniform01(rng);
  agent_[1] = 0.1 * uniform01(rng);
  goal_[0] = 0.3 + 0.5 * uniform01(rng);
  goal_[1] = 0.3 + 0.5 * uniform01(rng);
  if (config == sims::MirrorSide::kGr) {
    agent_[0] = -agent_[0];
    goal_[0] = -goal_[0];
  }
  steps_ = 0;
}

void ToyReachEnv::observe(double* obs) const {
  obs[0] = agent_[0];
  obs[1] = agent_[1];
  obs[2] = goal_[0];
  obs[3] = goal_[1];
}

sims::StepResult ToyReachEnv::step(const double* action) {
  for (int i = 0; i < 2; ++i) {
    double a = std::isfinite(action[i]) ? std::clamp(action[i], -1.0, 1.0) : 0.0;
    agent_[i] += 0.1 * a;
  }
  ++steps_;
  sims::StepResult r;
  r.success = success();
  double d = std::hypot(agent_[0] - goal_[0], agent_[1] - goal_[1]);
  r.reward = -d;
  r.done = r.success || steps_ >= max_steps();
  return r;
}

bool ToyReachEnv::success() const {
  return std::hypot(agent_[0] - goal_[0], agent_[1] - goal_[1]) < 0.05;
}

void ToyReachEnv::diagnostics(double* out) const {
  out[0] = std::hypot(agent_[0] - goal_[0], agent_[1] - goal_[1]);
}

std::vector<double> ToyReachEnv::snapshot() const {
  return {agent_[0], agent_[1], goal_[0], goal_[1], double(steps_)};
}

void ToyReachEnv::restore(const std::vector<double>& s) {
  if (s.size() != 5)
    throw std::invalid_argument("ToyReachEnv::restore: state has " + std::to_string(s.size()) +
                                " values, expected 5");
  agent_[0] = s[0];
  agent_[1] = s[1];
  goal_[0] = s[2];
  goal_[1] = s[3];
  steps_ = int(s[4]);
}

std::vector<double> ToyReachEnv::mirror_state(const std::vector<double>& s) const {
  if (s.size() != 5)
    throw std::invalid_argument("ToyReachEnv::mirror_state: state has " + std::to_string(s.size()) +
                                " values, expected 5");
  return {-s[0], s[1], -s[2], s[3], s[4]};
}

std::unique_ptr<sims::Env> ToyReachEnv::clone() const {
  return std::make_unique<ToyReachEnv>(*this);
}

sims::Image ToyReachEnv::render(int width, int height) const {
  sims::Image img;
  img.width = width;
  img.height = height;
  img.rgb.assign(size_t(width) * height * 3, 255);
  auto dot = [&](const double* p, uint8_t r, uint8_t g, uint8_t b) {
    // World [-1, 1] x [-0.2, 1.2] onto the image.
    int cx = int((p[0] + 1.0) / 2.0 * (width - 1));
    int cy = int((1.2 - p[1]) / 1.4 * (height - 1));
    for (int y = cy - 2; y <= cy + 2; ++y)
      for (int x = cx - 2; x <= cx + 2; ++x)
        if (x >= 0 && x < width && y >= 0 && y < height) {
          uint8_t* px = &img.rgb[(size_t(y) * width + x) * 3];
          px[0] = r;
          px[1] = g;
          px[2] = b;
        }
  };
  dot(goal_, 0, 160, 0);
  dot(agent_, 200, 0, 0);
  return img;
}

void ToyReachExpert::reset(const sims::Env&, uint64_t seed) { rng_.seed(seed ^ 0xA5A5A5A5ull); }

void ToyReachExpert::act(const sims::Env& env, double* action) {
  double o[4];
  env.observe(o);
  double dx = o[2] - o[0], dy = o[3] - o[1];
  double d = std::hypot(dx, dy);
  // Full speed (0.1 per step) until close, then the exact remaining step.
  double speed = std::min(1.0, d / 0.1);
  double nx = d > 1e-9 ? dx / d : 0.0, ny = d > 1e-9 ? dy / d : 0.0;
  action[0] = speed * nx + (d > 0.15 ? normal(rng_, 0.0, 0.05) : 0.0);
  action[1] = speed * ny + (d > 0.15 ? normal(rng_, 0.0, 0.05) : 0.0);
}

std::unique_ptr<sims::Expert> make_toy_expert(const sims::Env& env) {
  if (env.task() != "toy_reach")
    throw std::invalid_argument("make_toy_expert: env is '" + env.task() + "', not toy_reach");
  return std::make_unique<ToyReachExpert>();
}

}  // namespace symflow::fm
