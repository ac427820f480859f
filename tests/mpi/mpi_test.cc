// `symflow` under mpirun, as a user runs it (the binary and mpirun come in as SYMFLOW_BIN and
// SYMFLOW_MPIEXEC):
//  - the smoke Table I over 2 ranks writes the files of the serial run, byte for byte apart from
//    timings (tables, figures, configs, checkpoints, renders, demonstrations, logs);
//  - a rank killed mid-sweep ends the job with an error, and the same command resumes from the
//    cells already done and writes the serial run's table;
//  - a failing cell is named with its error and run again by the next run of the command;
//  - the sweep's work counter hands out each value once, and progresses while its owner rank
//    computes (counter_check.cc);
//  - `mpirun -np 1 symflow train` is the serial trainer bit for bit; 2 ranks follow its loss
//    curve within float tolerance over 200 steps and two 2-rank runs are bit-identical; a rank
//    count that does not divide the batch is refused with a message naming it.
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "tests/support/scratch.h"

namespace fs = std::filesystem;

namespace {

const std::string kBin = SYMFLOW_BIN;
// Open MPI: 2 ranks on a machine with fewer slots need --oversubscribe.
const std::string kMpirun = std::string(SYMFLOW_MPIEXEC) + " --oversubscribe";

// Open MPI refuses to start as root unless told that this is meant (CI containers run as root).
const bool kEnvReady = [] {
  if (::geteuid() == 0) {
    ::setenv("OMPI_ALLOW_RUN_AS_ROOT", "1", 0);
    ::setenv("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1", 0);
  }
  ::setenv("OMP_WAIT_POLICY", "passive", 0);
  return true;
}();

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// Runs a shell command with its output in `log`; returns its exit status.
int sh(const std::string& cmd, const fs::path& log) {
  const int rc = std::system((cmd + " > '" + log.string() + "' 2>&1").c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : 128 + WTERMSIG(rc);
}

// The same JSON without the wall-clock fields, which two runs never share.
nlohmann::json without_timings(nlohmann::json j) {
  static const std::set<std::string> kTimings = {"train_seconds", "eval_seconds", "seconds",
                                                 "steps_per_s"};
  if (j.is_object()) {
    for (const auto& k : kTimings) j.erase(k);
    for (auto& [k, v] : j.items()) v = without_timings(v);
  } else if (j.is_array()) {
    for (auto& v : j) v = without_timings(v);
  }
  return j;
}

// A .json or .jsonl file as one JSON array of its records, timings removed.
nlohmann::json records(const fs::path& p) {
  nlohmann::json all = nlohmann::json::array();
  if (p.extension() == ".json") {
    all.push_back(without_timings(nlohmann::json::parse(slurp(p))));
    return all;
  }
  std::istringstream in(slurp(p));
  std::string line;
  while (std::getline(in, line))
    if (!line.empty()) all.push_back(without_timings(nlohmann::json::parse(line)));
  return all;
}

std::set<std::string> files_under(const fs::path& root) {
  std::set<std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(root))
    if (e.is_regular_file() && e.path().filename().string().find(".tmp.") == std::string::npos)
      out.insert(fs::relative(e.path(), root).string());
  return out;
}

// Every file of `a` is in `b` with the same bytes; the logs and cell records (whose timings
// differ) the same up to their timing fields. Returns the number of files compared.
size_t expect_same_tree(const fs::path& a, const fs::path& b) {
  const std::set<std::string> fa = files_under(a), fb = files_under(b);
  EXPECT_EQ(fa, fb);
  size_t n = 0;
  for (const auto& f : fa) {
    if (!fb.count(f)) continue;
    ++n;
    const bool record = f.ends_with(".jsonl") || (f.rfind("cells/", 0) == 0) ||
                        (f.rfind("data/", 0) == 0 && f.ends_with(".json"));
    if (record)
      EXPECT_EQ(records(a / f), records(b / f)) << f;
    else
      EXPECT_TRUE(slurp(a / f) == slurp(b / f)) << f << " differs";
  }
  return n;
}

std::string reproduce(const std::string& out, const std::string& extra) {
  return kBin + " reproduce table1 --budget smoke --threads 1 --out '" + out + "' " + extra;
}

// The cell files under <out>/cells.
int cell_files(const fs::path& out) {
  int n = 0;
  if (!fs::exists(out / "cells")) return 0;
  for (const auto& e : fs::recursive_directory_iterator(out / "cells"))
    n += e.is_regular_file() && e.path().extension() == ".json" &&
         e.path().filename().string().find(".tmp.") == std::string::npos;
  return n;
}

// The processes whose parent is `parent` (/proc/<pid>/stat, field 4).
std::vector<pid_t> children_of(pid_t parent) {
  std::vector<pid_t> out;
  for (const auto& e : fs::directory_iterator("/proc")) {
    const std::string name = e.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos) continue;
    std::istringstream stat(slurp(e.path() / "stat"));
    std::string pid, comm, state;
    pid_t ppid = 0;
    stat >> pid >> comm >> state >> ppid;
    if (ppid == parent) out.push_back(pid_t(std::stol(pid)));
  }
  return out;
}

}  // namespace

