// Error paths of every `symflow` sub-command, run as a user runs the program: the built binary
// is started with posix_spawn in an empty working folder, with bad flags, missing files and
// malformed files (truncated HDF5, a config.json with a wrong field type, a safetensors file with
// a bad header, a representation string with a syntax error, ...). Every refusal must
//   - exit with a non-zero status, not die of a signal (no crash, no uncaught exception),
//   - say on stderr what was wrong, naming the file, flag or field,
//   - leave no output behind: no new or half-written file under the output folder, nothing in
//     the working folder.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "tests/support/scratch.h"

extern char** environ;

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

void spit(const fs::path& p, const std::string& bytes) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out << bytes;
}

struct Result {
  bool exited = false;  // ended by exit() (not by a signal, not timed out)
  int code = -1;        // exit status
  int signal = 0;       // the signal that ended it
  bool timed_out = false;
  std::string out, err;
  std::vector<std::string> cwd_files;  // what it left in its working folder
  std::string command;
};

// Every file and folder under `root` with its size (folders: -1), to compare before and after.
std::map<std::string, int64_t> listing(const fs::path& root) {
  std::map<std::string, int64_t> m;
  if (!fs::exists(root)) return m;
  for (const auto& e : fs::recursive_directory_iterator(root))
    m[fs::relative(e.path(), root).string()] =
        e.is_regular_file() ? int64_t(e.file_size()) : int64_t(-1);
  return m;
}

