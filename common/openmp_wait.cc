#include "common/openmp_wait.h"

#include <unistd.h>

#include <cstdlib>

namespace symflow {

void default_openmp_wait(char** argv) {
  if (std::getenv("OMP_WAIT_POLICY") || std::getenv("GOMP_SPINCOUNT")) return;
  if (::setenv("GOMP_SPINCOUNT", "1000", 0) != 0) return;
  ::execv("/proc/self/exe", argv);
}

}  // namespace symflow
