// Small helpers shared by the fuzz targets.
#pragma once

#include <cstdio>
#include <cstdlib>
#include <string>

namespace symflow::fuzz {

// A finding that is not a sanitizer report: an accepted input that breaks an invariant the
// parser promises (e.g. a loaded dataset that fails validate()). Prints and aborts, so libFuzzer
// saves the input as a crash-* file.
[[noreturn]] inline void finding(const std::string& what) {
  std::fprintf(stderr, "symflow fuzz finding: %s\n", what.c_str());
  std::fflush(stderr);
  std::abort();
}

// With SYMFLOW_FUZZ_VERBOSE=1 in the environment, every rejection's message is printed: run a
// target on one input (or a corpus with -runs=N) to see which check each input stops at.
inline void rejected(const char* message) {
  static const bool verbose = std::getenv("SYMFLOW_FUZZ_VERBOSE") != nullptr;
  if (verbose) std::fprintf(stderr, "rejected: %s\n", message);
}
inline void accepted(const std::string& what) {
  static const bool verbose = std::getenv("SYMFLOW_FUZZ_VERBOSE") != nullptr;
  if (verbose) std::fprintf(stderr, "accepted: %s\n", what.c_str());
}

}  // namespace symflow::fuzz
