// Mobile-manipulation throughput: simulated env control steps per second per task (50 physics
// steps at 500 Hz + 50 whole-body IK solves each, scripted expert acting), next to raw mj_step
// on the same model, and the cost of one IK solve. With --frames DIR it also writes a PNG strip
// of an expert episode in e and in g_r for every task.
//
//   sims_mobile_bench [--episodes N] [--frames DIR]
#include <chrono>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "sims/mobile/tasks.h"
#include "sims/registry.h"
#include "sims/video.h"

using namespace symflow::sims;
using Clock = std::chrono::steady_clock;

static double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

int main(int argc, char** argv) {
  int episodes = 3;
  std::string frames;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--episodes") && i + 1 < argc) episodes = std::atoi(argv[++i]);
    if (!std::strcmp(argv[i], "--frames") && i + 1 < argc) frames = argv[++i];
  }
  const char* tasks[][2] = {{"box_lift", ""}, {"cabinet_open", ""}, {"cabinet_open", "wide"},
                            {"reach", ""},    {"reach", "wide"},    {"can_in_bowl", ""}};
  std::printf("%-22s %10s %12s %14s %12s %10s\n", "task", "success", "s/episode", "env steps/s",
              "mj_step/s", "IK us");
  for (const auto& tv : tasks) {
    auto env = make_env(tv[0], tv[1]);
    auto ex = make_expert(*env);
    auto* me = dynamic_cast<mobile::MobileEnv*>(env.get());
    int steps = 0, succ = 0;
    std::vector<double> a(20);
    const auto t0 = Clock::now();
    for (int e = 0; e < episodes; ++e) {
      env->reset(100 + e, e % 2 ? MirrorSide::kGr : MirrorSide::kE);
      ex->reset(*env, 100 + e);
      StepResult r;
      do {
        ex->act(*env, a.data());
        r = env->step(a.data());
        ++steps;
      } while (!r.done);
      succ += r.success;
    }
    const double t_env = seconds_since(t0);
    // Raw physics on the same model and state (mid-episode, holding position targets).
    env->reset(7, MirrorSide::kE);
    const int n_raw = 5000;
    const auto t1 = Clock::now();
    me->raw_physics_steps(n_raw);
    const double t_raw = seconds_since(t1);
    // One IK solve on a copy of the controller's model.
    mobile::WholeBodyController ctl(me->model());
    ctl.reset(me->data()->qpos);
    double act[20];
    env->observe(act);  // the current hand poses as targets (first 20 entries)
    const double base[3] = {0, 0, 0};
    ctl.set_action(act, base);
    double ctrl[mobile::kRobotJoints];
    const int n_ik = 20000;
    const auto t2 = Clock::now();
    for (int k = 0; k < n_ik; ++k) ctl.update(0.002, ctrl);
    const double t_ik = seconds_since(t2);
    std::printf("%-22s %5d/%-4d %12.3f %14.1f %12.0f %10.2f\n",
                (std::string(tv[0]) + (tv[1][0] ? std::string("/") + tv[1] : "")).c_str(), succ,
                episodes, t_env / episodes, steps / t_env, n_raw / t_raw, 1e6 * t_ik / n_ik);
    if (!frames.empty()) {
      for (MirrorSide c : {MirrorSide::kE, MirrorSide::kGr}) {
        env->reset(3, c);
        ex->reset(*env, 3);
        std::vector<Image> shots;
        StepResult r;
        do {
          if (env->steps() % 10 == 0) shots.push_back(env->render(320, 240));
          ex->act(*env, a.data());
          r = env->step(a.data());
        } while (!r.done);
        shots.push_back(env->render(320, 240));
        const std::string path = frames + "/" + tv[0] + (tv[1][0] ? std::string("_") + tv[1] : "") +
                                 "_" + config_name(c) + ".png";
        write_png(path, make_strip(shots, 8, 4));
        std::printf("  wrote %s\n", path.c_str());
      }
    }
  }
  return 0;
}
