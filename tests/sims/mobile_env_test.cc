// The mobile-manipulation tasks: reflections, mirrored resets, mirror check over expert
// episodes, determinism, snapshot / restore, expert success, clear errors on bad states.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <set>

#include "sims/mobile/mobile_env.h"
#include "sims/mobile/tasks.h"
#include "sims/registry.h"

namespace symflow::sims {
namespace {

struct Case {
  const char* task;
  const char* variant;
};
const Case kCases[] = {{"box_lift", ""}, {"cabinet_open", ""}, {"cabinet_open", "wide"},
                       {"reach", ""},    {"reach", "wide"},    {"can_in_bowl", ""}};

double mirror_deviation(const Env& e, const Env& g) {
  std::vector<double> oe(e.obs_dim()), og(g.obs_dim()), m(e.obs_dim());
  e.observe(oe.data());
  g.observe(og.data());
  e.obs_reflection().apply(oe.data(), m.data());
  double d = 0;
  for (int i = 0; i < e.obs_dim(); ++i) d = std::max(d, std::abs(m[i] - og[i]));
  return d;
}

// can_in_bowl's can lying on its side where it stands (90 degrees about x, its centre about its
// radius above the table).
void lay_can_on_its_side(Env& env) {
  auto* me = dynamic_cast<mobile::MobileEnv*>(&env);
  ASSERT_NE(me, nullptr);
  const int can_q = me->model()->jnt_qposadr[mj_name2id(me->model(), mjOBJ_JOINT, "can")];
  double* q = me->mutable_data()->qpos + can_q;
  q[2] = mobile::kTableTop + 0.035;
  q[3] = std::cos(M_PI / 4), q[4] = std::sin(M_PI / 4), q[5] = q[6] = 0;
  env.restore(env.snapshot());  // the derived quantities of the new pose
}

TEST(MobileEnv, NamesAndReflectionsAreConsistent) {
  for (const Case& c : kCases) {
    auto env = make_env(c.task, c.variant);
    EXPECT_EQ(env->act_dim(), 20);
    std::set<std::string> names(env->obs_names().begin(), env->obs_names().end());
    EXPECT_EQ(static_cast<int>(names.size()), env->obs_dim()) << c.task;
    const eq::SignedPerm ro = env->obs_reflection(), ra = env->act_reflection();
    ro.validate(c.task);
    ra.validate(c.task);
    // An involution that is not the identity.
    EXPECT_TRUE(ro.compose(ro) == eq::SignedPerm::identity(env->obs_dim())) << c.task;
    EXPECT_TRUE(ra.compose(ra) == eq::SignedPerm::identity(20));
    EXPECT_FALSE(ra == eq::SignedPerm::identity(20));
    EXPECT_EQ(env->obs_names()[ro.perm[0]], "r_tcp_x");  // hands swap
  }
}

TEST(MobileEnv, MirroredResetIsTheMirrorImage) {
  for (const Case& c : kCases) {
    auto e = make_env(c.task, c.variant), g = make_env(c.task, c.variant);
    // 40 seeds: resets are cheap, and seed 22 of box_lift was the one whose state (the solver's
    // warm start left by mj_forward) was not mirrored until reset cleared it.
    for (uint64_t seed = 1; seed <= 40; ++seed) {
      e->reset(seed, MirrorSide::kE);
      g->reset(seed, MirrorSide::kGr);
      EXPECT_LT(mirror_deviation(*e, *g), 1e-12) << c.task << " seed " << seed;
      // mirror_state of e's state is g's state.
      const std::vector<double> ms = e->mirror_state(e->snapshot()), gs = g->snapshot();
      ASSERT_EQ(ms.size(), gs.size());
      double d = 0;
      for (size_t i = 0; i < ms.size(); ++i) d = std::max(d, std::abs(ms[i] - gs[i]));
      EXPECT_LT(d, 1e-12) << c.task << " seed " << seed;
    }
    // And g_r is not the same as e (the task is not already symmetric).
    e->reset(1, MirrorSide::kE);
    g->reset(1, MirrorSide::kE);
    std::vector<double> a(e->obs_dim()), b(e->obs_dim());
    e->observe(a.data());
    g->reset(1, MirrorSide::kGr);
    g->observe(b.data());
    double diff = 0;
    for (int i = 0; i < e->obs_dim(); ++i) diff = std::max(diff, std::abs(a[i] - b[i]));
    EXPECT_GT(diff, 0.05) << c.task;
  }
}

// Runs the expert in e and in g_r side by side; returns the largest mirror deviation of the
// observations and whether both succeeded.
struct MirrorRun {
  double deviation = 0;        // whole episode
  double deviation_early = 0;  // first 1.5 s, before any hand reaches an object
  bool success_e = false, success_g = false;
};
MirrorRun mirror_run(const std::string& task, const std::string& variant, uint64_t seed,
                     int max_steps) {
  auto e = make_env(task, variant), g = make_env(task, variant);
  auto xe = make_expert(*e), xg = make_expert(*g);
  e->reset(seed, MirrorSide::kE);
  g->reset(seed, MirrorSide::kGr);
  xe->reset(*e, seed);
  xg->reset(*g, seed);
  MirrorRun r;
  std::vector<double> a(20), b(20);
  for (int k = 0; k < std::min(max_steps, e->max_steps()); ++k) {
    xe->act(*e, a.data());
    xg->act(*g, b.data());
    const StepResult se = e->step(a.data()), sg = g->step(b.data());
    r.deviation = std::max(r.deviation, mirror_deviation(*e, *g));
    if (k < 15) r.deviation_early = r.deviation;
    r.success_e = r.success_e || se.success;
    r.success_g = r.success_g || sg.success;
    if (se.done && sg.done) break;
  }
  return r;
}

TEST(MobileEnv, ExpertEpisodesStayMirroredAndSucceed) {
  // Newton solver: the mirrored episode follows the original to rounding (1e-14 typical);
  // contact events (a box settling between the pads, a can dropped in the bowl) can amplify
  // the rounding to about 1e-5, without growth afterwards.
  const char* tasks[] = {"box_lift", "cabinet_open", "reach", "can_in_bowl"};
  for (const char* t : tasks) {
    for (uint64_t seed : {3u, 4u}) {
      const MirrorRun r = mirror_run(t, "", seed, 1000);
      // Tasks without free objects stay mirrored to rounding; a free object settling on the
      // table at the start (box, can) already amplifies it (seen: 2e-5 on can_in_bowl seed 3).
      const bool free_object = std::string(t) == "box_lift" || std::string(t) == "can_in_bowl";
      EXPECT_LT(r.deviation_early, free_object ? 1e-4 : 1e-9) << t << " seed " << seed;
      EXPECT_LT(r.deviation, 1e-3) << t << " seed " << seed;
      EXPECT_TRUE(r.success_e) << t << " seed " << seed;
      EXPECT_TRUE(r.success_g) << t << " seed " << seed;
      std::printf("[ mirror ] %-13s seed %d: largest observation deviation %.3g\n", t,
                  static_cast<int>(seed), r.deviation);
    }
  }
}

TEST(MobileEnv, SameSeedSameEpisodeAndRestoreReplays) {
  auto a = make_env("box_lift"), b = make_env("box_lift");
  auto xa = make_expert(*a), xb = make_expert(*b);
  a->reset(9, MirrorSide::kE);
  b->reset(9, MirrorSide::kE);
  xa->reset(*a, 9);
  xb->reset(*b, 9);
  std::vector<double> act(20), oa(a->obs_dim()), ob(a->obs_dim());
  std::vector<double> saved;
  std::vector<std::vector<double>> acts;
  for (int k = 0; k < 40; ++k) {
    xa->act(*a, act.data());
    a->step(act.data());
    xb->act(*b, act.data());
    b->step(act.data());
    if (k == 24) saved = a->snapshot();
    if (k > 24) acts.push_back(act);
  }
  a->observe(oa.data());
  b->observe(ob.data());
  EXPECT_EQ(oa, ob);  // bit-identical
  // Restore the snapshot of step 25 and replay the same actions: the same observations.
  auto c = a->clone();
  c->restore(saved);
  for (const auto& x : acts) c->step(x.data());
  c->observe(ob.data());
  EXPECT_EQ(oa, ob);
  EXPECT_EQ(c->steps(), a->steps());
}

TEST(MobileEnv, EveryStepIsAFunctionOfTheSnapshot) {
  // Restore the snapshot taken before each step into a clone and take that step again: the
  // state after it must be the recorded one, bit for bit. (Before refresh() kept qpos as the step
  // left it, MuJoCo's in-place quaternion normalisation moved the box quaternion's last bit on
  // every restore, and steps 2, 7 and 13 of this episode came out different.)
  for (const char* task : {"box_lift", "can_in_bowl"}) {
    auto a = make_env(task);
    auto x = make_expert(*a);
    a->reset(9, MirrorSide::kE);
    x->reset(*a, 9);
    std::vector<std::vector<double>> snaps{a->snapshot()}, acts;
    std::vector<double> act(20);
    for (int k = 0; k < 40; ++k) {
      x->act(*a, act.data());
      acts.push_back(act);
      a->step(act.data());
      snaps.push_back(a->snapshot());
    }
    auto c = a->clone();
    for (int k = 0; k < 40; ++k) {
      c->restore(snaps[k]);
      c->step(acts[k].data());
      EXPECT_EQ(c->snapshot(), snaps[k + 1]) << task << " step " << k;
    }
  }
}

TEST(MobileEnv, BadStatesAndActionsAreClearErrors) {
  auto env = make_env("cabinet_open");
  env->reset(1, MirrorSide::kE);
  std::vector<double> act(20, 0.0), s = env->snapshot();
  act[0] = std::nan("");
  try {
    env->step(act.data());
    FAIL() << "NaN action accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("l_cmd_tcp_x"), std::string::npos) << e.what();
  }
  s[4 + 5] = std::nan("");  // qpos[5] (after the 4-entry header)
  env->restore(s);
  std::fill(act.begin(), act.end(), 0.5);
  try {
    env->step(act.data());
    FAIL() << "NaN state accepted";
  } catch (const std::runtime_error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("cabinet_open"), std::string::npos) << msg;
    EXPECT_NE(msg.find("qpos[5]"), std::string::npos) << msg;
    EXPECT_NE(msg.find("control step"), std::string::npos) << msg;
  }
  EXPECT_THROW(env->restore(std::vector<double>(3, 0.0)), std::invalid_argument);
  EXPECT_THROW(make_env("cabinet_open", "huge"), std::invalid_argument);
}

}  // namespace
}  // namespace symflow::sims