TEST(MpiSweep, TwoRanksWriteTheSerialRunsFiles) {
  ASSERT_TRUE(kEnvReady);
  const fs::path dir = symflow::test::scratch_path("sweep");
  fs::create_directories(dir);
  const std::string args = "--methods baseline,equivnet";
  ASSERT_EQ(sh(reproduce((dir / "serial").string(), args), dir / "serial.log"), 0)
      << slurp(dir / "serial.log");
  ASSERT_EQ(sh(kMpirun + " -np 2 " + reproduce((dir / "mpi").string(), args), dir / "mpi.log"), 0)
      << slurp(dir / "mpi.log");
  const std::string log = slurp(dir / "mpi.log");
  // Both ranks ran cells (4 in all, each to the first free rank).
  EXPECT_NE(log.find("sweep over 2 ranks: ran 4 cells, resumed 0"), std::string::npos) << log;
  EXPECT_NE(log.find("[table1 rank 0]"), std::string::npos) << log;
  EXPECT_NE(log.find("[table1 rank 1]"), std::string::npos) << log;
  const size_t n = expect_same_tree(dir / "serial", dir / "mpi");
  // tables (md, csv, json), figure (png, svg, gnuplot files), config, logs, 4 cells, 4 runs
  // (config, checkpoint, metrics), 2 data sets, 8 renders (gif, png)
  EXPECT_GE(n, 40u);
  for (const char* f : {"table1.md", "table1.png", "config.json", "metrics.jsonl"})
    EXPECT_TRUE(fs::exists(dir / "mpi" / f)) << f;
}

