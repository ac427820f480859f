// The robot's reflection checked against the model: forward kinematics and the mass matrix of
// mirrored joint vectors, the model-level subtree mirror, and the controller's equivariance and
// tracking.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <random>

#include "sims/mobile/controller.h"
#include "sims/mobile/robot.h"

namespace symflow::sims::mobile {
namespace {

// A random robot configuration: base anywhere near the origin, arm joints and lift within
// their limits, fingers within their travel.
std::vector<double> random_q(const mjModel* m, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<double> q(m->nq, 0.0);
  q[kBaseX] = u(rng) - 0.5, q[kBaseY] = u(rng) - 0.5, q[kBaseYaw] = 4 * u(rng) - 2;
  for (int j = 3; j < kRobotJoints; ++j) {
    const double lo = m->jnt_range[2 * j], hi = m->jnt_range[2 * j + 1];
    q[j] = lo + (hi - lo) * u(rng);
  }
  return q;
}

struct Fk {
  double p[2][3], r[2][9];
};
Fk fk(const mjModel* m, mjData* d, const std::vector<double>& q) {
  std::copy(q.begin(), q.end(), d->qpos);
  mj_kinematics(m, d);
  Fk f;
  for (int h = 0; h < 2; ++h) {
    const int s = mj_name2id(m, mjOBJ_SITE, tcp_site_name(h));
    std::copy(d->site_xpos + 3 * s, d->site_xpos + 3 * s + 3, f.p[h]);
    std::copy(d->site_xmat + 9 * s, d->site_xmat + 9 * s + 9, f.r[h]);
  }
  return f;
}

TEST(MobileRobot, ModelHasTheDocumentedLayout) {
  ModelPtr m = load_model_xml(model_xml(""), "test");
  EXPECT_EQ(m->nq, kRobotJoints);
  EXPECT_EQ(m->nu, kRobotJoints);
  EXPECT_EQ(mj_name2id(m.get(), mjOBJ_JOINT, "l_j1"), kArmStart[0]);
  EXPECT_EQ(mj_name2id(m.get(), mjOBJ_JOINT, "r_j1"), kArmStart[1]);
  EXPECT_EQ(mj_name2id(m.get(), mjOBJ_JOINT, "r_fb"), kFingerStart[1] + 1);
  EXPECT_EQ(m->opt.solver, mjSOL_NEWTON);
  EXPECT_EQ(m->opt.cone, mjCONE_ELLIPTIC);
  EXPECT_DOUBLE_EQ(m->opt.timestep, 0.002);
  // Arm limits are the TIAGo ones and equal on both arms.
  for (int k = 0; k < 7; ++k)
    for (int h = 0; h < 2; ++h) {
      EXPECT_DOUBLE_EQ(m->jnt_range[2 * (kArmStart[h] + k)], kArmLo[k]);
      EXPECT_DOUBLE_EQ(m->jnt_range[2 * (kArmStart[h] + k) + 1], kArmHi[k]);
    }
}

TEST(MobileRobot, ForwardKinematicsOfMirroredJointsIsTheMirror) {
  ModelPtr m = load_model_xml(model_xml(""), "test");
  mjData* d = mj_makeData(m.get());
  std::mt19937_64 rng(7);
  const eq::SignedPerm rho = robot_joint_reflection();
  double worst = 0, moved = 0;
  for (int trial = 0; trial < 50; ++trial) {
    const std::vector<double> q = random_q(m.get(), rng);
    std::vector<double> qm(q.size());
    rho.apply(q.data(), qm.data());
    const Fk a = fk(m.get(), d, q);
    // Every body's mirror twin: compare all body positions too (left <-> right by name).
    std::vector<double> xpos(d->xpos, d->xpos + 3 * m->nbody);
    const Fk b = fk(m.get(), d, qm);
    for (int h = 0; h < 2; ++h) {
      const int o = 1 - h;
      // p_o(rho q) = M p_h(q); R_o(rho q) = M R_h(q) M.
      const double mp[3] = {a.p[h][0], -a.p[h][1], a.p[h][2]};
      for (int i = 0; i < 3; ++i) worst = std::max(worst, std::abs(b.p[o][i] - mp[i]));
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) {
          const double s = (i == 1 ? -1 : 1) * (j == 1 ? -1 : 1);
          worst = std::max(worst, std::abs(b.r[o][3 * i + j] - s * a.r[h][3 * i + j]));
        }
      moved = std::max(moved, std::abs(a.p[h][1]));
    }
    for (int body = 1; body < m->nbody; ++body) {
      std::string name = mj_id2name(m.get(), mjOBJ_BODY, body);
      if (name[1] == '_') name[0] = name[0] == 'l' ? 'r' : 'l';
      const int twin = mj_name2id(m.get(), mjOBJ_BODY, name.c_str());
      ASSERT_GE(twin, 0) << name;
      worst = std::max(worst, std::abs(d->xpos[3 * twin + 1] + xpos[3 * body + 1]));
      worst = std::max(worst, std::abs(d->xpos[3 * twin] - xpos[3 * body]));
    }
  }
  EXPECT_LT(worst, 1e-9);
  EXPECT_GT(moved, 0.1);  // the configurations were not all trivial
  // A wrong reflection (no sign on the base yaw) breaks it.
  eq::SignedPerm bad = rho;
  bad.sign[kBaseYaw] = 1;
  std::vector<double> q = random_q(m.get(), rng), qm(q.size());
  q[kBaseYaw] = 0.7;
  bad.apply(q.data(), qm.data());
  const Fk a = fk(m.get(), d, q), b = fk(m.get(), d, qm);
  EXPECT_GT(std::abs(b.p[1][1] + a.p[0][1]), 1e-3);
  mj_deleteData(d);
}

TEST(MobileRobot, MassMatrixOfMirroredJointsIsConjugated) {
  ModelPtr m = load_model_xml(model_xml(""), "test");
  mjData* d = mj_makeData(m.get());
  const int n = m->nv;
  std::mt19937_64 rng(11);
  const eq::SignedPerm rho = robot_joint_reflection();
  double worst = 0, scale = 0;
  for (int trial = 0; trial < 20; ++trial) {
    std::vector<double> q = random_q(m.get(), rng), qm(n), Ma(n * n), Mb(n * n);
    rho.apply(q.data(), qm.data());
    std::copy(q.begin(), q.end(), d->qpos);
    mj_forward(m.get(), d);
    mj_fullM(m.get(), Ma.data(), d->qM);
    std::copy(qm.begin(), qm.end(), d->qpos);
    mj_forward(m.get(), d);
    mj_fullM(m.get(), Mb.data(), d->qM);
    // (P M P^T)(i, j) = s_i s_j M(perm_i, perm_j).
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) {
        const double v = rho.sign[i] * rho.sign[j] * Ma[rho.perm[i] * n + rho.perm[j]];
        worst = std::max(worst, std::abs(Mb[i * n + j] - v));
        scale = std::max(scale, std::abs(v));
      }
  }
  EXPECT_LT(worst, 1e-9 * scale);
  EXPECT_GT(scale, 1.0);
  mj_deleteData(d);
}

