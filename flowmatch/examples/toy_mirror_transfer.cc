// Example experiment: zero-shot mirror transfer on the toy reaching task, end to end in C++.
//
//   1. collect 60 expert demonstrations in configuration e only (goal on the right),
//   2. train two policies on them: baseline and symaug (or any two methods),
//   3. evaluate both in e and in the mirrored configuration g_r (goal on the left).
//
// The baseline has never seen a goal on the left and fails in g_r; symaug learns the reflected
// demonstrations too and succeeds in both. Usage:
//   fm_example_toy_mirror [--smoke] [--out DIR] [--methods baseline,symaug]
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include "flowmatch/collect.h"
#include "flowmatch/evaluate.h"
#include "flowmatch/toy_env.h"
#include "flowmatch/trainer.h"

namespace fm = symflow::fm;
namespace sims = symflow::sims;

int main(int argc, char** argv) {
  bool smoke = false;
  std::string out = "toy_mirror_example";
  std::vector<std::string> methods = {"baseline", "symaug"};
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    if (a == "--smoke") {
      smoke = true;
    } else if (a == "--out" && i + 1 < argc) {
      out = argv[++i];
    } else if (a == "--methods" && i + 1 < argc) {
      methods.clear();
      std::stringstream ss(argv[++i]);
      for (std::string m; std::getline(ss, m, ',');) methods.push_back(m);
    } else {
      std::fprintf(stderr, "usage: %s [--smoke] [--out DIR] [--methods m1,m2]\n", argv[0]);
      return 2;
    }
  }
  try {
    std::filesystem::create_directories(out);
    // 1. Demonstrations from e only.
    fm::ToyReachEnv env;
    fm::CollectOptions co;
    co.episodes = smoke ? 20 : 60;
    co.seed = 0;
    co.configs = fm::ConfigSet::kE;
    const std::string data = out + "/demos_e.h5";
    fm::CollectResult cr = fm::collect_demos(env, fm::make_toy_expert, co, data);
    std::printf("collected %d episodes (%lld steps), expert success %.2f -> %s\n", cr.episodes,
                static_cast<long long>(cr.steps), cr.success_rate, data.c_str());

    // 2. Train each method with the same budget.
    std::printf("\n| method | e | g_r | total |\n| --- | --- | --- | --- |\n");
    for (const std::string& m : methods) {
      // What `symflow train --budget` and `symflow reproduce` train for this task: the
      // transformer pair (flowmatch.md, "The default networks").
      fm::TrainConfig tc = fm::TrainConfig::preset(smoke ? "smoke" : "quick", env.task());
      tc.method = fm::parse_method(m);
      tc.pred_horizon = 8;  // the toy episodes are short
      tc.action_horizon = 4;
      const std::string run = out + "/run_" + m;
      fm::TrainOptions to;
      to.resume = false;
      to.progress = false;
      fm::TrainResult tr = fm::train(tc, data, run, to);
      // 3. Evaluate in both configurations on seeds disjoint from the demonstrations'.
      fm::EvalOptions eo;
      eo.episodes = smoke ? 10 : 50;
      eo.config = sims::MirrorSide::kE;
      fm::EvalResult re = fm::evaluate(run, env, eo);
      eo.config = sims::MirrorSide::kGr;
      fm::EvalResult rg = fm::evaluate(run, env, eo);
      std::printf("| %s | %.2f +- %.2f | %.2f +- %.2f | %.2f |   (%lld steps, %.1f s)\n", m.c_str(),
                  re.success_rate, re.std_error, rg.success_rate, rg.std_error,
                  0.5 * (re.success_rate + rg.success_rate), static_cast<long long>(tr.steps),
                  tr.seconds);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
  return 0;
}