TEST(MpiSweep, KilledRankLeavesAResumableSweep) {
  ASSERT_TRUE(kEnvReady);
  const fs::path dir = symflow::test::scratch_path("killed");
  fs::create_directories(dir);
  const fs::path out = dir / "mpi";
  const std::string cmd = kMpirun + " -np 2 " + reproduce(out.string(), "--renders 0");
  // mpirun in the background; once the first cell is done, one rank is killed.
  const fs::path log1 = dir / "killed.log";
  const pid_t mpirun = ::fork();
  ASSERT_GE(mpirun, 0);
  if (mpirun == 0) {
    const int fd = ::open(log1.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(fd, 1);
    ::dup2(fd, 2);
    ::execl("/bin/sh", "sh", "-c", ("exec " + cmd).c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  const auto t0 = std::chrono::steady_clock::now();
  while (cell_files(out) == 0 &&
         std::chrono::steady_clock::now() - t0 < std::chrono::seconds(600))
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  std::vector<pid_t> ranks = children_of(mpirun);
  ASSERT_EQ(ranks.size(), 2u) << "expected mpirun's 2 ranks as its children";
  ::kill(ranks[1], SIGKILL);
  int status = 0;
  ASSERT_EQ(::waitpid(mpirun, &status, 0), mpirun);
  const std::string killed_log = slurp(log1);
  EXPECT_FALSE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << killed_log;
  // Open MPI names the rank and the signal.
  EXPECT_NE(killed_log.find("signal 9"), std::string::npos) << killed_log;
  const int done = cell_files(out);
  EXPECT_GE(done, 1);
  EXPECT_LT(done, 8) << "the sweep was not interrupted: nothing to resume";
  EXPECT_FALSE(fs::exists(out / "table1.md")) << "a table was written by an unfinished sweep";

  // The same command again: resumes, finishes, and writes what a serial run writes.
  ASSERT_EQ(sh(cmd, dir / "resumed.log"), 0) << slurp(dir / "resumed.log");
  const std::string resumed_log = slurp(dir / "resumed.log");
  const std::string want = "resumed " + std::to_string(done);
  EXPECT_NE(resumed_log.find(want), std::string::npos) << want << "\n" << resumed_log;
  ASSERT_EQ(sh(reproduce((dir / "serial").string(), "--renders 0"), dir / "serial.log"), 0)
      << slurp(dir / "serial.log");
  expect_same_tree(dir / "serial", out);
}

// A cell that fails (its run folder cannot be made: a file is in the way) is named with its
// error by the rank that ran it; the others finish theirs, no table is written, and once the
// cause is gone the same command runs that cell alone.
TEST(MpiSweep, FailedCellIsNamedAndRunAgainNextTime) {
  ASSERT_TRUE(kEnvReady);
  const fs::path dir = symflow::test::scratch_path("failed");
  const fs::path out = dir / "mpi";
  const std::string bad = "box_lift-default-e-3/symaug/seed0";
  fs::create_directories((out / "runs" / bad).parent_path());
  std::ofstream(out / "runs" / bad) << "in the way\n";
  const std::string cmd =
      kMpirun + " -np 2 " + reproduce(out.string(), "--renders 0 --methods baseline,symaug");
  EXPECT_NE(sh(cmd, dir / "failed.log"), 0);
  const std::string log = slurp(dir / "failed.log");
  EXPECT_NE(log.find("1 cell(s) failed"), std::string::npos) << log;
  EXPECT_NE(log.find("cell " + bad + " failed: "), std::string::npos) << log;
  EXPECT_TRUE(fs::exists(out / "cells" / (bad + ".error")));
  EXPECT_EQ(cell_files(out), 3);
  EXPECT_FALSE(fs::exists(out / "table1.md"));
  fs::remove(out / "runs" / bad);
  ASSERT_EQ(sh(cmd, dir / "again.log"), 0) << slurp(dir / "again.log");
  const std::string again = slurp(dir / "again.log");
  EXPECT_NE(again.find("ran 1 cells, resumed 3"), std::string::npos) << again;
  EXPECT_FALSE(fs::exists(out / "cells" / (bad + ".error")));
  EXPECT_TRUE(fs::exists(out / "table1.md"));
}

TEST(MpiCounter, HandsOutEachValueOnceWhileRankZeroComputes) {
  ASSERT_TRUE(kEnvReady);
  const fs::path dir = symflow::test::scratch_path("counter");
  fs::create_directories(dir);
  const std::string cmd = kMpirun + " -np 2 " + std::string(SYMFLOW_COUNTER_BIN) + " '" +
                          (dir / "flag").string() + "'";
  ASSERT_EQ(sh(cmd, dir / "counter.log"), 0) << slurp(dir / "counter.log");
  EXPECT_NE(slurp(dir / "counter.log").find("work counter ok"), std::string::npos);
}

TEST(MpiTrain, DataParallelMatchesOneRankAndRepeats) {
  ASSERT_TRUE(kEnvReady);
  const fs::path dir = symflow::test::scratch_path("train");
  fs::create_directories(dir);
  const std::string data = (dir / "demos.h5").string();
  ASSERT_EQ(sh(kBin + " collect --task box_lift --episodes 3 --threads 1 --out " + data,
               dir / "collect.log"),
            0)
      << slurp(dir / "collect.log");
  auto train = [&](const std::string& launcher, const std::string& name) {
    const std::string cmd = launcher + kBin + " train --data " + data +
                            " --budget smoke --method equivreg --set threads=1 --quiet --out " +
                            (dir / name).string();
    return sh(cmd, dir / (name + ".log"));
  };
  ASSERT_EQ(train("", "serial"), 0) << slurp(dir / "serial.log");
  ASSERT_EQ(train(kMpirun + " -np 1 ", "np1"), 0) << slurp(dir / "np1.log");
  ASSERT_EQ(train(kMpirun + " -np 2 ", "np2a"), 0) << slurp(dir / "np2a.log");
  ASSERT_EQ(train(kMpirun + " -np 2 ", "np2b"), 0) << slurp(dir / "np2b.log");
  const std::string ckpt = "checkpoint.safetensors";
  EXPECT_TRUE(slurp(dir / "serial" / ckpt) == slurp(dir / "np1" / ckpt))
      << "mpirun -np 1 is not the serial trainer";
  EXPECT_TRUE(slurp(dir / "np2a" / ckpt) == slurp(dir / "np2b" / ckpt))
      << "two 2-rank runs differ";
  EXPECT_FALSE(slurp(dir / "serial" / ckpt) == slurp(dir / "np2a" / ckpt))
      << "the 2-rank run did not split the batch";
  EXPECT_NE(slurp(dir / "np2a.log").find("data-parallel over 2 ranks"), std::string::npos);
  // The loss curve of 2 ranks follows that of 1 rank (every log record, 200 steps).
  const nlohmann::json one = records(dir / "serial" / "metrics.jsonl"),
                       two = records(dir / "np2a" / "metrics.jsonl");
  ASSERT_EQ(one.size(), two.size());
  ASSERT_GE(one.size(), 4u);
  for (size_t i = 0; i < one.size(); ++i)
    for (const char* k : {"loss", "fm_loss", "eq_loss"}) {
      const double a = one[i][k].get<double>(), b = two[i][k].get<double>();
      EXPECT_NEAR(b, a, 1e-5 * std::max(1e-3, std::abs(a))) << "record " << i << " " << k;
    }
  EXPECT_EQ(one.back()["step"], 200);
  // 3 ranks do not divide the smoke budget's batch of 64.
  EXPECT_NE(train(kMpirun + " -np 3 ", "np3"), 0);
  EXPECT_NE(slurp(dir / "np3.log").find("3 data-parallel ranks do not divide "
                                        "TrainConfig.batch_size 64"),
            std::string::npos)
      << slurp(dir / "np3.log");
}
