// Sample efficiency in the shared-data regime: demonstrations from both e and g_r, success
// against the number of demonstrations for every task. The paper reports about a 2x gain of the
// symmetry-informed methods over the baseline.
#include <cstdio>

#include "experiments/experiment.h"

namespace symflow::exp {

void run_sample_efficiency(const std::filesystem::path& out_dir, const Budget& budget,
                           const Sweep& sweep) {
  const std::vector<std::string> tasks = budget.select_tasks("sample-efficiency");
  if (tasks.empty()) return;
  Experiment x(out_dir, budget, "sample_efficiency", sweep);
  for (const std::string& task : tasks) {
    Table t = demo_sweep(x, task, "", fm::ConfigSet::kBoth, budget.demo_counts,
                         out_dir / ("sample_efficiency_" + task),
                         "Sample efficiency, " + task + " (demonstrations from e and g_r, " +
                             budget.name + " budget)");
    x.print("Sample efficiency, " + task + ":\n" + t.markdown() + "\n");
  }
}

}  // namespace symflow::exp