// Runs the symflow binary with `args` in a new empty working folder; stdin is /dev/null.
Result run(const std::vector<std::string>& args, int timeout_s = 240) {
  static int counter = 0;
  const fs::path io = symflow::test::scratch_dir() / "io";
  const std::string n = std::to_string(++counter);
  const fs::path cwd = io / ("cwd" + n), out = io / ("stdout" + n), err = io / ("stderr" + n);
  fs::create_directories(cwd);
  Result r;
  r.command = "symflow";
  for (const auto& a : args) r.command += " '" + a + "'";

  std::vector<std::string> argv_s = {SYMFLOW_BIN};
  argv_s.insert(argv_s.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : argv_s) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&fa, 1, out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_addopen(&fa, 2, err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_addchdir_np(&fa, cwd.c_str());
  pid_t pid = -1;
  const int rc = posix_spawn(&pid, SYMFLOW_BIN, &fa, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  if (rc != 0) {
    ADD_FAILURE() << "posix_spawn " << SYMFLOW_BIN << ": " << std::strerror(rc);
    return r;
  }
  int status = 0;
  const auto t0 = std::chrono::steady_clock::now();
  while (waitpid(pid, &status, WNOHANG) == 0) {
    if (std::chrono::steady_clock::now() - t0 > std::chrono::seconds(timeout_s)) {
      kill(pid, SIGKILL);
      waitpid(pid, &status, 0);
      r.timed_out = true;
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  if (!r.timed_out && WIFEXITED(status)) {
    r.exited = true;
    r.code = WEXITSTATUS(status);
  } else if (!r.timed_out && WIFSIGNALED(status)) {
    r.signal = WTERMSIG(status);
  }
  r.out = slurp(out);
  r.err = slurp(err);
  for (const auto& e : fs::directory_iterator(cwd)) r.cwd_files.push_back(e.path().string());
  return r;
}

// The folder the commands write into (and must leave as it was when they refuse).
fs::path out_root() {
  const fs::path d = symflow::test::scratch_dir() / "out";
  fs::create_directories(d);
  return d;
}
std::string out(const std::string& name) { return (out_root() / name).string(); }

void expect_ran(const Result& r) {
  ASSERT_TRUE(r.exited && r.code == 0)
      << r.command << "\nexit " << r.code << " signal " << r.signal << "\nstdout:\n"
      << r.out << "\nstderr:\n"
      << r.err;
}

// Runs `args`, which must be refused: non-zero exit, no signal, every one of `names` on stderr,
// and nothing new or changed under out_root() nor in the working folder.
void expect_refused(const std::vector<std::string>& args, const std::vector<std::string>& names) {
  const auto before = listing(out_root());
  const Result r = run(args);
  SCOPED_TRACE(r.command + "\nstderr:\n" + r.err);
  ASSERT_FALSE(r.timed_out) << "no answer within the time limit";
  EXPECT_TRUE(r.exited) << "ended by signal " << r.signal << " (" << strsignal(r.signal) << ")";
  EXPECT_NE(r.code, 0) << "exit status 0 for a refused command";
  EXPECT_NE(r.err.find_first_not_of(" \n\t"), std::string::npos) << "nothing on stderr";
  EXPECT_EQ(r.err.find("terminate called"), std::string::npos);
  for (const auto& n : names)
    EXPECT_NE(r.err.find(n), std::string::npos) << "stderr does not name '" << n << "'";
  EXPECT_EQ(listing(out_root()), before) << "the output folder changed";
  EXPECT_TRUE(r.cwd_files.empty()) << "wrote into its working folder: " << r.cwd_files[0];
}

// A small valid data set of the toy task (fast to collect), made once per process.
const std::string& toy_data() {
  static const std::string path = [] {
    const std::string p = (symflow::test::scratch_dir() / "toy.h5").string();
    expect_ran(
        run({"collect", "--task", "toy_reach", "--episodes", "4", "--threads", "1", "--out", p}));
    return p;
  }();
  return path;
}

// `symflow train` of the toy task for 2 steps into `dir` (the same arguments resume it).
std::vector<std::string> toy_train_args(const std::string& dir) {
  return {"train", "--data",         toy_data(), "--budget",  "smoke",   "--set", "steps=2",
          "--set", "val_fraction=0", "--set",    "threads=1", "--quiet", "--out", dir};
}

// A trained run folder of the toy task, made once per process; copy before breaking.
const std::string& toy_run() {
  static const std::string dir = [] {
    const std::string d = (symflow::test::scratch_dir() / "toy_run").string();
    expect_ran(run(toy_train_args(d)));
    return d;
  }();
  return dir;
}

// A copy of the toy run in out_root()/name, with `edit` applied to it.
template <class F>
std::string broken_run(const std::string& name, F edit) {
  const fs::path d = out_root() / name;
  fs::remove_all(d);
  fs::copy(toy_run(), d, fs::copy_options::recursive);
  edit(d);
  return d.string();
}

// A safetensors file whose header claims 2^40 bytes (the file has 9).
const std::string kBadSafetensors = std::string("\x00\x00\x00\x00\x00\x01\x00\x00", 8) + "{";

}  // namespace

// The harness itself: a good command succeeds, so a refusal below is the program's doing.
TEST(CliErrors, HarnessRunsTheProgram) {
  const Result r = run({"commutant", "--group", "C2", "--in", "regular", "--out", "regular"});
  expect_ran(r);
  EXPECT_NE(r.out.find("dim = 2"), std::string::npos) << r.out;
  const Result help = run({"--help"});
  expect_ran(help);
  for (const char* c :
       {"collect", "train", "eval", "reproduce", "render", "mirror-check", "commutant"})
    EXPECT_NE(help.out.find(c), std::string::npos) << c;
}

TEST(CliErrors, SubcommandsAndFlags) {
  expect_refused({}, {"subcommand"});
  expect_refused({"frobnicate"}, {"frobnicate"});
  expect_refused({"collect", "--task", "toy_reach", "--out", out("x.h5"), "--bogus-flag"},
                 {"--bogus-flag"});
  expect_refused({"train", "--data"}, {"--data"});
  expect_refused({"eval", "--run", out("r"), "--episodes", "many"}, {"--episodes", "many"});
}

TEST(CliErrors, Collect) {
  const std::string o = out("demos.h5");
  expect_refused({"collect", "--task", "toy_reach"}, {"--out", "required"});
  expect_refused({"collect", "--out", o}, {"--task", "required"});
  expect_refused({"collect", "--task", "no_such_task", "--out", o}, {"no_such_task"});
  expect_refused({"collect", "--task", "toy_reach", "--episodes", "0", "--out", o}, {"--episodes"});
  expect_refused({"collect", "--task", "toy_reach", "--threads", "-2", "--out", o}, {"--threads"});
  expect_refused({"collect", "--task", "toy_reach", "--config", "sideways", "--out", o},
                 {"--config", "sideways"});
  // The output's folder is a regular file: the write fails, nothing is left beside it.
  spit(out_root() / "plain_file", "x");
  expect_refused(
      {"collect", "--task", "toy_reach", "--episodes", "2", "--out", out("plain_file/demos.h5")},
      {"plain_file/demos.h5"});
}

TEST(CliErrors, Train) {
  const std::string run_dir = out("run");
  expect_refused({"train", "--out", run_dir}, {"--data", "required"});
  expect_refused({"train", "--data", out("missing.h5"), "--out", run_dir},
                 {out("missing.h5"), "does not exist"});
  // Not HDF5 at all, and a truncated HDF5 file (the first half of a good one).
  spit(out_root() / "text.h5", "this is not HDF5\n");
  expect_refused({"train", "--data", out("text.h5"), "--out", run_dir},
                 {out("text.h5"), "not an HDF5 file"});
  const std::string good = slurp(toy_data());
  ASSERT_GT(good.size(), 2000u);
  spit(out_root() / "truncated.h5", good.substr(0, good.size() / 2));
  expect_refused({"train", "--data", out("truncated.h5"), "--out", run_dir}, {out("truncated.h5")});
  // Bad --set values name the field.
  const std::vector<std::string> base = {"train", "--data",  toy_data(), "--budget",
                                         "smoke", "--quiet", "--out",    run_dir};
  auto with = [&](std::vector<std::string> extra) {
    std::vector<std::string> a = base;
    a.insert(a.end(), extra.begin(), extra.end());
    return a;
  };
  expect_refused(with({"--set", "steps=abc"}), {"steps"});
  expect_refused(with({"--set", "no_such_field=1"}), {"no_such_field"});
  expect_refused(with({"--set", "steps"}), {"--set 'steps'", "key=value"});
  expect_refused(with({"--set", "width=0"}), {"width"});
  expect_refused(with({"--method", "symaug", "--set", "norm_symmetric=false"}),
                 {"norm_symmetric", "symaug"});
  expect_refused(with({"--method", "telepathy"}), {"--method", "telepathy"});
  expect_refused(with({"--budget", "huge"}), {"--budget", "huge"});
  // Training that diverges in a new folder removes the folder it made.
  expect_refused(with({"--set", "lr=1e30", "--set", "grad_clip=0", "--set", "warmup_steps=0",
                       "--set", "steps=30", "--set", "threads=1"}),
                 {"diverged"});

  // Resuming a run whose config.json has a wrong field type: refused naming the field; the
  // folder (it existed) is left exactly as it was.
  const std::string wrong_type = broken_run("wrong_type", [](const fs::path& d) {
    json j = json::parse(slurp(d / "config.json"));
    j["train"]["width"] = "wide";
    spit(d / "config.json", j.dump(2));
  });
  expect_refused(toy_train_args(wrong_type), {"config.json", "train.width"});
  // Resuming a run whose config.json is cut in half: refused naming the file.
  const std::string truncated = broken_run("truncated_config", [](const fs::path& d) {
    const std::string s = slurp(d / "config.json");
    spit(d / "config.json", s.substr(0, s.size() / 2));
  });
  expect_refused(toy_train_args(truncated),
                 {(fs::path(truncated) / "config.json").string(), "parse"});
  // Resuming from a checkpoint with a bad header names the checkpoint file.
  const std::string bad_ckpt = broken_run(
      "bad_ckpt", [](const fs::path& d) { spit(d / "checkpoint.safetensors", kBadSafetensors); });
  expect_refused(toy_train_args(bad_ckpt),
                 {(fs::path(bad_ckpt) / "checkpoint.safetensors").string()});
}

TEST(CliErrors, Eval) {
  expect_refused({"eval"}, {"--run", "required"});
  expect_refused({"eval", "--run", out("no_such_run")}, {"no_such_run", "config.json"});
  expect_refused({"eval", "--run", toy_run(), "--config", "sideways"}, {"--config", "sideways"});
  expect_refused({"eval", "--run", toy_run(), "--episodes", "0"}, {"--episodes"});
  expect_refused({"eval", "--run", toy_run(), "--config", "twins", "--tolerance", "-1"},
                 {"--tolerance"});
  const std::string truncated_json = broken_run("truncated_json", [](const fs::path& d) {
    const std::string s = slurp(d / "config.json");
    spit(d / "config.json", s.substr(0, s.size() / 2));
  });
  expect_refused({"eval", "--run", truncated_json, "--episodes", "1"},
                 {(fs::path(truncated_json) / "config.json").string(), "parse"});
  const std::string wrong_type = broken_run("eval_wrong_type", [](const fs::path& d) {
    json j = json::parse(slurp(d / "config.json"));
    j["train"]["width"] = "wide";
    spit(d / "config.json", j.dump(2));
  });
  expect_refused({"eval", "--run", wrong_type, "--episodes", "1"}, {"config.json", "'width'"});
  const std::string bad_ckpt = broken_run("eval_bad_ckpt", [](const fs::path& d) {
    spit(d / "checkpoint.safetensors", kBadSafetensors);
  });
  expect_refused({"eval", "--run", bad_ckpt, "--episodes", "1"},
                 {(fs::path(bad_ckpt) / "checkpoint.safetensors").string()});
  // The result cannot be written: the JSON's folder is a regular file.
  spit(out_root() / "plain_file", "x");
  expect_refused({"eval", "--run", toy_run(), "--episodes", "1", "--threads", "1", "--json",
                  out("plain_file/eval.json")},
                 {"plain_file/eval.json"});
}

TEST(CliErrors, Reproduce) {
  const std::string o = out("repro");
  expect_refused({"reproduce"}, {"experiment", "required"});
  expect_refused({"reproduce", "table2", "--out", o}, {"table2"});
  expect_refused({"reproduce", "table1", "--budget", "huge", "--out", o}, {"--budget", "huge"});
  expect_refused(
      {"reproduce", "table1", "--budget", "smoke", "--methods", "baseline,telepathy", "--out", o},
      {"telepathy"});
  expect_refused({"reproduce", "table1", "--budget", "smoke", "--tasks", "box_lift,pusht",
                  "--out", o},
                 {"--tasks 'pusht'", "table1", "box_lift, cabinet_open"});
  expect_refused({"reproduce", "table1", "--budget", "smoke", "--seeds", "-1", "--out", o},
                 {"--seeds"});
  expect_refused({"reproduce", "table1", "--budget", "smoke", "--episodes", "-3", "--out", o},
                 {"--episodes"});
  expect_refused({"reproduce", "table1", "--budget", "smoke", "--set", "width", "--out", o},
                 {"--set 'width'", "key=value"});
  expect_refused({"reproduce", "table1", "--budget", "smoke", "--set", "bogus=1", "--out", o},
                 {"unknown field 'bogus'"});
  expect_refused({"reproduce", "table1", "--budget", "smoke", "--set", "seed=4", "--out", o},
                 {"'seed'", "--seeds"});
  expect_refused(
      {"reproduce", "table1", "--budget", "smoke", "--set", "arch=lstm", "--out", o},
      {"arch", "lstm"});
  spit(out_root() / "plain_file", "x");
  expect_refused({"reproduce", "table1", "--budget", "smoke", "--out", out("plain_file/sub")},
                 {"plain_file/sub"});
}

TEST(CliErrors, Render) {
  const std::string o = out("frames");
  expect_refused({"render", "--task", "pusht"}, {"--out", "required"});
  expect_refused({"render", "--task", "no_such_task", "--out", o}, {"no_such_task"});
  expect_refused({"render", "--task", "pusht", "--config", "sideways", "--out", o}, {"sideways"});
  expect_refused({"render", "--task", "pusht", "--size", "8", "--out", o}, {"--size 8"});
  expect_refused({"render", "--task", "pusht", "--fps", "0", "--out", o}, {"--fps"});
  expect_refused({"render", "--task", "pusht", "--strip", "0", "--out", o}, {"--strip"});
  expect_refused({"render", "--task", "pusht", "--columns", "-1", "--out", o}, {"--columns"});
  expect_refused({"render", "--task", "pusht", "--seed", "minus", "--out", o}, {"--seed"});
  expect_refused({"render", "--policy", out("no_such_run"), "--out", o},
                 {"no_such_run", "config.json"});
  const std::string bad_ckpt = broken_run("render_bad_ckpt", [](const fs::path& d) {
    spit(d / "checkpoint.safetensors", kBadSafetensors);
  });
  expect_refused({"render", "--policy", bad_ckpt, "--out", o},
                 {(fs::path(bad_ckpt) / "checkpoint.safetensors").string()});
}

namespace {

// The PNG's width and height (its IHDR chunk) and the first GIF frame's delay in 1/100 s.
std::pair<int, int> png_size(const fs::path& p) {
  const std::string b = slurp(p);
  if (b.size() < 24 || b.compare(12, 4, "IHDR") != 0) ADD_FAILURE() << p << " is not a PNG";
  auto be32 = [&](size_t o) {
    return b.size() < o + 4 ? -1
                            : (static_cast<unsigned char>(b[o]) << 24 |
                               static_cast<unsigned char>(b[o + 1]) << 16 |
                               static_cast<unsigned char>(b[o + 2]) << 8 |
                               static_cast<unsigned char>(b[o + 3]));
  };
  return {be32(16), be32(20)};
}
int gif_delay(const fs::path& p) {
  const std::string b = slurp(p);
  const size_t at = b.find(std::string("\x21\xF9\x04", 3));  // graphic control extension
  if (at == std::string::npos || at + 6 > b.size()) return -1;
  return static_cast<unsigned char>(b[at + 4]) | static_cast<unsigned char>(b[at + 5]) << 8;
}

}  // namespace

// `render --policy` draws with the options the expert's render takes: --size, --strip, --columns
// and --fps (it used to take --size alone and write an 8-frame row at the control rate).
TEST(CliRender, PolicyRenderTakesTheExpertRendersOptions) {
  const std::string data = out("pusht2.h5"), run_dir = out("pusht_run");
  expect_ran(run({"collect", "--task", "pusht", "--episodes", "2", "--threads", "1", "--out",
                  data}));
  expect_ran(run({"train", "--data", data, "--budget", "smoke", "--set", "steps=2", "--set",
                  "val_fraction=0", "--set", "threads=1", "--quiet", "--out", run_dir}));
  for (const bool policy : {false, true}) {
    const std::string prefix = out(policy ? "policy_frames" : "expert_frames");
    std::vector<std::string> args = {"render", "--size", "32", "--strip", "5", "--columns", "2",
                                     "--fps", "4", "--out", prefix};
    if (policy) args.insert(args.end(), {"--policy", run_dir});
    expect_ran(run(args));
    // 5 frames of 32 px in rows of 2: 3 rows, 2 columns, 4 white pixels between them.
    EXPECT_EQ(png_size(prefix + ".png"), std::make_pair(2 * 32 + 4, 3 * 32 + 2 * 4)) << prefix;
    EXPECT_EQ(gif_delay(prefix + ".gif"), 25) << prefix;  // 4 frames a second
  }
}

TEST(CliErrors, MirrorCheck) {
  expect_refused({"mirror-check"}, {"--task", "required"});
  expect_refused({"mirror-check", "--task", "no_such_task"}, {"no_such_task"});
  expect_refused({"mirror-check", "--task", "pusht", "--mode", "sideways"}, {"--mode", "sideways"});
  expect_refused({"mirror-check", "--task", "pusht", "--seed", "minus"}, {"--seed"});
  expect_refused({"mirror-check", "--task", "pusht", "--variant", "no_such_variant"},
                 {"no_such_variant"});
}

TEST(CliErrors, Commutant) {
  const std::vector<std::string> c2 = {"commutant", "--group", "C2"};
  auto with = [](std::vector<std::string> a, std::vector<std::string> extra) {
    a.insert(a.end(), extra.begin(), extra.end());
    return a;
  };
  // Representation strings with syntax errors name the string and the position.
  expect_refused(with(c2, {"--in", "regular^", "--out", "regular"}), {"regular^", "position"});
  expect_refused(with(c2, {"--in", "regular+(trivial", "--out", "regular"}),
                 {"regular+(trivial", "position"});
  expect_refused(with(c2, {"--in", "regular", "--out", "nonsense^2"}), {"nonsense"});
  expect_refused(with(c2, {"--in", "regular"}), {"--out"});
  expect_refused({"commutant", "--group", "Q9", "--in", "regular", "--out", "regular"}, {"Q9"});
  expect_refused({"commutant", "--in", "regular", "--out", "regular"}, {"--group", "--json"});
  expect_refused(with(c2, {"--in", "regular", "--out", "regular", "--method", "magic"}),
                 {"--method", "magic"});
  // JSON specifications: missing, malformed, wrong field types.
  expect_refused({"commutant", "--json", out("missing.json")}, {out("missing.json")});
  auto spec = [&](const std::string& name, const std::string& text) {
    spit(out_root() / name, text);
    return std::vector<std::string>{"commutant", "--json", out(name)};
  };
  expect_refused(spec("truncated.json", R"({"group": "C2", "in": "regu)"), {out("truncated.json")});
  expect_refused(spec("top.json", R"([1, 2])"), {out("top.json"), "object"});
  expect_refused(spec("nogroup.json", R"({"in": "regular", "out": "regular"})"),
                 {out("nogroup.json"), "group"});
  expect_refused(spec("group_type.json", R"({"group": 5, "in": "regular", "out": "regular"})"),
                 {out("group_type.json"), "group", "5"});
  expect_refused(spec("in_type.json", R"({"group": "C2", "in": 5, "out": "regular"})"),
                 {out("in_type.json"), ": in", "string"});
  expect_refused(spec("perms_type.json",
                      R"({"group": {"permutations": "abc"}, "in": "regular", "out": "regular"})"),
                 {out("perms_type.json"), "group.permutations"});
  expect_refused(
      spec("signed_perms_type.json",
           R"({"group": "C2", "reps": {"x": {"signed_perms": "abc"}}, "in": "x", "out": "x"})"),
      {out("signed_perms_type.json"), "reps.x.signed_perms"});
  expect_refused(spec("perm_type.json",
                      R"({"group": "C2", "reps": {"x": {"signed_perms": [{"perm": [1, "0"]}]}},
                          "in": "x", "out": "x"})"),
                 {"reps.x.signed_perms[0].perm"});
  // A ragged matrix (row 1 longer than the matrix): once an out-of-bounds write.
  expect_refused(spec("ragged.json",
                      R"({"group": "C2", "reps": {"R": {"matrices": [[[0, 1], [1, 0, 7, 7, 7]]]}},
                          "in": "R", "out": "R"})"),
                 {out("ragged.json"), "reps.R.matrices[0]"});
  expect_refused(
      spec("rep_syntax.json", R"({"group": "C2", "in": "regular^^2", "out": "regular"})"),
      {"regular^^2", "position"});
}