TEST(MobileRobot, SubtreeMirrorIsAnInvolutionAndMirrorsAxes) {
  const std::string extra =
      "<body name=\"c\" pos=\"1 0 0\"><geom type=\"box\" size=\"0.1 0.1 0.1\"/>"
      "<body name=\"door\" pos=\"0 -0.2 0.5\"><joint name=\"h\" axis=\"0 0 1\"/>"
      "<geom type=\"box\" pos=\"0 0.2 0\" size=\"0.01 0.2 0.2\"/></body></body>";
  ModelPtr m = load_model_xml(model_xml(extra), "test");
  const int c = mj_name2id(m.get(), mjOBJ_BODY, "c"), door = c + 1;
  const int j = mj_name2id(m.get(), mjOBJ_JOINT, "h");
  std::vector<double> pos(m->body_pos, m->body_pos + 3 * m->nbody);
  mirror_subtree_local(m.get(), c);
  EXPECT_DOUBLE_EQ(m->body_pos[3 * door + 1], 0.2);
  EXPECT_DOUBLE_EQ(m->jnt_axis[3 * j + 2], -1.0);  // hinge axis -> -M a
  EXPECT_DOUBLE_EQ(m->body_pos[3 * c], 1.0);       // the root keeps its own pose
  mirror_subtree_local(m.get(), c);
  for (int i = 0; i < 3 * m->nbody; ++i) EXPECT_EQ(m->body_pos[i], pos[i]);
  EXPECT_DOUBLE_EQ(m->jnt_axis[3 * j + 2], 1.0);
}

