// A tiny mirror-symmetric task for tests, examples and benchmarks: "toy_reach".
//
// A point agent in the plane moves toward a goal. Observation (4): agent x, y, goal x, y.
// Action (2): a velocity command (vx, vy), clamped to [-1, 1]; one control step moves the agent by
// 0.1 * clamp(a). Success: the agent is within 0.05 of the goal; at most 40 steps.
// The reflection g_r is x -> -x (obs signs (-1, +1, -1, +1), action signs (-1, +1)).
// Configuration `e` puts the goal at x in [0.3, 0.8]; `g_r` is the exact mirror image of the
// `e` episode with the same seed (goal on the left).
// The expert heads straight for the goal at full speed with a little seeded noise.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "common/rng.h"
#include "sims/env.h"

namespace symflow::fm {

class ToyReachEnv : public sims::Env {
 public:
  ToyReachEnv();
  std::string task() const override { return "toy_reach"; }
  std::string variant() const override { return "default"; }
  const std::vector<std::string>& obs_names() const override { return obs_names_; }
  const std::vector<std::string>& act_names() const override { return act_names_; }
  eq::SignedPerm obs_reflection() const override;
  eq::SignedPerm act_reflection() const override;
  void reset(uint64_t seed, sims::MirrorSide config) override;
  void observe(double* obs) const override;
  sims::StepResult step(const double* action) override;
  bool success() const override;
  int steps() const override { return steps_; }
  int max_steps() const override { return 40; }
  double control_dt() const override { return 0.1; }
  std::vector<double> snapshot() const override;
  void restore(const std::vector<double>& state) override;
  std::vector<double> mirror_state(const std::vector<double>& state) const override;
  std::unique_ptr<sims::Env> clone() const override;
  sims::Image render(int width, int height) const override;
  // The agent's distance from the goal.
  std::vector<std::string> diagnostic_names() const override { return {"goal_distance"}; }
  void diagnostics(double* out) const override;

 private:
  std::vector<std::string> obs_names_, act_names_;
  double agent_[2] = {0, 0}, goal_[2] = {0, 0};
  int steps_ = 0;
};

class ToyReachExpert : public sims::Expert {
 public:
  void reset(const sims::Env& env, uint64_t seed) override;
  void act(const sims::Env& env, double* action) override;

 private:
  Rng rng_;
};

std::unique_ptr<sims::Expert> make_toy_expert(const sims::Env& env);

}  // namespace symflow::fm
