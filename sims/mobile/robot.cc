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
std::string link_inertial(double len, double r, double m) {
  const double ixx = 0.5 * m * r * r;
  const double iyy = m * (len * len / 12.0 + r * r / 4.0);
  return "<inertial pos=\"" + vec3(0.5 * len, 0, 0) + "\" mass=\"" + num(m) + "\" diaginertia=\"" +
         vec3(ixx, iyy, iyy) + "\"/>";
}

std::string hinge(const std::string& name, double ax, double ay, double az, double lo, double hi,
                  double damping) {
  return "<joint name=\"" + name + "\" type=\"hinge\" axis=\"" + vec3(ax, ay, az) +
         "\" limited=\"true\" range=\"" + num(lo) + " " + num(hi) + "\" damping=\"" + num(damping) +
         "\" armature=\"0.05\"/>";
}

// One arm: s = +1 for the left arm, -1 for the right. Offsets along the link x axis are the
// TIAGo link lengths 0.125, 0.0895, 0.222, 0.162, 0.15, 0.077 (m).
std::string arm_xml(int s) {
  const std::string p = s > 0 ? "l_" : "r_";
  const std::string rgba = s > 0 ? "0.25 0.45 0.85 1" : "0.85 0.35 0.25 1";
  const double len[7] = {0.125, 0.0895, 0.222, 0.162, 0.15, 0.077, 0.0};
  const double rad[7] = {0.045, 0.04, 0.04, 0.035, 0.022, 0.022, 0.022};
  const double mass[7] = {1.2, 1.0, 1.2, 0.8, 0.6, 0.4, 0.4};
  const double damp[7] = {15, 15, 10, 10, 3, 3, 3};
  // Axis of joint k in the left arm: z, y, x, y, x, y, x. Right arm: -M a.
  const char axis[7] = {'z', 'y', 'x', 'y', 'x', 'y', 'x'};
  std::string out;
  // Shoulder in the torso frame.
  out += "<body name=\"" + p + "link1\" pos=\"" + vec3(0.05, s * kShoulderY, 0.6) + "\">";
  for (int k = 0; k < 7; ++k) {
    if (k > 0)
      out += "<body name=\"" + p + "link" + std::to_string(k + 1) + "\" pos=\"" +
             vec3(len[k - 1], 0, 0) + "\">";
    double ax = 0, ay = 0, az = 0;
    if (axis[k] == 'x') ax = s;
    if (axis[k] == 'y') ay = 1;
    if (axis[k] == 'z') az = s;
    out += hinge(p + "j" + std::to_string(k + 1), ax, ay, az, kArmLo[k], kArmHi[k], damp[k]);
    if (k < 6) {
      out += link_inertial(len[k], rad[k], mass[k]);
      out += "<geom type=\"capsule\" fromto=\"0 0 0 " + vec3(len[k], 0, 0) + "\" size=\"" +
             num(rad[k]) + "\" rgba=\"" + rgba + "\" class=\"robot\"/>";
    } else {
      // Wrist and palm; the fingers slide along the tool y axis; the tool centre sits between
      // them at mid finger length, 0.085 m ahead of the last joint.
      out += "<inertial pos=\"0.03 0 0\" mass=\"" + num(mass[k]) +
             "\" diaginertia=\"0.0004 0.0003 0.0003\"/>";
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
    }
  }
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
  out += "<body name=\"torso\" pos=\"-0.05 0 0.35\">";
  out += "<joint name=\"lift\" type=\"slide\" axis=\"0 0 1\" limited=\"true\" range=\"0 " +
         num(kLiftMax) + "\" damping=\"300\"/>";
  out += "<inertial pos=\"0 0 0.3\" mass=\"12\" diaginertia=\"0.45 0.4 0.15\"/>";
  out +=
      "<geom type=\"box\" pos=\"0 0 0.3\" size=\"0.1 0.14 0.3\" rgba=\"0.8 0.8 0.8 1\" "
      "class=\"robot\"/>";
  out +=
      "<geom type=\"sphere\" pos=\"0.02 0 0.72\" size=\"0.1\" rgba=\"0.8 0.8 0.8 1\" "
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