TEST(MobileController, SixDOrientationFollowsTheMirrorRule) {
  const double r6[6] = {0.3, 0.8, -0.2, -0.5, 0.4, 0.9};
  const double m6[6] = {r6[0], -r6[1], r6[2], -r6[3], r6[4], -r6[5]};  // (M r1, -M r2)
  double R[9], Rm[9];
  rot_from_6d(r6, R);
  rot_from_6d(m6, Rm);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      EXPECT_NEAR(Rm[3 * i + j], (i == 1 ? -1 : 1) * (j == 1 ? -1 : 1) * R[3 * i + j], 1e-15);
  // R is a rotation.
  EXPECT_NEAR(R[0] * (R[4] * R[8] - R[5] * R[7]) - R[1] * (R[3] * R[8] - R[5] * R[6]) +
                  R[2] * (R[3] * R[7] - R[4] * R[6]),
              1.0, 1e-12);
}

// Home-like configuration with a perturbation.
std::vector<double> near_home(const mjModel* m, std::mt19937_64& rng, double amp) {
  std::uniform_real_distribution<double> u(-amp, amp);
  std::vector<double> q(m->nq, 0.0);
  q[kLift] = 0.15 + u(rng) * 0.1;
  for (int h = 0; h < 2; ++h)
    for (int k = 0; k < 7; ++k) q[kArmStart[h] + k] = kNominalArmForward[k] + u(rng);
  q[kBaseY] = u(rng) * 0.2, q[kBaseYaw] = u(rng);
  for (int j = 0; j < kRobotJoints; ++j)
    if (m->jnt_limited[j]) q[j] = std::clamp(q[j], m->jnt_range[2 * j], m->jnt_range[2 * j + 1]);
  return q;
}

// Two controllers, one reset to a random configuration near home, the other to its mirror.
struct MirroredPair {
  std::vector<double> q, qm;
  std::unique_ptr<WholeBodyController> a, b;
};
MirroredPair mirrored_pair(const mjModel* m, std::mt19937_64& rng) {
  MirroredPair p;
  p.q = near_home(m, rng, 0.3);
  p.qm.resize(p.q.size());
  robot_joint_reflection().apply(p.q.data(), p.qm.data());
  p.a = std::make_unique<WholeBodyController>(m);
  p.b = std::make_unique<WholeBodyController>(m);
  p.a->reset(p.q.data());
  p.b->reset(p.qm.data());
  return p;
}

