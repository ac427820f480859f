#include "common/dist.h"

#include <cstdlib>

namespace symflow::dist {
namespace {

class LocalCounter final : public WorkCounter {
 public:
  int64_t next() override { return n_++; }

 private:
  int64_t n_ = 0;
};

class SerialComm final : public Comm {
 public:
  int rank() const override { return 0; }
  int size() const override { return 1; }
  int local_size() const override { return 1; }
  std::string name() const override { return "serial"; }
  void allreduce_sum(float*, int64_t) override {}
  void allreduce_sum(double*, int64_t) override {}
  void allreduce_max(int64_t*, int64_t) override {}
  void allreduce_min(int64_t*, int64_t) override {}
  void barrier() override {}
  std::unique_ptr<WorkCounter> make_counter() override { return std::make_unique<LocalCounter>(); }
  [[noreturn]] void abort(int code) override { std::exit(code); }
};

}  // namespace

Comm& serial() {
  static SerialComm c;
  return c;
}

bool same_on_all_ranks(Comm& comm, int64_t value) {
  int64_t lo = value, hi = value;
  comm.allreduce_min(&lo, 1);
  comm.allreduce_max(&hi, 1);
  return lo == hi;
}

}  // namespace symflow::dist