namespace symflow::sims {
namespace {

// The robot's start distributions of docs/mobile_manipulation.md, checked on 300 resets per
// task: every draw inside its documented range, and the draws spread over it (the smallest and
// largest within 10 % of the range's ends).
TEST(MobileEnv, StartStatesFollowTheDocumentedRanges) {
  struct Range {
    const char* task;
    const char* variant;
    double x_lo, x_hi, y, yaw, lift_lo, lift_hi;
  };
  const Range ranges[] = {
      {"box_lift", "", -0.45, -0.20, 0.08, 0.25, 0.20, 0.35},
      {"cabinet_open", "narrow", -0.40, -0.20, 0.05, 0.2, 0.25, 0.25},
      {"cabinet_open", "wide", -0.70, -0.40, 0.06, 0.2, 0.25, 0.25},
      {"reach", "narrow", -0.40, -0.25, 0.05, 0.15, 0.25, 0.25},
      {"reach", "wide", -0.60, -0.30, 0.10, 0.3, 0.25, 0.25},
      {"can_in_bowl", "", 0.0, 0.0, 0.0, 0.0, 0.15, 0.25},
  };
  for (const Range& r : ranges) {
    auto env = make_env(r.task, r.variant);
    const auto* me = dynamic_cast<const mobile::MobileEnv*>(env.get());
    ASSERT_NE(me, nullptr);
    double lo[4] = {1e9, 1e9, 1e9, 1e9}, hi[4] = {-1e9, -1e9, -1e9, -1e9};
    for (uint64_t seed = 0; seed < 300; ++seed) {
      env->reset(seed, MirrorSide::kE);
      const double* q = me->data()->qpos;
      for (int i = 0; i < 4; ++i) lo[i] = std::min(lo[i], q[i]), hi[i] = std::max(hi[i], q[i]);
    }
    const double want_lo[4] = {r.x_lo, -r.y, -r.yaw, r.lift_lo};
    const double want_hi[4] = {r.x_hi, r.y, r.yaw, r.lift_hi};
    const char* what[4] = {"base x", "base y", "heading", "lift"};
    for (int i = 0; i < 4; ++i) {
      const double span = want_hi[i] - want_lo[i], slack = 0.1 * span + 1e-12;
      EXPECT_GE(lo[i], want_lo[i] - 1e-12) << r.task << " " << r.variant << " " << what[i];
      EXPECT_LE(hi[i], want_hi[i] + 1e-12) << r.task << " " << r.variant << " " << what[i];
      EXPECT_LE(lo[i], want_lo[i] + slack) << r.task << " " << r.variant << " " << what[i];
      EXPECT_GE(hi[i], want_hi[i] - slack) << r.task << " " << r.variant << " " << what[i];
    }
  }
}

// The box's size and the can's size come from their documented ranges, are observed, and the
// model's geometry and mass follow them.
TEST(MobileEnv, ObjectSizesVaryAndTheModelFollows) {
  auto env = make_env("box_lift");
  const auto* me = dynamic_cast<const mobile::MobileEnv*>(env.get());
  const int box = mj_name2id(me->model(), mjOBJ_BODY, "box");
  const int g = me->model()->body_geomadr[box];
  std::vector<double> o(env->obs_dim());
  double wmin = 1, wmax = 0, mmin = 10, mmax = 0;
  for (uint64_t seed = 0; seed < 100; ++seed) {
    env->reset(seed, MirrorSide::kE);
    env->observe(o.data());
    for (int i = 0; i < 3; ++i) {
      EXPECT_EQ(o[29 + i], me->model()->geom_size[3 * g + i]);
      EXPECT_GE(o[29 + i], mobile::BoxLiftSpec::half_lo[i]);
      EXPECT_LE(o[29 + i], mobile::BoxLiftSpec::half_hi[i]);
    }
    wmin = std::min(wmin, 2 * o[30]), wmax = std::max(wmax, 2 * o[30]);
    mmin = std::min(mmin, me->model()->body_mass[box]);
    mmax = std::max(mmax, me->model()->body_mass[box]);
  }
  EXPECT_LT(wmin, 0.27);  // boxes 25-45 cm wide
  EXPECT_GT(wmax, 0.43);
  EXPECT_LT(mmin, 0.6);  // 0.5-2 kg
  EXPECT_GT(mmax, 1.9);
  // A clone (restore of a snapshot into a fresh model) has the same box.
  env->reset(7, MirrorSide::kGr);
  auto c = env->clone();
  const auto* mc = dynamic_cast<const mobile::MobileEnv*>(c.get());
  for (int i = 0; i < 3; ++i)
    EXPECT_EQ(mc->model()->geom_size[3 * g + i], me->model()->geom_size[3 * g + i]);
  EXPECT_EQ(mc->model()->body_mass[box], me->model()->body_mass[box]);
}

// can_in_bowl's reward is the stage the task is in (lifted 0.25, over the bowl 0.5, set in it
// 0.75, success 1): an expert episode starts at 0 and reaches the stages one after the other;
// a can knocked over on the table scores 0.
TEST(MobileEnv, CanInBowlRewardFollowsTheStages) {
  auto env = make_env("can_in_bowl");
  auto x = make_expert(*env);
  std::vector<double> a(env->act_dim());
  for (uint64_t seed : {3u, 4u}) {
    env->reset(seed, MirrorSide::kE);
    x->reset(*env, seed);
    const double stages[] = {0.25, 0.5, 0.75, 1.0};
    int first[4] = {-1, -1, -1, -1};
    StepResult r;
    double best = 0;
    do {
      x->act(*env, a.data());
      r = env->step(a.data());
      if (env->steps() == 1) {
        EXPECT_EQ(r.reward, 0.0) << "seed " << seed;
      }
      best = std::max(best, r.reward);
      for (int k = 0; k < 4; ++k)
        if (first[k] < 0 && r.reward >= stages[k]) first[k] = env->steps();
    } while (!r.done);
    EXPECT_TRUE(r.success) << "seed " << seed;
    EXPECT_EQ(best, 1.0);
    for (int k = 0; k < 4; ++k) EXPECT_GT(first[k], 0) << "stage " << stages[k];
    for (int k = 1; k < 4; ++k)
      EXPECT_GT(first[k], first[k - 1]) << "stage " << stages[k] << ", seed " << seed;
    std::printf(
        "[ stages ] can_in_bowl seed %d: lifted at step %d, over the bowl %d, set in it %d, "
        "success %d\n",
        static_cast<int>(seed), first[0], first[1], first[2], first[3]);
  }
  // The can lying on its side on the table: no stage.
  env->reset(5, MirrorSide::kE);
  x->reset(*env, 5);
  lay_can_on_its_side(*env);
  x->act(*env, a.data());
  const StepResult lying = env->step(a.data());
  EXPECT_EQ(lying.reward, 0.0);
}

// can_in_bowl's diagnostics say where an episode left the can: standing where it started at
// reset (the same in the mirror twin), in the bowl after the expert's episode, on its side when
// tipped over.
TEST(MobileEnv, CanInBowlDiagnosticsSayWhereTheCanIs) {
  auto env = make_env("can_in_bowl");
  auto twin = make_env("can_in_bowl");
  const std::vector<std::string> names = env->diagnostic_names();
  ASSERT_EQ(names,
            (std::vector<std::string>{
                "can_tilt_deg", "can_moved_m", "hand_can_m", "can_radius_m", "can_half_height_m",
                "can_mass_kg", "tipped_at_s", "touched_at_s", "touch_part", "touch_near_arm",
                "touch_tcp_dz_m", "touch_tcp_dxy_m", "touch_tcp_speed_mps", "touch_grip_open"}));
  std::vector<double> d(names.size()), dg(names.size());
  env->reset(3, MirrorSide::kE);
  twin->reset(3, MirrorSide::kGr);
  env->diagnostics(d.data());
  twin->diagnostics(dg.data());
  EXPECT_LT(d[0], 1.0);
  EXPECT_LT(d[1], 1e-3);
  EXPECT_GT(d[2], 0.1) << "the hands start away from the can";
  using S = mobile::CanBowlSpec;
  EXPECT_GE(d[3], S::can_radius_lo);
  EXPECT_LE(d[3], S::can_radius_hi);
  EXPECT_GE(d[4], S::can_half_height_lo);
  EXPECT_LE(d[4], S::can_half_height_hi);
  EXPECT_GE(d[5], S::can_mass_lo);
  EXPECT_LE(d[5], S::can_mass_hi);
  EXPECT_EQ(d[6], -1.0) << "not tipped";
  for (int k : {7, 8, 9}) EXPECT_EQ(d[k], -1.0) << "not touched: " << names[k];
  for (int k : {10, 11, 12, 13}) EXPECT_EQ(d[k], 0.0) << names[k];
  for (size_t k = 0; k < d.size(); ++k) EXPECT_NEAR(d[k], dg[k], 1e-9) << names[k];
  {  // another seed draws another can
    auto other = make_env("can_in_bowl");
    other->reset(4, MirrorSide::kE);
    std::vector<double> d4(names.size());
    other->diagnostics(d4.data());
    EXPECT_NE(d4[3], d[3]);
    EXPECT_NE(d4[5], d[5]);
  }
  auto x = make_expert(*env);
  x->reset(*env, 3);
  std::vector<double> a(env->act_dim());
  StepResult r;
  do {
    x->act(*env, a.data());
    r = env->step(a.data());
  } while (!r.done);
  ASSERT_TRUE(r.success);
  env->diagnostics(d.data());
  EXPECT_LT(d[0], 25.0) << "set upright in the bowl";
  EXPECT_GT(d[1], 0.15) << "carried from its start (0.3 m from the bowl's side) into the bowl";
  EXPECT_GT(d[2], 0.07) << "released: the success test keeps the hands 7 cm away";
  EXPECT_EQ(d[6], -1.0) << "the expert never tips the can";
  EXPECT_GT(d[7], 0.0) << "touched";
  EXPECT_LE(d[8], 1.0) << "first by the gripper (a finger or the palm), not an arm link";
  EXPECT_EQ(d[9], 1.0) << "of the arm on the can's side";
  EXPECT_LT(std::hypot(d[10], d[11]), 0.1) << "its tool centre point at the can";
  EXPECT_GT(d[12], 0.0) << "moving";
  EXPECT_LT(d[12], 1.0);
  EXPECT_GT(d[13], 0.5) << "the gripper open";
  EXPECT_LE(d[13], 1.01) << "at most the finger travel (its limit is soft)";
  std::printf(
      "[ touch ] expert, can_in_bowl seed 3: at %.2f s, part %g, tool centre %.1f cm "
      "above the can's centre, %.1f cm from its axis, at %.3f m/s, gripper %.2f open\n",
      d[7], d[8], 100 * d[10], 100 * d[11], d[12], d[13]);
  {  // the mirror twin's expert: the same touch by its other arm
    auto xg = make_expert(*twin);
    twin->reset(3, MirrorSide::kGr);
    xg->reset(*twin, 3);
    std::vector<double> ag(twin->act_dim());
    do {
      xg->act(*twin, ag.data());
      r = twin->step(ag.data());
    } while (!r.done);
    twin->diagnostics(dg.data());
    EXPECT_EQ(dg[8], d[8]);
    EXPECT_EQ(dg[9], 1.0);
    EXPECT_NEAR(dg[7], d[7], 0.05);
    EXPECT_NEAR(dg[10], d[10], 0.01);
    EXPECT_NEAR(dg[11], d[11], 0.01);
  }
  // Tipped over: the diagnostics say when (the end of the first step that saw it) and that no
  // hand touched it; the mirror twin says the same.
  env->reset(4, MirrorSide::kE);
  twin->reset(4, MirrorSide::kGr);
  lay_can_on_its_side(*env);
  lay_can_on_its_side(*twin);
  env->diagnostics(d.data());
  EXPECT_NEAR(d[0], 90.0, 1e-6);
  EXPECT_LT(d[1], 1e-3) << "tipped where it stood";
  EXPECT_EQ(d[6], -1.0) << "no step has seen it yet";
  auto xe = make_expert(*env), xg = make_expert(*twin);
  xe->reset(*env, 4);
  xg->reset(*twin, 4);
  std::vector<double> ag(twin->act_dim());
  xe->act(*env, a.data());
  xg->act(*twin, ag.data());
  env->step(a.data());
  twin->step(ag.data());
  env->diagnostics(d.data());
  twin->diagnostics(dg.data());
  const auto* me = dynamic_cast<const mobile::MobileEnv*>(env.get());
  EXPECT_GT(d[6], 0.0);
  EXPECT_NEAR(d[6], me->data()->time, 1e-12) << "the first step's end";
  EXPECT_EQ(d[7], -1.0) << "no hand has touched it";
  for (size_t k = 3; k < d.size(); ++k) EXPECT_NEAR(d[k], dg[k], 1e-6) << names[k];
}

// The experts on the varied starts: at least 95 % success in e over the first seeds
// (SYMFLOW_EXPERT_SEEDS, default 20; the documented rates are over 100 in e and in g_r, whose
// episodes are the mirror images). In cabinet_open wide, the base must drive in nearly every
// episode (at least 95 % move it by more than 10 cm).
TEST(MobileEnv, ExpertsSucceedFromTheVariedStarts) {
  const char* n_env = std::getenv("SYMFLOW_EXPERT_SEEDS");
  const int n = n_env ? std::atoi(n_env) : 20;
  for (const Case& c : kCases) {
    auto env = make_env(c.task, c.variant);
    auto x = make_expert(*env);
    const auto* me = dynamic_cast<const mobile::MobileEnv*>(env.get());
    int ok = 0, drove = 0;
    std::string failed;
    std::vector<double> a(20);
    for (int seed = 0; seed < n; ++seed) {
      env->reset(seed, MirrorSide::kE);
      x->reset(*env, seed);
      const double x0 = me->data()->qpos[0], y0 = me->data()->qpos[1];
      double moved = 0;
      StepResult r;
      do {
        x->act(*env, a.data());
        r = env->step(a.data());
        moved = std::max(moved, std::hypot(me->data()->qpos[0] - x0, me->data()->qpos[1] - y0));
      } while (!r.done);
      ok += r.success;
      drove += moved > 0.10;
      if (!r.success) failed += " " + std::to_string(seed);
    }
    std::printf("[ expert ] %-13s %-6s %d/%d success, base moved > 10 cm in %d%s%s\n", c.task,
                c.variant, ok, n, drove, failed.empty() ? "" : "; failed:", failed.c_str());
    EXPECT_GE(ok, 0.95 * n) << c.task << " " << c.variant;
    if (std::string(c.task) == "cabinet_open" && std::string(c.variant) == "wide")
      EXPECT_GE(drove, 0.95 * n);
  }
}

}  // namespace
}  // namespace symflow::sims
