// The helper thread: a second core for the latency-bound work of batch-1 inference.
//
// run_in_two(parts) runs parts(0) on the calling thread and parts(1) on one helper thread of
// the process, at the same time, and returns when both are done. It is for work of a few
// microseconds a part (the column or row halves of a batch-1 layer's product, the heads of a
// batch-1 attention), where an OpenMP region costs as much as the work: libgomp's fork and join
// each make a futex system call (several microseconds on a virtual machine), while here the
// hand-over is two cache lines. The helper spins for kHelperSpin after its last part, then
// sleeps; run_in_two never waits for a helper that is not running: asleep, it runs both parts
// on the calling thread, parts(0) first, and wakes the helper for the calls that follow; awake
// but not yet started on parts(1) when parts(0) is done (descheduled: another job or OpenMP's
// spinning threads hold the other core), it takes parts(1) back and runs it itself. Both parts also
// run on the calling thread when OpenMP allows it one thread, when it is inside a parallel region,
// when another thread is using the helper, and in the child of a fork(). So a part must give
// the same result on either thread and in either order: the parts write disjoint outputs.
//
// While a part runs, its thread's OpenMP thread count is 1: a part never opens a team (the
// other part may be running on the other core). An exception thrown by a part is rethrown by
// run_in_two after both parts have ended.
#pragma once

#include <chrono>
#include <cstdint>

namespace symflow::ad {

inline constexpr std::chrono::microseconds kHelperSpin{30};

// A non-owning reference to a callable void(int part).
class PartsRef {
 public:
  template <class F>
  explicit PartsRef(const F& f)
      : obj_(&f), call_([](const void* o, int part) { (*static_cast<const F*>(o))(part); }) {}
  void operator()(int part) const { call_(obj_, part); }

 private:
  const void* obj_;
  void (*call_)(const void*, int);
};

// Returns true if parts(1) ran on the helper.
bool run_in_two(PartsRef parts);

// Sets the calling thread's OpenMP thread count to 1 for its lifetime and restores it on every
// exit (how run_in_two runs a part, and how gemm runs a small product whole).
class OneOpenMPThread {
 public:
  OneOpenMPThread();
  ~OneOpenMPThread();
  OneOpenMPThread(const OneOpenMPThread&) = delete;
  OneOpenMPThread& operator=(const OneOpenMPThread&) = delete;

 private:
  int before_;
};

// Process totals since the start (tests and benchmarks): calls of run_in_two, and of those the
// ones whose part 1 ran on the helper.
struct HelperStats {
  int64_t calls = 0, on_helper = 0;
};
HelperStats helper_stats();

// Tests only: with `wait` set, a call whose helper is asleep or late wakes it and waits for it
// instead of running part 1 on the calling thread, so the helper runs part 1 of every call that
// may use it, whatever the machine's load.
void set_helper_wait(bool wait);

}  // namespace symflow::ad
