// The one interface every simulated task sits behind (Push-T on Box2D, the bimanual mobile
// manipulator on MuJoCo). Modelled on MuJoCo's split: an Env owns its mutable simulator state;
// clone() gives an independent copy for another thread (parallel evaluation).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "equivariance/signed_perm.h"

namespace symflow::sims {

// The two configurations of every task, the sides of the mirror: the original `e` and its mirror
// image `g_r` (the paper calls them configurations; config_name, parse_config and the `config`
// fields keep that word).
enum class MirrorSide { kE, kGr };
inline const char* config_name(MirrorSide c) { return c == MirrorSide::kE ? "e" : "g_r"; }
MirrorSide parse_config(const std::string& s);  // "e" or "g_r"; throws std::invalid_argument otherwise

struct StepResult {
  double reward = 0.0;   // task reward after the step
  bool done = false;     // success reached or step limit hit
  bool success = false;  // the task's success test after the step
};

// An RGB image, rows top to bottom, 3 bytes a pixel.
struct Image {
  int width = 0, height = 0;
  std::vector<uint8_t> rgb;  // (height x width x 3)
};

class Env {
 public:
  virtual ~Env() = default;

  virtual std::string task() const = 0;     // "pusht", "reach", "box_lift", ...
  virtual std::string variant() const = 0;  // "default", "narrow", "wide", ...

  // Dimension names; their sizes are the observation and action dimensions.
  virtual const std::vector<std::string>& obs_names() const = 0;
  virtual const std::vector<std::string>& act_names() const = 0;
  int obs_dim() const { return static_cast<int>(obs_names().size()); }
  int act_dim() const { return static_cast<int>(act_names().size()); }

  // The reflection g_r acting on observations and on actions (linear, orthogonal).
  virtual eq::SignedPerm obs_reflection() const = 0;
  virtual eq::SignedPerm act_reflection() const = 0;

  // Starts an episode. For the same seed, the g_r episode starts in the exact mirror image of
  // the e episode's initial state.
  virtual void reset(uint64_t seed, MirrorSide config) = 0;
  virtual void observe(double* obs) const = 0;          // obs (obs_dim)
  virtual StepResult step(const double* action) = 0;   // action (act_dim); one control step
  virtual bool success() const = 0;
  virtual int steps() const = 0;       // control steps taken in this episode
  virtual int max_steps() const = 0;   // episode limit in control steps
  virtual double control_dt() const = 0;  // seconds per control step

  // Full simulator state: save, restore, and its mirror image under g_r.
  virtual std::vector<double> snapshot() const = 0;
  virtual void restore(const std::vector<double>& state) = 0;
  virtual std::vector<double> mirror_state(const std::vector<double>& state) const = 0;

  virtual std::unique_ptr<Env> clone() const = 0;
  virtual Image render(int width, int height) const = 0;

  // Named numbers about the current state for the analysis of failures, which an evaluation
  // reads at the end of every episode (fm::EvalResult::diagnostics), e.g. can_in_bowl's tilt of
  // the can. Distances and angles only, so that a mirror twin's values equal its e episode's.
  // Default: none.
  virtual std::vector<std::string> diagnostic_names() const { return {}; }
  virtual void diagnostics(double* /*out*/) const {}  // out (diagnostic_names().size())
};

// A scripted expert with privileged access to its task. reset() is called after Env::reset().
class Expert {
 public:
  virtual ~Expert() = default;
  virtual void reset(const Env& env, uint64_t seed) = 0;
  virtual void act(const Env& env, double* action) = 0;  // action (act_dim)
};

// Registry: "pusht", "reach", "box_lift", "cabinet_open", "can_in_bowl"; variant "" = default.
std::unique_ptr<Env> make_env(const std::string& task, const std::string& variant = "");
// `expert` names one of the task's scripted experts ("" = its default; Push-T: "feedback", the
// default, or "planner", the waypoint planner of earlier versions); another name throws.
std::unique_ptr<Expert> make_expert(const Env& env, const std::string& expert = "");
std::vector<std::string> task_names();

}  // namespace symflow::sims
