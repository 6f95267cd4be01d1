// The pool's fairness rules (session/thread_pool.h): heavy tasks never take the last thread,
// light work passes heavy work that waits for it, a strand runs at most one heavy task per
// turn and keeps its order. No timing: the tests hold tasks on latches, every wait bounded.

#include "session/thread_pool.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <future>
#include <mutex>
#include <vector>

namespace sculpt::session {
namespace {

using std::chrono::seconds;

// A gate the test opens; tasks block on it (bounded, so a bug fails instead of hanging).
struct Gate {
  std::promise<void> promise;
  std::shared_future<void> future = promise.get_future().share();
  void open() { promise.set_value(); }
  bool wait() const { return future.wait_for(seconds(10)) == std::future_status::ready; }
};

TEST(ThreadPool, HeavyTasksLeaveOneThreadForLightWork) {
  ThreadPool pool(2);
  ASSERT_EQ(pool.heavy_limit(), 1u);
  Gate gate;
  std::atomic<int> heavy_running{0}, heavy_max{0}, heavy_done{0};
  for (int i = 0; i < 3; ++i) {
    pool.post(
        [&] {
          heavy_max = std::max(heavy_max.load(), ++heavy_running);
          gate.wait();
          --heavy_running;
          ++heavy_done;
        },
        /*heavy=*/true);
  }
  // three heavy tasks queued ahead of it: the light one still runs on the other thread
  std::promise<void> light;
  pool.post([&] { light.set_value(); });
  EXPECT_EQ(light.get_future().wait_for(seconds(10)), std::future_status::ready)
      << "a light task waited behind heavy ones";
  EXPECT_EQ(heavy_done.load(), 0);
  gate.open();
  for (int i = 0; i < 1000 && heavy_done < 3; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_EQ(heavy_done.load(), 3);
  EXPECT_EQ(heavy_max.load(), 1) << "two heavy tasks ran at once on a two-thread pool";
}

TEST(ThreadPool, OneThreadRunsHeavyTasksToo) {
  ThreadPool pool(1);
  std::promise<void> done;
  pool.post([&] { done.set_value(); }, /*heavy=*/true);
  EXPECT_EQ(done.get_future().wait_for(seconds(10)), std::future_status::ready);
}

TEST(Strand, AnotherStrandsTaskRunsBetweenTwoHeavyTasksOfOne) {
  ThreadPool pool(1);  // one thread: the order of turns is the whole story
  auto busy = Strand::create(pool);
  auto other = Strand::create(pool);
  Gate gate;
  std::mutex m;
  std::vector<std::string> order;
  const auto note = [&](std::string what) {
    std::lock_guard lock(m);
    order.push_back(std::move(what));
  };
  // hold the thread so that everything below is queued before anything runs
  pool.post([&] { gate.wait(); });
  busy->post([&] { note("busy 1"); }, /*heavy=*/true);
  busy->post([&] { note("busy 2"); }, /*heavy=*/true);
  busy->post([&] { note("busy 3"); });
  other->post([&] { note("other"); });
  std::promise<void> all;
  busy->post([&] { all.set_value(); });
  gate.open();
  ASSERT_EQ(all.get_future().wait_for(seconds(10)), std::future_status::ready);
  std::lock_guard lock(m);
  EXPECT_EQ(order, (std::vector<std::string>{"busy 1", "other", "busy 2", "busy 3"}))
      << "a strand's turn ran a second heavy task before the other strand's turn";
}

}  // namespace
}  // namespace sculpt::session
