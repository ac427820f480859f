// A scratch folder for tests that write files, unique to the test process.
//
// scratch_dir() is <temp>/symflow_test_XXXXXX made by mkdtemp(3) on first use (<temp> is
// std::filesystem::temp_directory_path(), i.e. $TMPDIR or /tmp), so two runs of the suite at
// once, or two CTest processes of one test executable, never share a file name. The folder is
// removed when the process ends with every test passed, and kept (its path printed) otherwise.
//
//   const std::string path = symflow::test::scratch_path("roundtrip.h5");
#pragma once

#include <gtest/gtest.h>
#include <stdlib.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <system_error>

namespace symflow::test {

namespace detail {

class ScratchDir {
 public:
  ScratchDir() {
    std::string templ = (std::filesystem::temp_directory_path() / "symflow_test_XXXXXX").string();
    if (::mkdtemp(templ.data()) == nullptr)
      throw std::runtime_error("scratch_dir: mkdtemp(" + templ + "): " + std::strerror(errno));
    path_ = templ;
  }
  ScratchDir(const ScratchDir&) = delete;
  ScratchDir& operator=(const ScratchDir&) = delete;
  // Runs at exit, before GoogleTest's own UnitTest instance (constructed earlier) is destroyed.
  ~ScratchDir() {
    if (::testing::UnitTest::GetInstance()->Failed()) {
      std::fprintf(stderr, "test files kept in %s\n", path_.c_str());
      return;
    }
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

}  // namespace detail

// This process's scratch folder (created on the first call).
inline const std::filesystem::path& scratch_dir() {
  static const detail::ScratchDir dir;
  return dir.path();
}

// A path inside scratch_dir(); the caller's name keeps it readable and distinct from the others
// of the same process. Nothing is created.
inline std::string scratch_path(const std::string& name) { return (scratch_dir() / name).string(); }

}  // namespace symflow::test
