// The real-robot analog: can_in_bowl with a static base, trained on the left arm (e) only and
// tested on e and on the mirrored right-arm task g_r. The paper: baseline 10/10 and 0/10;
// SymAug, EquivReg, EquivNet 10/10 and 10/10.
#include <cstdio>

#include "experiments/experiment.h"

namespace symflow::exp {

void run_can_in_bowl(const std::filesystem::path& out_dir, const Budget& budget,
                     const Sweep& sweep) {
  if (budget.select_tasks("can-in-bowl").empty()) return;
  Experiment x(out_dir, budget, "can_in_bowl", sweep);
  Table t = method_comparison(
      x, {{"can_in_bowl", "", fm::ConfigSet::kE, budget.demos, fm::Method::kBaseline, 0}},
      {"can_in_bowl (trained on e)"}, out_dir / "can_in_bowl",
      "Real-robot analog: can_in_bowl, trained on e (" + budget.name + " budget)");
  x.print("can_in_bowl (paper: baseline 1.0 / 0.0, others 1.0 / 1.0):\n" + t.markdown() + "\n");
}

}  // namespace symflow::exp
