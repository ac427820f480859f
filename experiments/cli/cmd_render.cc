// `symflow render`: roll out a task's scripted expert, or with --policy a trained policy, and
// write PREFIX.gif (animated) and PREFIX.png (a strip of evenly spaced frames), both drawn with
// the same --size, --strip, --columns and --fps. Works for every task that draws itself through
// Env::render (Push-T and the mobile tasks).
#include <cmath>
#include <cstdio>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "experiments/cli/command.h"
#include "experiments/experiment.h"
#include "sims/env.h"
#include "sims/video.h"

namespace symflow::cli {
namespace {

struct RenderArgs {
  std::string task = "pusht";
  std::string variant;
  std::string config = "e";
  uint64_t seed = 0;
  std::string out;
  std::string policy;
  int size = 256;
  int strip = 8;
  int columns = 0;
  double fps = 10.0;
};

void run_render(const RenderArgs& a) {
  // Every option is checked before the rollout, so a bad one costs nothing and never leaves a
  // GIF without its PNG.
  if (a.size < 16 || a.size > 2048)
    throw std::invalid_argument("render --size " + std::to_string(a.size) +
                                ": expected 16..2048 pixels");
  if (a.strip < 1)
    throw std::invalid_argument("render --strip " + std::to_string(a.strip) +
                                ": expected at least 1 frame");
  if (a.columns < 0)
    throw std::invalid_argument("render --columns " + std::to_string(a.columns) +
                                ": expected 0 (one row) or more");
  if (!(a.fps > 0) || !std::isfinite(a.fps))
    throw std::invalid_argument("render --fps " + std::to_string(a.fps) +
                                ": expected a positive number of frames per second");
  if (a.out.empty()) throw std::invalid_argument("render --out: empty prefix");
  if (!a.policy.empty()) {
    // A trained policy: its run folder names the task and variant.
    const sims::MirrorSide cfg = sims::parse_config(a.config);
    // Every frame of the episode, drawn as the expert's are (the same --size, --strip, --columns
    // and --fps).
    exp::RenderOptions opt;
    opt.size = a.size;
    opt.max_frames = 10000;
    opt.strip = a.strip;
    opt.columns = a.columns;
    opt.fps = a.fps;
    const bool ok = exp::render_policy_rollout(a.policy, cfg, a.seed, a.out, opt);
    std::printf("policy %s config %s seed %llu: %s -> %s.gif, %s.png\n", a.policy.c_str(),
                sims::config_name(cfg), static_cast<unsigned long long>(a.seed),
                ok ? "success" : "no success", a.out.c_str(), a.out.c_str());
    return;
  }
  const sims::MirrorSide cfg = sims::parse_config(a.config);
  auto env = sims::make_env(a.task, a.variant);
  env->reset(a.seed, cfg);
  auto expert = sims::make_expert(*env);
  expert->reset(*env, a.seed);
  std::vector<sims::Image> frames;
  frames.push_back(env->render(a.size, a.size));
  std::vector<double> action(env->act_dim());
  sims::StepResult r;
  do {
    expert->act(*env, action.data());
    r = env->step(action.data());
    frames.push_back(env->render(a.size, a.size));
  } while (!r.done);
  sims::write_gif(a.out + ".gif", frames, a.fps);
  sims::write_png(a.out + ".png", sims::make_strip(frames, a.strip, a.columns));
  std::printf("%s (%s) config %s seed %llu: %d steps, %s, reward %.3f -> %s.gif, %s.png\n",
              env->task().c_str(), env->variant().c_str(), sims::config_name(cfg),
              static_cast<unsigned long long>(a.seed), env->steps(),
              r.success ? "success" : "no success", r.reward, a.out.c_str(), a.out.c_str());
}

Register reg("render", [](CLI::App& app) {
  auto args = std::make_shared<RenderArgs>();
  auto* cmd = app.add_subcommand("render", "Render an expert episode to PREFIX.gif and PREFIX.png");
  cmd->add_option("--task", args->task,
                  "Task name (pusht, reach, box_lift, ...); ignored with --policy");
  cmd->add_option("--variant", args->variant, "Task variant (default: the task's default)");
  cmd->add_option("--config", args->config, "Configuration: e or g_r")->capture_default_str();
  cmd->add_option("--seed", args->seed, "Episode seed")->capture_default_str();
  cmd->add_option("--out", args->out, "Output prefix: writes PREFIX.gif and PREFIX.png")
      ->required();
  cmd->add_option("--policy", args->policy,
                  "Run folder of a trained policy: render it instead of the expert");
  cmd->add_option("--size", args->size, "Frame width and height in pixels")->capture_default_str();
  cmd->add_option("--strip", args->strip, "Frames in the PNG strip")->capture_default_str();
  cmd->add_option("--columns", args->columns, "Strip frames per row (0: one row)")
      ->capture_default_str();
  cmd->add_option("--fps", args->fps, "GIF frames per second")->capture_default_str();
  cmd->callback([args] { run_render(*args); });
});

}  // namespace
}  // namespace symflow::cli
