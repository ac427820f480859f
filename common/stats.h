// Small statistics for evaluation tables: binomial intervals and paired tests on success flags.
//
// Example:
//   auto [lo, hi] = symflow::stats::wilson_interval(37, 50);          // 95 % interval of 37/50
//   symflow::stats::Paired p = symflow::stats::paired(success_e, success_gr);
//   double pval = symflow::stats::mcnemar_exact_p(p.only_a, p.only_b);  // e vs g_r, same episodes
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

namespace symflow::stats {

// Wilson score interval of a binomial proportion (successes out of n trials) at the normal
// quantile z (1.96: 95 %). n == 0 gives [0, 1]. Throws std::invalid_argument when successes is
// outside [0, n].
std::pair<double, double> wilson_interval(int successes, int n, double z = 1.959963984540054);

// Counts of a paired comparison of two success vectors of the same episodes.
struct Paired {
  int n = 0;         // pairs
  int both = 0;      // both succeed
  int only_a = 0;    // a succeeds, b fails
  int only_b = 0;    // b succeeds, a fails
  int neither = 0;   // both fail
  int agree() const { return both + neither; }
};
// Throws std::invalid_argument when the sizes differ.
Paired paired(const std::vector<uint8_t>& a, const std::vector<uint8_t>& b);

// Two-sided exact McNemar test: under H0 the discordant pairs split as Binomial(b + c, 1/2);
// p = min(1, 2 P[X <= min(b, c)]). b + c == 0 gives 1.
double mcnemar_exact_p(int b, int c);

// Two-sided Wilcoxon signed-rank test of paired values (a[i] against b[i], e.g. the scores of
// an episode and its mirror twin): the differences a - b, zeros dropped (Wilcoxon's rule),
// ranked by magnitude with average ranks for ties; the normal approximation of W+ with the tie
// correction of its variance and a continuity correction of 1/2. No non-zero difference gives 1.
// Throws std::invalid_argument when the sizes differ or a value is not finite.
double wilcoxon_signed_rank_p(const std::vector<double>& a, const std::vector<double>& b);

}  // namespace symflow::stats
