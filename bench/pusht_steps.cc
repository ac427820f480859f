// Push-T throughput: environment control steps per second (10 Box2D steps, the PD law, the
// quasi-static velocity reset, coverage by polygon intersection) next to raw Box2D world steps
// per second on the same scene (walls, T block, kinematic disc), and the expert's cost per action.
// A plain timed program, never part of the test pass/fail: bench/pusht_steps [episodes].
#include <box2d/box2d.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <vector>

#include "sims/pusht.h"

using namespace symflow::sims;

namespace {

// Thread CPU time, not wall time: the numbers stay meaningful on a shared, loaded machine.
struct Clock {
  using time_point = double;
  static double now() {
    timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
  }
};

double seconds_since(double t0) { return Clock::now() - t0; }

// The scene of PushTEnv built by hand, in metres: four wall boxes, the T (two boxes, mass 1,
// moment 0.3 about its centre of gravity), a kinematic disc of radius 0.15.
struct RawScene {
  b2World world{b2Vec2(0, 0)};
  b2Body* block;
  b2Body* agent;
  RawScene() {
    world.SetAllowSleeping(false);
    world.SetWarmStarting(false);
    b2BodyDef wd;
    b2Body* walls = world.CreateBody(&wd);
    const float boxes[4][4] = {{-2.59f, 0, 0.1f, 2.69f},
                               {2.59f, 0, 0.1f, 2.69f},
                               {0, -2.59f, 2.69f, 0.1f},
                               {0, 2.59f, 2.69f, 0.1f}};
    for (const auto& b : boxes) {
      b2PolygonShape s;
      s.SetAsBox(b[2], b[3], b2Vec2(b[0], b[1]), 0);
      b2FixtureDef f;
      f.shape = &s;
      f.friction = 0;
      walls->CreateFixture(&f);
    }
    b2BodyDef bd;
    bd.type = b2_dynamicBody;
    bd.position.Set(-0.8f, -0.5f);
    bd.angle = 0.7f;
    block = world.CreateBody(&bd);
    const float parts[2][4] = {{0, -0.3f, 0.6f, 0.15f}, {0, 0.3f, 0.15f, 0.45f}};
    for (const auto& b : parts) {
      b2PolygonShape s;
      s.SetAsBox(b[2], b[3], b2Vec2(b[0], b[1]), 0);
      b2FixtureDef f;
      f.shape = &s;
      f.density = 1;
      f.friction = 0;
      block->CreateFixture(&f);
    }
    b2MassData md{1.0f, b2Vec2(0, 0), 0.3f};
    block->SetMassData(&md);
    b2BodyDef ad;
    ad.type = b2_kinematicBody;
    ad.position.Set(-1.6f, -1.6f);
    agent = world.CreateBody(&ad);
    b2CircleShape c;
    c.m_radius = 0.15f;
    b2FixtureDef af;
    af.shape = &c;
    agent->CreateFixture(&af);
  }
};

}  // namespace

int main(int argc, char** argv) {
  const int episodes = argc > 1 ? std::atoi(argv[1]) : 50;

  // 1. Expert episodes: the actions, the expert's time and the env's time per control step.
  std::vector<std::vector<std::array<double, 2>>> actions;
  PushTEnv env(false);
  PushTExpert expert;
  double t_expert = 0, t_env = 0;
  long steps = 0;
  int successes = 0;
  for (int s = 0; s < episodes; ++s) {
    env.reset(s, MirrorSide::kE);
    expert.reset(env, s);
    actions.emplace_back();
    StepResult r;
    do {
      double a[2];
      auto t0 = Clock::now();
      expert.act(env, a);
      t_expert += seconds_since(t0);
      t0 = Clock::now();
      r = env.step(a);
      t_env += seconds_since(t0);
      actions.back().push_back({a[0], a[1]});
      ++steps;
    } while (!r.done);
    successes += r.success;
  }

  // 2. Replay the same actions: env steps alone.
  auto t0 = Clock::now();
  for (int s = 0; s < episodes; ++s) {
    env.reset(s, MirrorSide::kE);
    for (const auto& a : actions[s]) env.step(a.data());
  }
  const double t_replay = seconds_since(t0);

  // 3. Raw Box2D: the same number of world steps (10 per control step) on the same scene, with
  // the disc driven in a circle through the block's region so contacts happen.
  RawScene raw;
  const long world_steps = steps * pusht::kSubsteps;
  t0 = Clock::now();
  for (long k = 0; k < world_steps; ++k) {
    const double ph = 0.01 * k;
    raw.agent->SetLinearVelocity(
        b2Vec2(static_cast<float>(1.2 * std::cos(ph)), static_cast<float>(1.2 * std::sin(ph))));
    raw.block->SetLinearVelocity(b2Vec2(0, 0));
    raw.block->SetAngularVelocity(0);
    raw.world.Step(0.01f, 8, 3);
  }
  const double t_raw = seconds_since(t0);

  // 4. Coverage alone (Boost.Geometry intersection), on the replayed poses' typical case.
  t0 = Clock::now();
  double acc = 0;
  const int ncov = 100000;
  for (int i = 0; i < ncov; ++i) acc += pusht::coverage({0.01 * (i % 100), 0.0, 0.7});
  const double t_cov = seconds_since(t0);

  std::printf("pusht bench: %d expert episodes (e), %d successes, %ld control steps\n", episodes,
              successes, steps);
  std::printf("  env control steps/s (replay)   : %10.0f  (%.2f us/step)\n", steps / t_replay,
              1e6 * t_replay / steps);
  std::printf("  env control steps/s (live)     : %10.0f\n", steps / t_env);
  std::printf("  raw Box2D world steps/s        : %10.0f  (= %.0f control steps/s of 10)\n",
              world_steps / t_raw, world_steps / t_raw / pusht::kSubsteps);
  std::printf("  coverage evaluations/s         : %10.0f  (%.2f us each; checksum %.3f)\n",
              ncov / t_cov, 1e6 * t_cov / ncov, acc);
  std::printf("  expert actions/s               : %10.0f  (%.2f us/action)\n", steps / t_expert,
              1e6 * t_expert / steps);
  std::printf("  CPU per expert episode         : %10.2f ms\n",
              1e3 * (t_expert + t_env) / episodes);
  return 0;
}
