// Data-parallel training (fm::Trainer over a dist::Comm), with the ranks as threads of this
// process (tests/support/thread_comm.h): the 2-rank loss curve follows the 1-rank one within
// float tolerance, two 2-rank runs are bit-identical, every rank holds the same parameters, a
// rank count that does not divide the batch is refused, and a run checkpointed under one rank
// count resumes under another. The same under mpirun: tests/mpi/mpi_test.cc.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "flowmatch/collect.h"
#include "flowmatch/toy_env.h"
#include "flowmatch/trainer.h"
#include "tests/support/scratch.h"
#include "tests/support/thread_comm.h"

namespace fm = symflow::fm;
namespace dist = symflow::dist;
using symflow::test::ThreadGroup;

namespace {

const fm::DemoDataset& toy_demos() {
  static const fm::DemoDataset ds = [] {
    fm::ToyReachEnv env;
    fm::CollectOptions o;
    o.episodes = 16;
    o.configs = fm::ConfigSet::kBoth;
    o.threads = 1;
    return fm::collect(env, fm::make_toy_expert, o);
  }();
  return ds;
}

fm::TrainConfig small_config(fm::Method m) {
  fm::TrainConfig c = fm::TrainConfig::preset("smoke");
  c.method = m;
  c.steps = 200;
  c.batch_size = 32;
  c.width = 32;
  c.threads = 1;
  c.val_fraction = 0;
  c.output = "clean";
  return c;
}

struct Curve {
  std::vector<double> loss;
  uint64_t hash = 0;
};

// `steps` steps of a trainer over `ranks` thread-ranks; rank 0's losses and parameter hash
// (every rank's hash is checked against it).
Curve run(const fm::TrainConfig& c, int ranks, int steps) {
  std::vector<Curve> per(static_cast<size_t>(ranks));
  ThreadGroup::run(ranks, [&](dist::Comm& comm) {
    fm::Trainer t(c, toy_demos(), comm);
    Curve& mine = per[size_t(comm.rank())];
    for (int s = 0; s < steps; ++s) mine.loss.push_back(t.step());
    mine.hash = t.parameter_hash();
  });
  for (int r = 1; r < ranks; ++r) {
    EXPECT_EQ(per[size_t(r)].hash, per[0].hash) << "rank " << r << " holds other parameters";
    EXPECT_EQ(per[size_t(r)].loss, per[0].loss) << "rank " << r << " saw another loss";
  }
  return per[0];
}

}  // namespace

TEST(DataParallel, TwoRanksFollowTheOneRankLossCurve) {
  for (fm::Method m : {fm::Method::kBaseline, fm::Method::kEquivReg, fm::Method::kSymAug}) {
    SCOPED_TRACE(fm::method_name(m));
    const fm::TrainConfig c = small_config(m);
    const Curve one = run(c, 1, c.steps), two = run(c, 2, c.steps);
    ASSERT_EQ(one.loss.size(), two.loss.size());
    double worst = 0;
    for (size_t s = 0; s < one.loss.size(); ++s) {
      const double rel = std::abs(two.loss[s] - one.loss[s]) / std::max(1e-3, one.loss[s]);
      worst = std::max(worst, rel);
      ASSERT_LT(rel, 1e-5) << "step " << s << ": 1 rank " << one.loss[s] << ", 2 ranks "
                           << two.loss[s];
    }
    // Not the same computation: the sums over the batch run in another order.
    EXPECT_NE(one.hash, two.hash);
    // Training did something: the loss fell.
    EXPECT_LT(one.loss.back(), 0.8 * one.loss.front());
    std::printf("%s: largest relative loss difference over %lld steps %.2e\n", fm::method_name(m),
                static_cast<long long>(c.steps), worst);
  }
}

TEST(DataParallel, TwoRankRunsAreBitIdentical) {
  const fm::TrainConfig c = small_config(fm::Method::kEquivReg);
  const Curve a = run(c, 2, 60), b = run(c, 2, 60);
  EXPECT_EQ(a.loss, b.loss);
  EXPECT_EQ(a.hash, b.hash);
}

TEST(DataParallel, OneRankGroupIsTheSerialTrainer) {
  const fm::TrainConfig c = small_config(fm::Method::kBaseline);
  fm::Trainer serial(c, toy_demos());
  std::vector<double> loss;
  for (int s = 0; s < 30; ++s) loss.push_back(serial.step());
  const Curve group = run(c, 1, 30);
  EXPECT_EQ(group.loss, loss);
  EXPECT_EQ(group.hash, serial.parameter_hash());
}

TEST(DataParallel, RankCountMustDivideTheBatch) {
  fm::TrainConfig c = small_config(fm::Method::kBaseline);
  c.batch_size = 32;
  try {
    ThreadGroup::run(3, [&](dist::Comm& comm) { fm::Trainer t(c, toy_demos(), comm); });
    FAIL() << "3 ranks were accepted for a batch of 32";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("batch_size 32"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("3 data-parallel ranks"), std::string::npos) << e.what();
  }
}

// Rank 0 alone writes the run folder; a checkpoint of a 2-rank run resumes under 2 ranks exactly
// and under 1 rank within float tolerance.
TEST(DataParallel, CheckpointResumesUnderAnyDividingRankCount) {
  const fm::TrainConfig c = small_config(fm::Method::kBaseline);
  fm::TrainOptions quiet;
  quiet.progress = false;
  const std::string whole = symflow::test::scratch_path("dp_whole"),
                    part = symflow::test::scratch_path("dp_part"),
                    mixed = symflow::test::scratch_path("dp_mixed");
  auto train_over = [&](int ranks, const std::string& dir, int64_t stop_after) {
    ThreadGroup::run(ranks, [&](dist::Comm& comm) {
      fm::TrainOptions o = quiet;
      o.comm = &comm;
      o.stop_after = stop_after;
      fm::train(c, toy_demos(), dir, o);
    });
  };
  train_over(2, whole, -1);
  train_over(2, part, 100);
  train_over(2, part, -1);
  train_over(2, mixed, 100);
  train_over(1, mixed, -1);
  auto read = [](const std::string& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
  };
  const std::string ckpt = "/checkpoint.safetensors";
  EXPECT_EQ(read(whole + ckpt), read(part + ckpt)) << "2-rank resume differs from the whole run";
  EXPECT_NE(read(whole + ckpt), read(mixed + ckpt));
  // The mixed run's losses follow the 2-rank run's.
  auto losses = [](const std::string& dir) {
    std::vector<double> v;
    std::ifstream in(dir + "/metrics.jsonl");
    std::string line;
    while (std::getline(in, line)) v.push_back(nlohmann::json::parse(line)["loss"].get<double>());
    return v;
  };
  const auto lw = losses(whole), lm = losses(mixed);
  ASSERT_EQ(lw.size(), lm.size());
  ASSERT_GE(lw.size(), 4u);
  for (size_t i = 0; i < lw.size(); ++i) EXPECT_NEAR(lm[i], lw[i], 1e-3 * lw[i]) << "record " << i;
  // Only rank 0 wrote: one record per log period, none doubled.
  EXPECT_EQ(lw.size(), size_t(c.steps / c.log_every));
}
