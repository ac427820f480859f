// Push-T: sample efficiency (demonstrations from e and g_r) and zero-shot transfer (from e
// only). For orientation: Diffusion Policy reports a state-based Push-T score of 0.91-0.95 from
// about 200 human demonstrations.
#include <cstdio>

#include "experiments/experiment.h"

namespace symflow::exp {

void run_pusht(const std::filesystem::path& out_dir, const Budget& budget,
               const Sweep& sweep) {
  if (budget.select_tasks("pusht").empty()) return;
  Experiment x(out_dir, budget, "pusht", sweep);
  Table eff = demo_sweep(
      x, "pusht", "", fm::ConfigSet::kBoth, budget.pusht.demo_counts,
      out_dir / "pusht_sample_efficiency",
      "Push-T sample efficiency (e and g_r demonstrations, " + budget.name + " budget)",
      /*with_score=*/true);
  x.print("Push-T sample efficiency:\n" + eff.markdown() + "\n");
  Table zs = method_comparison(
      x, {{"pusht", "", fm::ConfigSet::kE, budget.pusht.demos, fm::Method::kBaseline, 0}},
      {"pusht (trained on e)"}, out_dir / "pusht_zero_shot",
      "Push-T zero-shot mirror transfer (" + budget.name + " budget)", /*with_score=*/true);
  x.print("Push-T zero-shot:\n" + zs.markdown() + "\n");
}

}  // namespace symflow::exp
