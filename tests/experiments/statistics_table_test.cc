// exp::statistics_table on hand-made cells: the paired tests pair the right episodes, against
// the right reference method, and say "-" where no pairing exists.
#include <gtest/gtest.h>

#include <map>
#include <string>
#include <vector>

#include "experiments/experiment.h"

using namespace symflow;
using namespace symflow::exp;

namespace {

fm::EvalResult eval_of(const std::vector<uint8_t>& success) {
  fm::EvalResult r;
  r.episodes = int(success.size());
  r.success = success;
  for (uint8_t s : success) {
    r.successes += s;
    r.score.push_back(s);
    r.steps.push_back(10);
  }
  r.success_rate = double(r.successes) / double(r.episodes);
  r.mean_score = r.success_rate;
  return r;
}

CellResult cell(uint64_t seed, const std::vector<uint8_t>& e, const std::vector<uint8_t>& gr) {
  CellResult c;
  c.spec.seed = seed;
  c.e = eval_of(e);
  c.gr = eval_of(gr);
  c.twins.tolerance = 1e-3;
  for (size_t i = 0; i < e.size(); ++i) {
    c.twins.outcomes_agree += e[i] == gr[i];
    c.twins.diverged_at.push_back(e[i] == gr[i] ? -1 : 3);
    c.twins.trajectories_agree += e[i] == gr[i];
    c.twins.obs_deviation.push_back(e[i] == gr[i] ? 0.0 : 1.0);
  }
  return c;
}

// The table's rows by "data/method", each a map header -> cell.
std::map<std::string, std::map<std::string, std::string>> rows_of(const Table& t) {
  std::map<std::string, std::map<std::string, std::string>> out;
  for (const auto& row : t.rows) {
    std::map<std::string, std::string> m;
    for (size_t i = 0; i < t.header.size(); ++i) m[t.header[i]] = row.at(i);
    out[row.at(0) + "/" + row.at(1)] = m;
  }
  return out;
}

const char* kVsBaselineE = "vs baseline in e: method only / baseline only, p";
const char* kVsBaselineGr = "vs baseline in g_r: method only / baseline only, p";
const char* kVsSymaugE = "vs symaug in e: method only / symaug only, p";
const char* kVsSymaugGr = "vs symaug in g_r: method only / symaug only, p";

}  // namespace

TEST(StatisticsTable, PairsEveryMethodWithTheBaselineAndWithSymaugEpisodeForEpisode) {
  // Two seeds of four episodes. Pooled over the seeds (seed 0 first):
  //   baseline e 1000 0000, g_r 0000 0000
  //   symaug   e 1100 1000, g_r 1100 1100
  //   equivnet e 1111 1110, g_r 1111 1110
  std::vector<StatGroup> groups = {
      {"reach 10",
       "baseline",
       {cell(0, {1, 0, 0, 0}, {0, 0, 0, 0}), cell(1, {0, 0, 0, 0}, {0, 0, 0, 0})}},
      {"reach 10",
       "symaug",
       {cell(0, {1, 1, 0, 0}, {1, 1, 0, 0}), cell(1, {1, 0, 0, 0}, {1, 1, 0, 0})}},
      {"reach 10",
       "equivnet",
       {cell(0, {1, 1, 1, 1}, {1, 1, 1, 1}), cell(1, {1, 1, 1, 0}, {1, 1, 1, 0})}},
  };
  auto r = rows_of(statistics_table(groups));
  ASSERT_EQ(r.size(), 3u);
  // A method is not compared with itself.
  EXPECT_EQ(r["reach 10/baseline"][kVsBaselineE], "-");
  EXPECT_EQ(r["reach 10/symaug"][kVsSymaugE], "-");
  EXPECT_EQ(r["reach 10/symaug"][kVsSymaugGr], "-");
  // symaug against the baseline: e 2 / 0 (exact p = 2 x 1/4 = 0.5), g_r 4 / 0 (p = 2/16).
  EXPECT_EQ(r["reach 10/symaug"][kVsBaselineE], "2 / 0, p = 0.5000");
  EXPECT_EQ(r["reach 10/symaug"][kVsBaselineGr], "4 / 0, p = 0.1250");
  // equivnet against symaug: e 4 / 0 (episodes 2, 3 of seed 0; 1, 2 of seed 1), g_r 3 / 0.
  EXPECT_EQ(r["reach 10/equivnet"][kVsSymaugE], "4 / 0, p = 0.1250");
  EXPECT_EQ(r["reach 10/equivnet"][kVsSymaugGr], "3 / 0, p = 0.2500");
  EXPECT_EQ(r["reach 10/equivnet"][kVsBaselineGr], "7 / 0, p = 0.0156");
  // The baseline against symaug is the mirror of symaug against the baseline.
  EXPECT_EQ(r["reach 10/baseline"][kVsSymaugE], "0 / 2, p = 0.5000");
  EXPECT_EQ(r["reach 10/symaug"]["e vs g_r: e only / g_r only, McNemar p"], "0 / 1, p = 1.0000");
  EXPECT_EQ(r["reach 10/equivnet"]["twins: outcomes agree"], "8/8");
}

TEST(StatisticsTable, SaysDashWhereTheReferenceIsMissingOrOnOtherSeeds) {
  const std::vector<uint8_t> s = {1, 0, 1, 0};
  std::vector<StatGroup> groups = {
      // No symaug of this data: its vs symaug columns are "-", its vs baseline are not.
      {"reach 20", "baseline", {cell(0, s, s)}},
      {"reach 20", "equivnet", {cell(0, s, s)}},
      // The reference trained on another seed: its episodes are other episodes.
      {"reach 50", "symaug", {cell(1, s, s)}},
      {"reach 50", "equivreg", {cell(0, s, s)}},
      // A placeholder reference (another rank's cell, no episodes) pairs with nothing.
      {"reach 100", "baseline", {CellResult{}}},
      {"reach 100", "equivnet", {cell(0, s, s)}},
  };
  auto r = rows_of(statistics_table(groups));
  EXPECT_EQ(r.count("reach 100/baseline"), 0u);  // placeholders get no row
  EXPECT_EQ(r["reach 20/equivnet"][kVsBaselineE], "0 / 0, p = 1.0000");
  EXPECT_EQ(r["reach 20/equivnet"][kVsSymaugE], "-");
  EXPECT_EQ(r["reach 50/equivreg"][kVsSymaugE], "-");
  EXPECT_EQ(r["reach 50/equivreg"][kVsSymaugGr], "-");
  EXPECT_EQ(r["reach 100/equivnet"][kVsBaselineE], "-");
  EXPECT_EQ(r["reach 100/equivnet"][kVsBaselineGr], "-");
}
