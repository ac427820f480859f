#include "common/atomic_file.h"

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>

#include "tests/support/scratch.h"

namespace fs = std::filesystem;

namespace {

// A fresh folder inside this process's own scratch folder (unique per run).
fs::path scratch(const std::string& name) {
  fs::path d = symflow::test::scratch_path(name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

std::string slurp(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

int count_files(const fs::path& dir) {
  int n = 0;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) ++n;
  return n;
}

int count_entries(const fs::path& dir) {
  int n = 0;
  for (auto it = fs::directory_iterator(dir); it != fs::directory_iterator(); ++it) ++n;
  return n;
}

TEST(AtomicFile, WritesBytesAndCreatesFolders) {
  const fs::path d = scratch("write");
  const fs::path p = d / "a" / "b" / "file.bin";
  const std::string bytes("x\0y\nz", 5);
  symflow::write_file_atomic(p, bytes);
  EXPECT_EQ(slurp(p), bytes);
  EXPECT_EQ(count_files(d), 1);  // no temporary file left behind
  symflow::write_file_atomic(p, "second");
  EXPECT_EQ(slurp(p), "second");
  EXPECT_EQ(count_files(d), 1);
  fs::remove_all(d);
}

TEST(AtomicFile, UncommittedWriteLeavesTheOldFileAndNoTemporary) {
  const fs::path d = scratch("abort");
  const fs::path p = d / "f.txt";
  symflow::write_file_atomic(p, "old");
  try {
    symflow::AtomicFile f(p);
    std::ofstream(f.tmp()) << "half a fi";
    throw std::runtime_error("writer failed");
  } catch (const std::runtime_error&) {
  }
  EXPECT_EQ(slurp(p), "old");
  EXPECT_EQ(count_files(d), 1);
  fs::remove_all(d);
}

TEST(AtomicFile, TemporaryNamesAreDistinctAndBesideTheTarget) {
  const fs::path d = scratch("names");
  symflow::AtomicFile a(d / "f"), b(d / "f");
  EXPECT_NE(a.tmp(), b.tmp());
  EXPECT_EQ(a.tmp().parent_path(), d);  // same folder => rename stays on one file system
  fs::remove_all(d);
}

TEST(AtomicFile, CommitWithoutWritingNamesTheFile) {
  const fs::path d = scratch("missing");
  symflow::AtomicFile f(d / "never.txt");
  try {
    f.commit();
    FAIL() << "commit of an unwritten file must throw";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("never.txt"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(d / "never.txt"));
  fs::remove_all(d);
}

TEST(AtomicFile, FolderThatIsAFileIsAClearError) {
  const fs::path d = scratch("notafolder");
  symflow::write_file_atomic(d / "plain", "a file, not a folder");
  try {
    symflow::write_file_atomic(d / "plain" / "x.txt", "data");
    FAIL() << "writing below a regular file must throw";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("x.txt"), std::string::npos) << e.what();
  }
  EXPECT_EQ(slurp(d / "plain"), "a file, not a folder");
  fs::remove_all(d);
}

TEST(AtomicFile, FsyncFailureRemovesTheTemporaryAndNamesTheFile) {
  // A FIFO under the temporary name: open succeeds (non-blocking) but fsync(2) fails (EINVAL),
  // the failure a full or failing disk would give at the flush.
  const fs::path d = scratch("fsync");
  const fs::path p = d / "ckpt.bin";
  std::string msg;
  {
    symflow::AtomicFile f(p);
    ASSERT_EQ(::mkfifo(f.tmp().c_str(), 0600), 0);
    try {
      f.commit();
    } catch (const std::runtime_error& e) {
      msg = e.what();
    }
    EXPECT_FALSE(fs::exists(fs::symlink_status(f.tmp()))) << "temporary left behind";
  }
  EXPECT_NE(msg.find("ckpt.bin"), std::string::npos) << msg;
  EXPECT_NE(msg.find("fsync"), std::string::npos) << msg;
  EXPECT_FALSE(fs::exists(p));
  EXPECT_EQ(count_entries(d), 0);
  fs::remove_all(d);
}

TEST(AtomicFile, RenameFailureRemovesTheTemporaryAndKeepsTheTarget) {
  // The target is a non-empty folder: the data is written and flushed, the rename fails.
  const fs::path d = scratch("rename");
  const fs::path p = d / "taken";
  fs::create_directories(p);
  symflow::write_file_atomic(p / "inside.txt", "keep");
  std::string msg;
  try {
    symflow::write_file_atomic(p, "new bytes");
  } catch (const std::runtime_error& e) {
    msg = e.what();
  }
  EXPECT_NE(msg.find("cannot rename"), std::string::npos) << msg;
  EXPECT_EQ(count_entries(d), 1);  // only the folder: no temporary beside it
  EXPECT_EQ(slurp(p / "inside.txt"), "keep");
  fs::remove_all(d);
}

}  // namespace
