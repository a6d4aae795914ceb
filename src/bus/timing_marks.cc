#include "bus/timing_marks.h"

#include <atomic>
#include <chrono>
#include <mutex>

namespace plumb::bus::timing {
namespace {

std::atomic<bool> g_enabled{false};
std::array<std::atomic<int64_t>, kMarkCount> g_marks{};
std::mutex g_mutex;
Breakdown g_sum;  // sums until breakdown() divides

const char* const kNames[kMarkCount] = {"client send",      "bridge start",      "bridge sent",
                                        "request wire end", "request delivered", "reply wire start",
                                        "reply first sent", "reply wire end",    "reply last sent",
                                        "bridge complete",  "bridge posted",     "client answer",
                                        "client stored"};

void close_previous(int64_t now) {
  std::lock_guard<std::mutex> lock(g_mutex);
  const int64_t send = g_marks[kClientSend].load();
  const int64_t stored = g_marks[kClientStored].load();
  if (send <= 0 || stored <= send) return;  // the previous transaction did not complete
  for (int i = 1; i < kMarkCount; ++i) {
    g_sum.intervals_ms[i] += (g_marks[i].load() - g_marks[i - 1].load()) * 1e-6;
  }
  g_sum.intervals_ms[0] += (now - stored) * 1e-6;
  g_sum.send_to_stored_ms += (stored - send) * 1e-6;
  ++g_sum.transactions;
}

}  // namespace

void enable(bool on) { g_enabled.store(on, std::memory_order_relaxed); }
bool enabled() { return g_enabled.load(std::memory_order_relaxed); }

int64_t steady_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

void mark_at(Mark m, int64_t t_ns) {
  if (!enabled()) return;
  if (m == kClientSend) close_previous(t_ns);
  g_marks[m].store(t_ns);
}

void mark(Mark m) {
  if (enabled()) mark_at(m, steady_ns());
}

Breakdown breakdown() {
  std::lock_guard<std::mutex> lock(g_mutex);
  Breakdown b = g_sum;
  if (b.transactions > 0) {
    for (double& v : b.intervals_ms) v /= static_cast<double>(b.transactions);
    b.send_to_stored_ms /= static_cast<double>(b.transactions);
  }
  return b;
}

void reset() {
  std::lock_guard<std::mutex> lock(g_mutex);
  g_sum = Breakdown{};
  for (auto& m : g_marks) m.store(0);
}

std::string interval_name(int i) {
  const int from = i == 0 ? kMarkCount - 1 : i - 1;
  return std::string(kNames[from]) + " -> " + kNames[i];
}

}  // namespace plumb::bus::timing
