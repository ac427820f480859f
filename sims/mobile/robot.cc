// MJCF generation of the bimanual mobile manipulator and its joint-space reflection.
#include "sims/mobile/robot.h"

#include <cmath>
#include <cstdio>
#include <cstring>
#include <stdexcept>

namespace symflow::sims::mobile {
namespace {

// Shortest round-trip text of a double: the XML carries exactly the numbers we mean, so the
// mirrored half differs from the left half only by the signs we put there.
std::string num(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}
std::string vec3(double x, double y, double z) { return num(x) + " " + num(y) + " " + num(z); }

// Explicit inertial of a capsule-like link along +x of length len, radius r, mass m: the
// compiler then never diagonalises a sum of geom inertias (whose eigenvector signs could break
// the exact mirror image).
std::string hinge(const std::string& name, double ax, double ay, double az, double lo, double hi,
                  double damping) {
  return "<joint name=\"" + name + "\" type=\"hinge\" axis=\"" + vec3(ax, ay, az) +
         "\" limited=\"true\" range=\"" + num(lo) + " " + num(hi) + "\" damping=\"" + num(damping) +
         "\" armature=\"0.05\"/>";
}

// One link of the left arm as published (MuJoCo Menagerie pal_tiago_dual/tiago_dual.xml, arm
// left 1..7): the body's frame in its parent's (position, quaternion w x y z; the joint turns
// about the body's z axis), its centre of mass and principal inertia in the body frame, its mass.
struct ArmLink {
  double pos[3], quat[4], ipos[3], inertia[3], mass;
};
constexpr ArmLink kLeftArm[7] = {
    // arm_1 in the torso lift link: the shoulder, 0.19 m to the side and 0.171 m down.
    {{0.02556, 0.19, -0.171}, {0, 1, 1, 0}, {0.061191, -0.022397, 0.012835},
     {0.00510233, 0.00510233, 0.00510233}, 1.56343},
    {{0.125, -0.0195, 0.031}, {1, 1, 0, 0}, {0.030432, 0.000229, 0.005942},
     {0.00437039, 0.00432895, 0.00178367}, 1.8004},
    {{0.0895, 0, -0.0015}, {0.5, 0.5, 0.5, 0.5}, {0.007418, -0.004361, 0.134194},
     {0.0199798, 0.0197147, 0.00264646}, 1.8},
    {{-0.02, -0.027, 0.222}, {0.5, 0.5, -0.5, 0.5}, {0.095658, -0.014666, -0.018133},
     {0.002040, 0.008424, 0.008686}, 1.4327},
    {{0.162, -0.02, -0.027}, {1, 0, -1, 0}, {0.001078, -0.000151, 0.077173},
     {0.00614362, 0.00564, 0.001797}, 1.65582},
    {{0, 0, -0.15}, {0.5, -0.5, -0.5, -0.5}, {-0.000153, -0.003122, 0.000183},
     {0.000215, 0.000174828, 0.000169172}, 0.370063},
    // arm_7 (wrist and gripper body together, as published).
    {{0, 0, 0}, {0.5, 0.5, 0.5, 0.5}, {0.000156301, 0.000155213, -0.07437},
     {0.00313273, 0.00277743, 0.000778245}, 1.13701},
};
// The gripper's frame in arm_7 (published: 0.076575 m along -z). Our hand frame sits there with
// its x axis (the approach) along arm_7's -z and its y axis (the fingers' travel) along the
// published fingers' slide axis, arm_7's -y: the half turn about (1, 0, -1) / sqrt(2).
constexpr double kGripperPos[3] = {0, 0, -0.076575};
constexpr double kHandQuat[4] = {0, 1, 0, -1};
// Collision capsule radius of each link (ours: the published meshes are not used).
constexpr double kLinkRadius[7] = {0.05, 0.045, 0.04, 0.04, 0.035, 0.03, 0.03};
constexpr double kLinkDamping[7] = {15, 15, 10, 10, 3, 3, 3};

// Mirror images for side s (+1 left, -1 right): a position or a polar vector (x, s y, z); a
// quaternion (w, s x, y, s z) (the frame M R M); a hinge axis -M a of the left's z axis.
std::string side_pos(const double* p, int s) { return vec3(p[0], s * p[1], p[2]); }
std::string side_quat(const double* q, int s) {
  return num(q[0]) + " " + num(s * q[1]) + " " + num(q[2]) + " " + num(s * q[3]);
}

// The hand in its own frame (x approach, y the fingers' travel): palm, two fingers sliding
// along y, and the tool centre between them at mid finger length, 0.085 m ahead of the frame.
std::string hand_xml(int s, const std::string& p) {
  std::string out;
  out += "<body name=\"" + p + "hand\" pos=\"" + side_pos(kGripperPos, s) + "\" quat=\"" +
         side_quat(kHandQuat, s) + "\">";
  out += "<inertial pos=\"0.03 0 0\" mass=\"0.05\" diaginertia=\"2e-5 2e-5 2e-5\"/>";
  out +=
      "<geom type=\"box\" pos=\"0.03 0 0\" size=\"0.02 0.024 0.025\" rgba=\"0.3 0.3 0.3 1\" "
      "class=\"finger\"/>";
  for (int f = 0; f < 2; ++f) {
    const int side = (f == 0 ? 1 : -1) * s;  // finger a on the outer (+y left) side
    out += "<body name=\"" + p + (f == 0 ? "fa" : "fb") + "\" pos=\"" +
           vec3(0.085, side * kFingerHalfThick, 0) + "\">";
    out += "<joint name=\"" + p + (f == 0 ? "fa" : "fb") + "\" type=\"slide\" axis=\"" +
           vec3(0, side, 0) + "\" limited=\"true\" range=\"0 " + num(kFingerMax) +
           "\" damping=\"3\" armature=\"0.01\"/>";
    out += "<inertial pos=\"0 0 0\" mass=\"0.05\" diaginertia=\"1e-5 1e-5 1e-5\"/>";
    out += "<geom type=\"box\" size=\"" +
           vec3(kFingertipAhead, kFingerHalfThick, kFingerHalfWidth) +
           "\" rgba=\"0.15 0.15 0.15 1\" class=\"finger\"/>";
    out += "</body>";
  }
  out += "<site name=\"" + p + "tcp\" pos=\"0.085 0 0\" size=\"0.012\" rgba=\"1 1 0 0.6\"/>";
  out += "</body>";
  return out;
}

// One arm: s = +1 for the left arm, -1 for the right, which is the left's mirror image (not
// the published right arm, whose offsets, ranges and masses differ slightly from the left's).
// Each link's capsule runs from its joint to the next joint (the published meshes are not used).
std::string arm_xml(int s) {
  const std::string p = s > 0 ? "l_" : "r_";
  const std::string rgba = s > 0 ? "0.25 0.45 0.85 1" : "0.85 0.35 0.25 1";
  std::string out;
  for (int k = 0; k < 7; ++k) {
    const ArmLink& L = kLeftArm[k];
    out += "<body name=\"" + p + "link" + std::to_string(k + 1) + "\" pos=\"" +
           side_pos(L.pos, s) + "\" quat=\"" + side_quat(L.quat, s) + "\">";
    out += hinge(p + "j" + std::to_string(k + 1), 0, 0, s, kArmLo[k], kArmHi[k], kLinkDamping[k]);
    out += "<inertial pos=\"" + side_pos(L.ipos, s) + "\" mass=\"" + num(L.mass) +
           "\" diaginertia=\"" + vec3(L.inertia[0], L.inertia[1], L.inertia[2]) + "\"/>";
    const double* next = k < 6 ? kLeftArm[k + 1].pos : kGripperPos;
    const bool point = next[0] == 0 && next[1] == 0 && next[2] == 0;
    if (point)
      out += "<geom type=\"sphere\" size=\"" + num(kLinkRadius[k]) + "\" rgba=\"" + rgba +
             "\" class=\"robot\"/>";
    else
      out += "<geom type=\"capsule\" fromto=\"0 0 0 " + side_pos(next, s) + "\" size=\"" +
             num(kLinkRadius[k]) + "\" rgba=\"" + rgba + "\" class=\"robot\"/>";
  }
  out += hand_xml(s, p);
  for (int k = 0; k < 7; ++k) out += "</body>";
  return out;
}

}  // namespace

std::string robot_body_xml() {
  std::string out;
  out += "<body name=\"base\" pos=\"0 0 0\">";
  out += "<joint name=\"base_x\" type=\"slide\" axis=\"1 0 0\" damping=\"400\"/>";
  out += "<joint name=\"base_y\" type=\"slide\" axis=\"0 1 0\" damping=\"400\"/>";
  out += "<joint name=\"base_yaw\" type=\"hinge\" axis=\"0 0 1\" damping=\"100\"/>";
  out += "<inertial pos=\"0 0 0.2\" mass=\"40\" diaginertia=\"1.0 1.0 1.46\"/>";
  // The base floats 5 cm above the floor: it has no vertical degree of freedom, so no floor
  // contact is needed (or wanted: the drive is modelled by the controller, see controller.h).
  out += "<geom type=\"cylinder\" pos=\"0 0 0.2\" size=\"" + num(kBaseRadius) +
         " 0.15\" rgba=\"0.35 0.35 0.4 1\" class=\"robot\"/>";
  // The torso's fixed column (published box 0.18 x 0.2 x 0.55 m, 6.2 cm behind the base centre).
  out +=
      "<geom type=\"box\" pos=\"-0.062 0 0.5462\" size=\"0.09 0.1 0.275\" "
      "rgba=\"0.8 0.8 0.8 1\" class=\"robot\"/>";
  // The torso lift link as published: 0.8662 m above the base at lift 0, travel 0..0.35 m; the
  // shoulders hang 0.171 m below it. A box around the shoulder block and a sphere for the head.
  out += "<body name=\"torso\" pos=\"-0.062 0 0.8662\">";
  out += "<joint name=\"lift\" type=\"slide\" axis=\"0 0 1\" limited=\"true\" range=\"0 " +
         num(kLiftMax) + "\" damping=\"300\"/>";
  out += "<inertial pos=\"0.04 0 -0.19\" mass=\"7.338946\" diaginertia=\"0.229 0.245 0.092\"/>";
  out +=
      "<geom type=\"box\" pos=\"0.02 0 -0.12\" size=\"0.1 0.14 0.12\" rgba=\"0.8 0.8 0.8 1\" "
      "class=\"robot\"/>";
  out +=
      "<geom type=\"sphere\" pos=\"0.16 0 0.12\" size=\"0.1\" rgba=\"0.8 0.8 0.8 1\" "
      "class=\"robot\"/>";
  out += arm_xml(+1);
  out += arm_xml(-1);
  out += "</body></body>";
  return out;
}

std::string robot_actuator_xml() {
  std::string out;
  auto pos = [&](const std::string& joint, double kp, const std::string& range) {
    out += "<position name=\"a_" + joint + "\" joint=\"" + joint + "\" kp=\"" + num(kp) + "\"";
    if (!range.empty()) out += " ctrllimited=\"true\" ctrlrange=\"" + range + "\"";
    out += "/>";
  };
  pos("base_x", 4000, "");
  pos("base_y", 4000, "");
  pos("base_yaw", 1500, "");
  pos("lift", 6000, "0 " + num(kLiftMax));
  // Arm gains of the published TIAGo++ position-controlled model (N m / rad).
  const double kp_arm[7] = {250, 1500, 600, 1000, 80, 80, 80};
  for (const char* p : {"l_", "r_"}) {
    for (int k = 0; k < 7; ++k)
      pos(std::string(p) + "j" + std::to_string(k + 1), kp_arm[k],
          num(kArmLo[k]) + " " + num(kArmHi[k]));
    pos(std::string(p) + "fa", 500, "0 " + num(kFingerMax));
    pos(std::string(p) + "fb", 500, "0 " + num(kFingerMax));
  }
  return out;
}

std::string model_xml(const std::string& world_extra) {
  std::string out;
  out += "<mujoco model=\"symflow_bimanual_mobile\">";
  out += "<compiler angle=\"radian\" inertiafromgeom=\"auto\"/>";
  out += "<option timestep=\"" + num(kTimestep) +
         "\" integrator=\"Euler\" solver=\"Newton\" cone=\"elliptic\" impratio=\"10\" "
         "tolerance=\"1e-10\" iterations=\"100\"/>";
  out += "<size njmax=\"1500\" nconmax=\"300\"/>";
  out += "<visual><global offwidth=\"1280\" offheight=\"960\"/></visual>";
  // Robot geoms collide with the world and the objects but never with each other
  // (contype 1 / conaffinity 0 against contype 1 / conaffinity 0).
  out +=
      "<default><geom friction=\"1 0.005 0.0001\" condim=\"3\"/>"
      "<default class=\"robot\"><geom contype=\"1\" conaffinity=\"0\"/></default>"
      "<default class=\"finger\"><geom contype=\"1\" conaffinity=\"0\" condim=\"4\" "
      "friction=\"1.2 0.03 0.0001\"/></default></default>";
  out += "<worldbody>";
  out += "<light pos=\"0 0 3\" dir=\"0 0 -1\" directional=\"true\" diffuse=\"0.7 0.7 0.7\"/>";
  out += "<light pos=\"1.5 0 2\" dir=\"-0.6 0 -0.8\" diffuse=\"0.3 0.3 0.3\"/>";
  out += "<geom name=\"floor\" type=\"plane\" size=\"6 6 0.1\" rgba=\"0.75 0.75 0.7 1\"/>";
  out += robot_body_xml();
  out += world_extra;
  out += "</worldbody><actuator>";
  out += robot_actuator_xml();
  out += "</actuator></mujoco>";
  return out;
}

ModelPtr load_model_xml(const std::string& xml, const std::string& what) {
  // mjVFS holds 2000 file names of 1000 chars: heap, not stack.
  auto vfs = std::make_unique<mjVFS>();
  mj_defaultVFS(vfs.get());
  const char* fname = "model.xml";
  if (mj_makeEmptyFileVFS(vfs.get(), fname, static_cast<int>(xml.size())) != 0)
    throw std::runtime_error(what + ": could not create an in-memory MJCF file");
  const int idx = mj_findFileVFS(vfs.get(), fname);
  std::memcpy(vfs->filedata[idx], xml.data(), xml.size());
  char err[1000] = "";
  mjModel* m = mj_loadXML(fname, vfs.get(), err, sizeof err);
  mj_deleteVFS(vfs.get());
  if (!m) throw std::runtime_error(what + ": MuJoCo rejected the generated MJCF: " + err);
  return ModelPtr(m);
}

eq::SignedPerm robot_joint_reflection() {
  eq::SignedPerm p = eq::SignedPerm::identity(kRobotJoints);
  p.sign[kBaseY] = -1;
  p.sign[kBaseYaw] = -1;
  for (int k = 0; k < 9; ++k) {
    p.perm[kArmStart[0] + k] = kArmStart[1] + k;
    p.perm[kArmStart[1] + k] = kArmStart[0] + k;
  }
  return p;
}

void mirror_qpos(const mjModel* m, const double* qpos, double* out) {
  const eq::SignedPerm r = robot_joint_reflection();
  r.apply(qpos, out);
  for (int j = 0; j < m->njnt; ++j) {
    const int a = m->jnt_qposadr[j];
    if (a < kRobotJoints) continue;
    if (m->jnt_type[j] == mjJNT_FREE) {
      mirror_point(qpos + a, out + a);
      mirror_quat(qpos + a + 3, out + a + 3);
    } else if (m->jnt_type[j] == mjJNT_BALL) {
      mirror_quat(qpos + a, out + a);
    } else {
      out[a] = qpos[a];
    }
  }
}

void mirror_qvel(const mjModel* m, const double* qvel, double* out) {
  const eq::SignedPerm r = robot_joint_reflection();
  r.apply(qvel, out);
  for (int j = 0; j < m->njnt; ++j) {
    const int a = m->jnt_dofadr[j];
    if (a < kRobotJoints) continue;
    if (m->jnt_type[j] == mjJNT_FREE) {
      mirror_point(qvel + a, out + a);
      out[a + 3] = -qvel[a + 3], out[a + 4] = qvel[a + 4], out[a + 5] = -qvel[a + 5];
    } else if (m->jnt_type[j] == mjJNT_BALL) {
      out[a] = -qvel[a], out[a + 1] = qvel[a + 1], out[a + 2] = -qvel[a + 2];
    } else {
      out[a] = qvel[a];
    }
  }
}

void mirror_subtree_local(mjModel* m, int root) {
  auto below = [&](int b) {
    for (int p = m->body_parentid[b]; b != 0; b = p, p = m->body_parentid[b])
      if (p == root) return true;
    return false;
  };
  for (int b = 1; b < m->nbody; ++b) {
    if (b == root || !below(b)) continue;
    // Child body frames are given in their parent's frame, which is itself mirrored (or is
    // root's frame), so the local rule applies to every level.
    mirror_point(m->body_pos + 3 * b, m->body_pos + 3 * b);
    mirror_quat(m->body_quat + 4 * b, m->body_quat + 4 * b);
  }
  for (int b = 0; b < m->nbody; ++b) {
    if (b != root && !below(b)) continue;
    // Everything attached to a mirrored frame (or to root itself) is mirrored in that frame.
    mirror_point(m->body_ipos + 3 * b, m->body_ipos + 3 * b);
    mirror_quat(m->body_iquat + 4 * b, m->body_iquat + 4 * b);
  }
  for (int g = 0; g < m->ngeom; ++g) {
    const int b = m->geom_bodyid[g];
    if (b != root && !below(b)) continue;
    mirror_point(m->geom_pos + 3 * g, m->geom_pos + 3 * g);
    mirror_quat(m->geom_quat + 4 * g, m->geom_quat + 4 * g);
  }
  for (int s = 0; s < m->nsite; ++s) {
    const int b = m->site_bodyid[s];
    if (b != root && !below(b)) continue;
    mirror_point(m->site_pos + 3 * s, m->site_pos + 3 * s);
    mirror_quat(m->site_quat + 4 * s, m->site_quat + 4 * s);
  }
  for (int j = 0; j < m->njnt; ++j) {
    const int b = m->jnt_bodyid[j];
    if (b != root && !below(b)) continue;
    double* ax = m->jnt_axis + 3 * j;
    mirror_point(m->jnt_pos + 3 * j, m->jnt_pos + 3 * j);
    // A hinge axis is a pseudo-vector (-M a); a slide axis a true vector (M a).
    if (m->jnt_type[j] == mjJNT_HINGE)
      ax[0] = -ax[0], ax[2] = -ax[2];
    else if (m->jnt_type[j] == mjJNT_SLIDE)
      ax[1] = -ax[1];
  }
}

}  // namespace symflow::sims::mobile
