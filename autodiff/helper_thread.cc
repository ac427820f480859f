#include "autodiff/helper_thread.h"

#include <immintrin.h>
#include <omp.h>
#include <pthread.h>

#include <atomic>
#include <exception>
#include <optional>
#include <thread>

namespace symflow::ad {
namespace {

std::atomic<bool> g_forked{false};
std::atomic<bool> g_wait{false};
std::atomic<int64_t> g_calls{0}, g_on_helper{0};

// The caller publishes a job by bumping `posted_`; the helper, spinning, takes it (`taken_`),
// runs it and publishes `done_`. A caller that finds its job not taken when its own part is
// done takes it back and runs it: it never waits for a helper that is not running. Jobs are
// one at a time (`busy_`), so `taken_` goes from seq - 1 to seq exactly once, by one thread.
// After kHelperSpin without a job the helper sleeps on `bell_`. Lost wake-ups: the helper
// clears `awake_`, reads the bell, then checks `posted_` once more before it sleeps; a caller
// that posted after that check reads `awake_` false (all seq_cst) and rings, so the bell's
// value has changed and the wait returns.
class Helper {
 public:
  // Created on first use and never destroyed (no join at exit, while another static's
  // destructor might still call in). A child of fork() has no helper thread: nullptr.
  static Helper* get() {
    if (g_forked.load(std::memory_order_relaxed)) return nullptr;
    static Helper* h = [] {
      pthread_atfork(nullptr, nullptr, [] { g_forked.store(true); });
      return new Helper;
    }();
    return h;
  }
  bool try_acquire() { return !busy_.test_and_set(std::memory_order_acquire); }
  void release() { busy_.clear(std::memory_order_release); }
  bool awake() const { return awake_.load(); }
  void ring() {
    bell_.fetch_add(1);
    bell_.notify_one();
  }
  // parts(1) on the helper, parts(0) here; rethrows a part's exception after both ended.
  // Returns false if the helper had not taken parts(1) by the time parts(0) was done (it was
  // descheduled: another job or OpenMP's spinning threads hold the other core), in which case
  // the caller ran parts(1) itself rather than wait.
  bool run(const PartsRef& parts, bool may_take_back) {
    job_.emplace(parts);
    error_ = nullptr;
    const uint32_t seq = posted_.fetch_add(1) + 1;
    if (!awake_.load()) ring();
    std::exception_ptr mine;
    OneOpenMPThread one;
    try {
      parts(0);
    } catch (...) {
      mine = std::current_exception();
    }
    uint32_t untaken = seq - 1;
    const bool stolen = may_take_back && taken_.compare_exchange_strong(untaken, seq);
    if (stolen) {
      try {
        parts(1);
      } catch (...) {
        if (!mine) mine = std::current_exception();
      }
    } else {
      while (done_.load(std::memory_order_acquire) != seq) _mm_pause();
    }
    if (mine) std::rethrow_exception(mine);
    if (!stolen && error_) std::rethrow_exception(error_);
    return !stolen;
  }

 private:
  Helper() : thread_([this] { loop(); }) { thread_.detach(); }

  void loop() {
    omp_set_num_threads(1);  // this thread's OpenMP ICV: its parts never open a team
    uint32_t seen = 0;
    for (;;) {
      awake_.store(true);
      auto until = std::chrono::steady_clock::now() + kHelperSpin;
      for (int spins = 0;; ++spins) {
        const uint32_t p = posted_.load(std::memory_order_acquire);
        if (p != seen) {
          seen = p;
          // Take the job unless the caller already took it back (then job_ may already be
          // the next job's, being written: not read).
          uint32_t untaken = p - 1;
          if (taken_.compare_exchange_strong(untaken, p)) {
            try {
              (*job_)(1);
            } catch (...) {
              error_ = std::current_exception();
            }
            done_.store(p, std::memory_order_release);
          }
          until = std::chrono::steady_clock::now() + kHelperSpin;
          continue;
        }
        _mm_pause();
        if (spins % 64 == 63 && std::chrono::steady_clock::now() > until) break;
      }
      awake_.store(false);
      const uint32_t b = bell_.load();
      if (posted_.load() != seen) continue;
      bell_.wait(b);
    }
  }

  std::atomic_flag busy_ = ATOMIC_FLAG_INIT;
  alignas(64) std::atomic<uint32_t> posted_{0};
  alignas(64) std::atomic<uint32_t> taken_{0};  // the last job taken, by either thread
  alignas(64) std::atomic<uint32_t> done_{0};
  alignas(64) std::atomic<bool> awake_{false};
  std::atomic<uint32_t> bell_{0};
  std::optional<PartsRef> job_;  // written by the caller before posted_, read after it
  std::exception_ptr error_;     // written by the helper before done_, read after it
  std::thread thread_;           // last: starts once the members above exist
};

}  // namespace

OneOpenMPThread::OneOpenMPThread() : before_(omp_get_max_threads()) {
  if (before_ != 1) omp_set_num_threads(1);
}
OneOpenMPThread::~OneOpenMPThread() {
  if (before_ != 1) omp_set_num_threads(before_);
}

bool run_in_two(PartsRef parts) {
  g_calls.fetch_add(1, std::memory_order_relaxed);
  if (omp_get_max_threads() > 1 && omp_in_parallel() == 0) {
    if (Helper* h = Helper::get(); h && h->try_acquire()) {
      struct Release {
        Helper* h;
        ~Release() { h->release(); }
      } release{h};
      const bool wait = g_wait.load(std::memory_order_relaxed);
      if (h->awake() || wait) {
        const bool on_helper = h->run(parts, /*may_take_back=*/!wait);
        if (on_helper) g_on_helper.fetch_add(1, std::memory_order_relaxed);
        return on_helper;
      }
      h->ring();  // asleep: wake it for the calls that follow
    }
  }
  OneOpenMPThread one;
  parts(0);
  parts(1);
  return false;
}

HelperStats helper_stats() {
  return {g_calls.load(std::memory_order_relaxed), g_on_helper.load(std::memory_order_relaxed)};
}

void set_helper_wait(bool wait) { g_wait.store(wait); }

}  // namespace symflow::ad
