// Fuzz target: the JSON specification of `symflow commutant --json FILE`
// (eq::parse_commutant_spec, equivariance/rep_json.h), followed by what the command does with it
// before solving: the "in" and "out" representations in the syntax of rep_parser.h with the
// named "reps", the method name, and the character formula for the commutant dimension.
//
// The input is the file's text. A rejected specification must be a std::invalid_argument (the
// documented error, naming the file and the field); any other exception, crash, hang or sanitizer
// report is a finding. Groups close within 48 elements (the command's --max-order; the default
// of 5000 only makes each execution slower) and representations obey small RepLimits.
#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>

#include "equivariance/commutant.h"
#include "equivariance/rep_json.h"
#include "equivariance/rep_parser.h"
#include "fuzz/fuzz_util.h"

namespace {

using namespace symflow;

constexpr int kMaxOrder = 48;
const eq::RepLimits kLimits{.max_dim = 2048, .max_entries = 1 << 20, .max_dense_work = 1e6};

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  // One thread: Eigen's OpenMP products would take a second core for nothing (and make
  // executions slower under the sanitizers).
  Eigen::setNbThreads(1);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  eq::CommutantSpec spec;
  try {
    spec = eq::parse_commutant_spec(text, "spec.json", kMaxOrder, kLimits);
  } catch (const std::invalid_argument& e) {
    fuzz::rejected(e.what());
    return 0;  // rejected with the documented error
  }
  if (!spec.group || spec.group->order() < 1 || spec.group->order() > kMaxOrder)
    fuzz::finding("accepted a specification without a group within --max-order");
  for (const auto& [name, rep] : spec.reps)
    if (rep.group() != spec.group || rep.dim() > kLimits.max_dim)
      fuzz::finding("named representation '" + name + "' of another group or above the limits");
  try {
    if (!spec.method.empty() && spec.method != "all") eq::commutant_method_from_string(spec.method);
    if (spec.in.empty() || spec.out.empty()) return 0;
    const eq::Representation in = eq::parse_representation(spec.group, spec.in, spec.reps, kLimits);
    const eq::Representation out =
        eq::parse_representation(spec.group, spec.out, spec.reps, kLimits);
    if (eq::commutant_dimension(in, out) < 0) fuzz::finding("negative commutant dimension");
    fuzz::accepted(in.name() + " -> " + out.name());
  } catch (const std::invalid_argument& e) {
    fuzz::rejected(e.what());
  }
  return 0;
}