TEST(MobileController, MirroredTargetsFromMirroredStateGiveMirroredJointTargets) {
  ModelPtr m = load_model_xml(model_xml(""), "test");
  std::mt19937_64 rng(3);
  const eq::SignedPerm rho = robot_joint_reflection();
  std::uniform_real_distribution<double> u(-1, 1);
  double worst = 0, change = 0;
  for (int trial = 0; trial < 5; ++trial) {
    MirroredPair pair = mirrored_pair(m.get(), rng);
    const std::vector<double>& q = pair.q;
    WholeBodyController &a = *pair.a, &b = *pair.b;
    // A 20-D action in the base frame and its mirror (hands swap; y, r1_y, r2_x, r2_z negate).
    double act[20], actm[20];
    for (int h = 0; h < 2; ++h) {
      double* x = act + 10 * h;
      x[0] = 0.55 + 0.1 * u(rng), x[1] = (h == 0 ? 0.2 : -0.2) + 0.1 * u(rng);
      x[2] = 0.85 + 0.1 * u(rng);
      for (int i = 3; i < 9; ++i) x[i] = u(rng);
      x[9] = 0.5;
    }
    static const int s[10] = {1, -1, 1, 1, -1, 1, -1, 1, -1, 1};
    for (int h = 0; h < 2; ++h)
      for (int i = 0; i < 10; ++i) actm[10 * h + i] = s[i] * act[10 * (1 - h) + i];
    const double base[3] = {q[kBaseX], q[kBaseY], q[kBaseYaw]};
    const double basem[3] = {q[kBaseX], -q[kBaseY], -q[kBaseYaw]};
    a.set_action(act, base);
    b.set_action(actm, basem);
    double ca[kRobotJoints], cb[kRobotJoints], cm[kRobotJoints];
    for (int k = 0; k < 100; ++k) {
      a.update(0.002, ca);
      b.update(0.002, cb);
    }
    rho.apply(ca, cm);
    for (int i = 0; i < kRobotJoints; ++i) {
      worst = std::max(worst, std::abs(cm[i] - cb[i]));
      change = std::max(change, std::abs(ca[i] - q[i]));
    }
  }
  EXPECT_LT(worst, 1e-10);
  EXPECT_GT(change, 0.05);  // the controller really moved
}

TEST(MobileController, TracksReachablePoseTargets) {
  ModelPtr m = load_model_xml(model_xml(""), "test");
  mjData* d = mj_makeData(m.get());
  std::mt19937_64 rng(5);
  double worst = 0;
  for (int trial = 0; trial < 5; ++trial) {
    // Targets: the tool poses of a nearby configuration, so they are reachable.
    const std::vector<double> q0 = near_home(m.get(), rng, 0.0);
    std::vector<double> q1 = q0;
    std::uniform_real_distribution<double> u(-0.25, 0.25);
    for (int j = 4; j < kRobotJoints; ++j)
      if (j != 11 && j != 12 && j < 20)
        q1[j] = std::clamp(q1[j] + u(rng), m->jnt_range[2 * j], m->jnt_range[2 * j + 1]);
    const Fk goal = fk(m.get(), d, q1);
    HandTarget t[2];
    for (int h = 0; h < 2; ++h) {
      std::copy(goal.p[h], goal.p[h] + 3, t[h].pos);
      std::copy(goal.r[h], goal.r[h] + 9, t[h].rot);
    }
    WholeBodyController c(m.get());
    c.reset(q0.data());
    c.set_targets(t[0], t[1]);
    double ctrl[kRobotJoints];
    for (int k = 0; k < 1000; ++k) c.update(0.002, ctrl);
    std::vector<double> qd(c.q_des(), c.q_des() + kRobotJoints);
    const Fk got = fk(m.get(), d, qd);
    for (int h = 0; h < 2; ++h)
      for (int i = 0; i < 3; ++i) worst = std::max(worst, std::abs(got.p[h][i] - goal.p[h][i]));
  }
  EXPECT_LT(worst, 2e-3);
  mj_deleteData(d);
}

}  // namespace
}  // namespace symflow::sims::mobile

