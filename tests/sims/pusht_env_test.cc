// Push-T: coverage on known poses, reset law, reflection, mirror check, determinism,
// snapshot/restore, bad actions, and the scripted expert on a handful of seeds.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>

#include "sims/pusht.h"
#include "sims/registry.h"
#include "tests/sims/pusht_mirror.h"

namespace symflow::sims {
namespace {

using namespace pusht;

// A pose shifted by (dx, dy) along the local axes of `p`.
Pose shifted_local(const Pose& p, double dx, double dy) {
  const double c = std::cos(p.theta), s = std::sin(p.theta);
  return {p.u + c * dx - s * dy, p.v + s * dx + c * dy, p.theta};
}

// Exact overlap of two same-angle Ts offset by (dx, dy) in the local frame, as the sum of the
// four rectangle-rectangle overlaps (bar and stem share only an edge).
double rect_overlap(double dx, double dy) {
  const double rects[2][4] = {{-60, 60, 0, 30}, {-15, 15, 30, 120}};
  double area = 0;
  for (const auto& a : rects)
    for (const auto& b : rects) {
      const double w = std::min(a[1], b[1] + dx) - std::max(a[0], b[0] + dx);
      const double h = std::min(a[3], b[3] + dy) - std::max(a[2], b[2] + dy);
      if (w > 0 && h > 0) area += w * h;
    }
  return area / kTArea;
}

TEST(PushTCoverage, KnownPoses) {
  EXPECT_NEAR(coverage(goal_pose()), 1.0, 1e-12);
  EXPECT_NEAR(coverage({200, -200, 0.3}), 0.0, 1e-12);
  // Shifting by 26.25 px along the local x axis leaves 6300 - 120 * 26.25 = 3150: one half.
  // (Boost.Geometry rescales to integers for robustness: areas agree to ~1e-7 relative.)
  EXPECT_NEAR(coverage(shifted_local(goal_pose(), 26.25, 0)), 0.5, 1e-6);
  for (const auto& d : {std::array<double, 2>{1, 0}, {0, 1}, {10, -7}, {-33, 50}, {70, 20}})
    EXPECT_NEAR(coverage(shifted_local(goal_pose(), d[0], d[1])), rect_overlap(d[0], d[1]), 1e-6)
        << "shift " << d[0] << ", " << d[1];
  // A rotated pose is symmetric: the mirror of a pose covers the goal as much as the pose.
  const Pose p{12, -5, 0.9};
  EXPECT_GT(coverage(p), 0.05);
  EXPECT_NEAR(coverage(p), coverage(mirror(p)), 1e-6);
  // Success threshold: 1 px along local x is still a success, 3 px is not.
  EXPECT_GT(coverage(shifted_local(goal_pose(), 1, 0)), kSuccessCoverage);
  EXPECT_LT(coverage(shifted_local(goal_pose(), 3, 0)), kSuccessCoverage);
}

TEST(PushTEnv, NamesAndReflections) {
  for (const bool kp : {false, true}) {
    PushTEnv env(kp);
    EXPECT_EQ(env.obs_dim(), kp ? 22 : 6);
    EXPECT_EQ(env.act_dim(), 2);
    const auto ro = env.obs_reflection(), ra = env.act_reflection();
    EXPECT_EQ(ro.size(), env.obs_dim());
    EXPECT_FALSE(ro == eq::SignedPerm::identity(env.obs_dim()));
    EXPECT_TRUE(ro.compose(ro) == eq::SignedPerm::identity(env.obs_dim()));
    EXPECT_TRUE(ra.compose(ra) == eq::SignedPerm::identity(2));
  }
  EXPECT_EQ(make_env("pusht")->variant(), "default");
  EXPECT_EQ(make_env("pusht", "keypoints")->obs_dim(), 22);
  EXPECT_THROW(make_env("pusht", "pixels"), std::invalid_argument);
}

TEST(PushTEnv, ResetLawAndMirroredStart) {
  PushTEnv e(false), g(false);
  for (uint64_t seed = 0; seed < 200; ++seed) {
    e.reset(seed, MirrorSide::kE);
    g.reset(seed, MirrorSide::kGr);
    const Pose pe = e.block_pose(), pg = g.block_pose();
    ASSERT_LT(pe.u + pe.v, 0.0) << "seed " << seed;
    ASSERT_GT(pg.u + pg.v, 0.0) << "seed " << seed;
    const auto a = e.agent_position();
    ASSERT_GE(distance_to_t(pe, a[0], a[1]), kAgentRadius) << "seed " << seed;
    for (const auto& q : corners(pe)) {
      ASSERT_LT(std::abs(q[0]), kWallInner);
      ASSERT_LT(std::abs(q[1]), kWallInner);
    }
    // The g_r start is the mirror of the e start: exact on every number but the angle, which
    // is rounded to float once more.
    const auto se = e.mirror_state(e.snapshot()), sg = g.snapshot();
    for (int i = 0; i < kSnapshotSize; ++i)
      ASSERT_NEAR(se[i], sg[i], i == 6 ? 1e-6 : 0.0) << "seed " << seed << " element " << i;
    ASSERT_EQ(e.steps(), 0);
  }
  // Different seeds give different starts.
  e.reset(1, MirrorSide::kE);
  const auto s1 = e.snapshot();
  e.reset(2, MirrorSide::kE);
  EXPECT_NE(s1, e.snapshot());
}

TEST(PushTEnv, ObservationReflectionMatchesMirrorState) {
  for (const bool kp : {false, true}) {
    PushTEnv env(kp), mir(kp);
    const auto ro = env.obs_reflection();
    std::vector<double> o(env.obs_dim()), om(env.obs_dim()), ref(env.obs_dim());
    for (uint64_t seed = 0; seed < 20; ++seed) {
      env.reset(seed, MirrorSide::kE);
      mir.restore(env.mirror_state(env.snapshot()));
      env.observe(o.data());
      mir.observe(om.data());
      ro.apply(o.data(), ref.data());
      for (int i = 0; i < env.obs_dim(); ++i)
        ASSERT_NEAR(ref[i], om[i], 1e-4) << env.obs_names()[i] << " seed " << seed;
    }
  }
}

// Runs the expert in e from `seed`, replays the reflected actions from the g_r start, and returns
// the largest |rho_O o_t - o'_t| over the first `horizon` steps.
double mirror_deviation(uint64_t seed, int horizon, std::vector<double>* per_step = nullptr) {
  PushTEnv e(true), g(true);
  e.reset(seed, MirrorSide::kE);
  g.reset(seed, MirrorSide::kGr);
  PushTExpert expert;
  expert.reset(e, seed);
  const auto ro = e.obs_reflection(), ra = e.act_reflection();
  std::vector<double> o(22), og(22), ref(22);
  double worst = 0;
  for (int t = 0; t < horizon; ++t) {
    double a[2], b[2];
    expert.act(e, a);
    ra.apply(a, b);
    const auto r = e.step(a);
    g.step(b);
    e.observe(o.data());
    g.observe(og.data());
    ro.apply(o.data(), ref.data());
    for (int i = 0; i < 22; ++i) worst = std::max(worst, std::abs(ref[i] - og[i]));
    if (per_step) per_step->push_back(worst);
    if (r.done) break;
  }
  return worst;
}

TEST(PushTEnv, MirrorCheckPerHorizon) {
  // Box2D is float32: mirrored runs separate by ~1e-5 px at once and, under the expert's gentle
  // pushing, stay within a fraction of a pixel (100 seeds measured: median 1e-4 px, worst 0.07 px
  // over whole episodes). Tolerances per horizon: 10 steps 1e-2 px, 50 steps 0.1, full 1 px.
  double w10 = 0, w50 = 0, wall = 0;
  for (uint64_t seed = 0; seed < 6; ++seed) {
    std::vector<double> dev;
    mirror_deviation(seed, kMaxSteps, &dev);
    ASSERT_GE(dev.size(), 10u);
    w10 = std::max(w10, dev[9]);
    w50 = std::max(w50, dev[std::min<size_t>(49, dev.size() - 1)]);
    wall = std::max(wall, dev.back());
  }
  std::printf(
      "pusht mirror check, largest deviation (px): 10 steps %.3g, 50 steps %.3g, "
      "whole episode %.3g\n",
      w10, w50, wall);
  EXPECT_LT(w10, 1e-2);
  EXPECT_LT(w50, 0.1);
  EXPECT_LT(wall, 1.0);
}

TEST(PushTEnv, MirrorCheckDetectsAWrongReflection) {
  // Replaying the unreflected actions in g_r must not pass the same check.
  PushTEnv e(false), g(false);
  e.reset(3, MirrorSide::kE);
  g.reset(3, MirrorSide::kGr);
  PushTExpert expert;
  expert.reset(e, 3);
  const auto ro = e.obs_reflection();
  double worst = 0, o[6], og[6], ref[6], a[2];
  for (int t = 0; t < 30; ++t) {
    expert.act(e, a);
    e.step(a);
    g.step(a);
    e.observe(o);
    g.observe(og);
    ro.apply(o, ref);
    for (int i = 0; i < 6; ++i) worst = std::max(worst, std::abs(ref[i] - og[i]));
  }
  EXPECT_GT(worst, 10.0);
}

std::vector<double> run_expert_episode(const std::string& variant, uint64_t seed, MirrorSide cfg,
                                       bool* success = nullptr) {
  auto env = make_env("pusht", variant);
  env->reset(seed, cfg);
  auto expert = make_expert(*env);
  expert->reset(*env, seed);
  std::vector<double> trace, o(env->obs_dim());
  StepResult r;
  do {
    double a[2];
    expert->act(*env, a);
    r = env->step(a);
    env->observe(o.data());
    trace.insert(trace.end(), o.begin(), o.end());
    trace.push_back(r.reward);
  } while (!r.done);
  if (success) *success = r.success;
  return trace;
}

TEST(PushTEnv, DeterministicEpisodes) {
  for (const MirrorSide cfg : {MirrorSide::kE, MirrorSide::kGr}) {
    const auto a = run_expert_episode("keypoints", 7, cfg);
    const auto b = run_expert_episode("keypoints", 7, cfg);
    ASSERT_EQ(a.size(), b.size());
    for (size_t i = 0; i < a.size(); ++i) ASSERT_EQ(a[i], b[i]) << "index " << i;  // bitwise
    EXPECT_NE(a, run_expert_episode("keypoints", 8, cfg));
  }
}

TEST(PushTEnv, SnapshotRestoreReproducesTheLiveWorld) {
  PushTEnv live(true);
  live.reset(11, MirrorSide::kE);
  PushTExpert expert;
  expert.reset(live, 11);
  std::vector<std::vector<double>> actions, snaps;
  double a[2];
  for (int t = 0; t < 80; ++t) {
    snaps.push_back(live.snapshot());
    expert.act(live, a);
    actions.push_back({a[0], a[1]});
    live.step(a);
  }
  const auto final_state = live.snapshot();
  std::vector<double> o_live(22), o_rep(22);
  live.observe(o_live.data());
  // Restore the state at step 30 into a fresh env and replay: bitwise the same as the live run.
  PushTEnv replay(true);
  replay.restore(snaps[30]);
  EXPECT_EQ(replay.steps(), 30);
  for (int t = 30; t < 80; ++t) {
    replay.step(actions[t].data());
    if (t + 1 < 80) {
      ASSERT_EQ(replay.snapshot(), snaps[t + 1]) << "step " << t + 1;
    }
  }
  EXPECT_EQ(replay.snapshot(), final_state);
  replay.observe(o_rep.data());
  EXPECT_EQ(o_live, o_rep);
  // clone() is an independent copy of the current state.
  auto copy = live.clone();
  EXPECT_EQ(copy->snapshot(), live.snapshot());
  copy->step(actions[0].data());
  EXPECT_NE(copy->snapshot(), live.snapshot());
  EXPECT_THROW(replay.restore({1, 2, 3}), std::invalid_argument);
}

TEST(PushTEnv, BadActions) {
  PushTEnv env(false);
  env.reset(5, MirrorSide::kE);
  const auto start = env.snapshot();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  for (const auto& bad : {std::array<double, 2>{nan, 0}, {0, nan}, {inf, 0}, {0, -inf}}) {
    try {
      env.step(bad.data());
      ADD_FAILURE() << "no exception for a non-finite action";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("target_"), std::string::npos) << e.what();
    }
  }
  EXPECT_EQ(env.snapshot(), start);  // a rejected action changes nothing
  // Out of the field: clamped to ±kActionLimit, exactly like the clamped action.
  PushTEnv ref(false);
  ref.restore(start);
  const double far[2] = {1e6, -900}, clamped[2] = {kActionLimit, -kActionLimit};
  for (int t = 0; t < 20; ++t) {
    env.step(far);
    ref.step(clamped);
  }
  EXPECT_EQ(env.snapshot(), ref.snapshot());
  const auto p = env.agent_position();
  EXPECT_NEAR(p[0], kActionLimit, 1.0);
  EXPECT_NEAR(p[1], -kActionLimit, 1.0);
}

TEST(PushTEnv, StepLimitAndReward) {
  PushTEnv env(false);
  env.reset(9, MirrorSide::kE);
  const double stay[2] = {-230, 230};
  StepResult r;
  int n = 0;
  do {
    r = env.step(stay);
    ++n;
  } while (!r.done && n < 1000);
  EXPECT_EQ(n, kMaxSteps);
  EXPECT_FALSE(r.success);
  EXPECT_NEAR(r.reward, std::clamp(env.coverage() / kSuccessCoverage, 0.0, 1.0), 1e-12);
  // Restoring the goal pose gives success at once.
  auto s = env.snapshot();
  s[4] = -std::sin(kGoalTheta) * kCogY;
  s[5] = std::cos(kGoalTheta) * kCogY;
  s[6] = kGoalTheta;
  s[7] = 0;
  env.restore(s);
  EXPECT_TRUE(env.success());
  EXPECT_NEAR(env.block_pose().u, 0.0, 1e-4);
}

TEST(PushTExpert, SucceedsOnAHandfulOfSeeds) {
  for (const MirrorSide cfg : {MirrorSide::kE, MirrorSide::kGr})
    for (uint64_t seed = 100; seed < 105; ++seed) {
      bool ok = false;
      run_expert_episode("default", seed, cfg, &ok);
      EXPECT_TRUE(ok) << config_name(cfg) << " seed " << seed;
    }
}

TEST(PushTExpert, IsMirrorEquivariantAndVaried) {
  // The g_r expert from the same seed acts as the mirror of the e expert (to float rounding).
  int played = 0;
  EXPECT_LT(closed_loop_mirror_deviation<PushTExpert>(21, 60, &played), 0.5);
  EXPECT_EQ(played, 60);  // all 60 steps compared: neither episode ended before
  // Seeded variation: the same start with another expert seed gives another trajectory.
  PushTEnv e(false), e2(false);
  PushTExpert xe, xg;
  e2.reset(21, MirrorSide::kE);
  e.reset(21, MirrorSide::kE);
  xe.reset(e, 21);
  xg.reset(e2, 22);
  double diff = 0;
  for (int t = 0; t < 40; ++t) {
    double a[2], b[2];
    xe.act(e, a);
    xg.act(e2, b);
    diff = std::max(diff, std::hypot(a[0] - b[0], a[1] - b[1]));
    e.step(a);
    e2.step(b);
  }
  EXPECT_GT(diff, 1.0);
}

// Disabled by default (run with --gtest_also_run_disabled_tests): 100 seeds in e and g_r.
TEST(PushTExpert, DISABLED_SuccessRateOverHundredSeeds) {
  for (const MirrorSide cfg : {MirrorSide::kE, MirrorSide::kGr}) {
    int ok_count = 0;
    std::vector<int> lengths;
    const auto t0 = std::chrono::steady_clock::now();
    for (uint64_t seed = 0; seed < 100; ++seed) {
      bool ok = false;
      const auto trace = run_expert_episode("default", seed, cfg, &ok);
      ok_count += ok;
      lengths.push_back(static_cast<int>(trace.size() / 7));
    }
    const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::sort(lengths.begin(), lengths.end());
    std::printf("pusht expert %s: %d/100 success, median %d steps, %.2f ms CPU per episode\n",
                config_name(cfg), ok_count, lengths[50], 10.0 * sec);
    EXPECT_GE(ok_count, 90);
  }
}

}  // namespace
}  // namespace symflow::sims