namespace symflow::sims::mobile {
namespace {

// Targets for both hands: pointing forward, at (x, +-y, z) in the world.
void forward_targets(double x, double y, double z, HandTarget t[2]) {
  for (int h = 0; h < 2; ++h) {
    t[h].pos[0] = x, t[h].pos[1] = h == 0 ? y : -y, t[h].pos[2] = z;
    const double r[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    std::copy(r, r + 9, t[h].rot);
  }
}

TEST(MobileController, BaseDrivesAlongItsHeadingOnlyTowardsFarTargets) {
  ModelPtr m = load_model_xml(model_xml(""), "test");
  std::mt19937_64 rng(11);
  double worst_side = 0;
  for (int trial = 0; trial < 4; ++trial) {
    const std::vector<double> q = near_home(m.get(), rng, 0.2);
    WholeBodyController c(m.get());
    c.reset(q.data());
    // 1.1 m ahead of the shoulders and 0.3 m to the right: beyond the arms' comfortable reach.
    HandTarget t[2];
    forward_targets(q[kBaseX] + 1.1, 0.0, 0.9, t);
    t[0].pos[1] = q[kBaseY] - 0.1, t[1].pos[1] = q[kBaseY] - 0.5;
    c.set_targets(t[0], t[1]);
    double ctrl[kRobotJoints];
    for (int k = 0; k < 2500; ++k) {  // 5 s
      const double x0 = c.q_des()[kBaseX], y0 = c.q_des()[kBaseY], th = c.q_des()[kBaseYaw];
      c.update(0.002, ctrl);
      const double dx = c.q_des()[kBaseX] - x0, dy = c.q_des()[kBaseY] - y0;
      // A unicycle: the step is along the heading at its start, never sideways.
      worst_side = std::max(worst_side, std::abs(-std::sin(th) * dx + std::cos(th) * dy));
    }
    const double moved = std::hypot(c.q_des()[kBaseX] - q[kBaseX], c.q_des()[kBaseY] - q[kBaseY]);
    EXPECT_GT(moved, 0.2) << "trial " << trial;  // the base drove up to the targets
    for (int h = 0; h < 2; ++h) EXPECT_LT(c.last_pos_error(h), 0.02) << "trial " << trial;
  }
  EXPECT_LT(worst_side, 1e-15);
}

TEST(MobileController, TargetAcrossTheBodyTurnsTheBaseTowardsIt) {
  // Both targets within the distance band (0.4-0.6 m from their shoulders), the left one 0.39 m
  // to the right of the left shoulder: across the body, beyond reach_inward. The base must turn
  // right (towards it) and not drive; its mirror image turns left by the same angle; with the
  // cross-body limit switched off the base stays where it is (the check is not vacuous).
  ModelPtr m = load_model_xml(model_xml(""), "test");
  std::mt19937_64 rng(3);
  const std::vector<double> q = near_home(m.get(), rng, 0.0);
  std::vector<double> qm(q.size());
  robot_joint_reflection().apply(q.data(), qm.data());
  HandTarget t[2], tm[2];
  forward_targets(0.35, 0.2, 0.9, t);
  t[0].pos[1] = -0.20, t[1].pos[1] = -0.35;
  for (int h = 0; h < 2; ++h) {
    const int o = 1 - h;  // the mirrored targets swap hands
    mirror_point(t[o].pos, tm[h].pos);
    double rm[9];
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        rm[3 * i + j] = ((i == 1) != (j == 1) ? -1 : 1) * t[o].rot[3 * i + j];
    std::copy(rm, rm + 9, tm[h].rot);
  }
  auto run = [&](ControllerOptions o, const std::vector<double>& q0, const HandTarget* tt) {
    WholeBodyController c(m.get(), o);
    c.reset(q0.data());
    c.set_targets(tt[0], tt[1]);
    double ctrl[kRobotJoints];
    for (int k = 0; k < 1500; ++k) c.update(0.002, ctrl);  // 3 s
    return std::array<double, 2>{
        std::hypot(c.q_des()[kBaseX] - q0[kBaseX], c.q_des()[kBaseY] - q0[kBaseY]),
        c.q_des()[kBaseYaw] - q0[kBaseYaw]};
  };
  const auto turned = run({}, q, t);
  EXPECT_LT(turned[1], -0.05);  // turned right, towards the target
  const auto mirrored = run({}, qm, tm);
  EXPECT_NEAR(mirrored[1], -turned[1], 1e-9);
  EXPECT_NEAR(mirrored[0], turned[0], 1e-9);
  ControllerOptions off;
  off.reach_inward = 10;
  const auto stayed = run(off, q, t);
  EXPECT_EQ(stayed[0], 0.0);
  EXPECT_EQ(stayed[1], 0.0);
}

TEST(MobileController, ResidualErrorWithinReachNeverMovesTheBase) {
  // Targets within comfortable reach whose orientation the arms cannot reach (tool pointing
  // backwards at the hand's position): the pose error stays, and the base must stay too. The
  // same targets with the reach band switched off (every target "out of reach", so the base
  // takes a share of every error) make it creep: the check is not vacuous.
  ModelPtr m = load_model_xml(model_xml(""), "test");
  std::mt19937_64 rng(5);
  const std::vector<double> q = near_home(m.get(), rng, 0.0);
  HandTarget t[2];
  forward_targets(0.45, 0.25, 0.9, t);
  for (int h = 0; h < 2; ++h) {
    const double back[9] = {-1, 0, 0, 0, -1, 0, 0, 0, 1};  // rotated half a turn about z
    std::copy(back, back + 9, t[h].rot);
  }
  auto base_travel = [&](ControllerOptions o) {
    WholeBodyController c(m.get(), o);
    c.reset(q.data());
    c.set_targets(t[0], t[1]);
    double ctrl[kRobotJoints];
    for (int k = 0; k < 5000; ++k) c.update(0.002, ctrl);  // 10 s
    return std::hypot(c.q_des()[kBaseX] - q[kBaseX], c.q_des()[kBaseY] - q[kBaseY]) +
           std::abs(c.q_des()[kBaseYaw] - q[kBaseYaw]);
  };
  EXPECT_LT(base_travel({}), 1e-12);
  ControllerOptions always;
  always.reach_near = -1, always.reach_far = -1;  // every target counts as out of reach
  EXPECT_GT(base_travel(always), 0.05);
}

TEST(MobileController, MirroredFarTargetsGiveMirroredBaseMotion) {
  // The equivariance test above with the base engaged (targets beyond the arms' reach).
  ModelPtr m = load_model_xml(model_xml(""), "test");
  std::mt19937_64 rng(8);
  const eq::SignedPerm rho = robot_joint_reflection();
  double worst = 0, moved = 0;
  for (int trial = 0; trial < 3; ++trial) {
    MirroredPair pair = mirrored_pair(m.get(), rng);
    const std::vector<double>& q = pair.q;
    WholeBodyController &a = *pair.a, &b = *pair.b;
    HandTarget t[2], tm[2];
    forward_targets(1.0, 0.1, 0.85, t);
    t[1].pos[1] = -0.45;
    for (int h = 0; h < 2; ++h) {
      tm[1 - h] = t[h];
      tm[1 - h].pos[1] = -t[h].pos[1];
    }
    a.set_targets(t[0], t[1]);
    b.set_targets(tm[0], tm[1]);
    double ca[kRobotJoints], cb[kRobotJoints], cm[kRobotJoints];
    for (int k = 0; k < 1000; ++k) {
      a.update(0.002, ca);
      b.update(0.002, cb);
    }
    rho.apply(ca, cm);
    for (int i = 0; i < kRobotJoints; ++i) worst = std::max(worst, std::abs(cm[i] - cb[i]));
    moved = std::max(moved, std::abs(ca[kBaseX] - q[kBaseX]));
  }
  EXPECT_LT(worst, 1e-10);
  EXPECT_GT(moved, 0.1);
}

}  // namespace
}  // namespace symflow::sims::mobile
