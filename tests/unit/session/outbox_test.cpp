// The coalescing outbox and the strands, on their own.

#include "session/outbox.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <functional>
#include <future>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "session/thread_pool.h"

namespace sculpt::session {
namespace {

// The outbox leaves the numbering of error codes to the transport; any map will do here.
constexpr WireCode kWireCode = [](engine::ErrorCode code) {
  return static_cast<std::int32_t>(code);
};

EncodedChunk chunk(std::uint32_t id, std::uint64_t version, std::size_t bytes) {
  return {id, version, std::make_shared<const std::string>(bytes, static_cast<char>('a' + id))};
}

TEST(Outbox, KeepsOnlyTheNewestVersionOfAChunkAndCountsItsBytes) {
  telemetry::Registry registry;
  telemetry::Gauge& gauge = registry.gauge("pending", "test");
  Outbox box({}, &gauge);
  box.push_changes(1, {chunk(1, 1, 100), chunk(2, 2, 50)}, {}, {11});
  box.push_changes(2, {chunk(1, 3, 120)}, {}, {12});
  box.push_changes(3, {chunk(1, 4, 130)}, {2}, {});
  EXPECT_EQ(box.pending_chunk_bytes(), 130u);
  EXPECT_EQ(gauge.value(), 130.0);
  std::vector<v1::ServerMessage> out;
  ASSERT_TRUE(box.take(out, kWireCode));
  ASSERT_EQ(out.size(), 1u);
  const v1::Delta& d = out[0].delta();
  EXPECT_EQ(d.seq(), 3u);
  ASSERT_EQ(d.updates_size(), 1);
  EXPECT_EQ(d.updates(0).chunk_id(), 1u);
  EXPECT_EQ(d.updates(0).version(), 4u);
  EXPECT_EQ(d.updates(0).draco().size(), 130u);
  ASSERT_EQ(d.removed_chunks_size(), 1);
  EXPECT_EQ(d.removed_chunks(0), 2u);
  EXPECT_EQ(std::vector<std::uint64_t>(d.dabs().begin(), d.dabs().end()),
            (std::vector<std::uint64_t>{11, 12}));
  EXPECT_EQ(gauge.value(), 0.0);
  EXPECT_FALSE(box.take(out, kWireCode));
}

TEST(Outbox, AnUpdateAfterARemovalRevivesTheChunk) {
  Outbox box;
  box.push_changes(1, {}, {5}, {});
  box.push_changes(2, {chunk(5, 9, 10)}, {}, {});
  std::vector<v1::ServerMessage> out;
  ASSERT_TRUE(box.take(out, kWireCode));
  EXPECT_EQ(out[0].delta().updates_size(), 1);
  EXPECT_EQ(out[0].delta().removed_chunks_size(), 0);
}

TEST(Outbox, ASnapshotSupersedesPendingUpdatesAndComesFirst) {
  telemetry::Registry registry;
  telemetry::Gauge& gauge = registry.gauge("pending", "test");
  Outbox box({}, &gauge);
  box.push_changes(1, {chunk(1, 1, 100)}, {}, {});
  auto snap = std::make_shared<v1::Snapshot>();
  snap->set_seq(7);
  v1::ChunkUpdate* u = snap->add_chunks();
  u->set_chunk_id(3);
  u->set_draco(std::string(40, 'x'));
  box.push_snapshot(snap);
  EXPECT_EQ(box.pending_chunk_bytes(), 40u);
  box.push_changes(8, {chunk(3, 2, 30)}, {}, {});
  box.push_ack(8, 99);
  EXPECT_EQ(gauge.value(), 70.0);
  std::vector<v1::ServerMessage> out;
  ASSERT_TRUE(box.take(out, kWireCode));
  ASSERT_EQ(out.size(), 3u);
  EXPECT_TRUE(out[0].has_snapshot());
  ASSERT_TRUE(out[1].has_delta());
  EXPECT_EQ(out[1].delta().updates_size(), 1);  // only what came after the snapshot
  EXPECT_TRUE(out[2].has_ack());
  EXPECT_EQ(gauge.value(), 0.0);
}

TEST(Outbox, AcksAndErrorsAreBoundedAndTheOldestDropped) {
  OutboxLimits limits;
  limits.max_acks = 3;
  limits.max_errors = 2;
  Outbox box(limits);
  for (int i = 1; i <= 5; ++i) box.push_ack(i, 100 + i);
  for (int i = 1; i <= 4; ++i) box.push_error(engine::invalid_argument("bad"), 200 + i);
  EXPECT_EQ(box.dropped(), 4u);
  std::vector<v1::ServerMessage> out;
  ASSERT_TRUE(box.take(out, kWireCode));
  ASSERT_EQ(out.size(), 5u);
  EXPECT_EQ(out[0].ack().client_seq(), 103u);
  EXPECT_EQ(out[2].ack().client_seq(), 105u);
  EXPECT_EQ(out[3].error().client_seq(), 203u);
}

TEST(Outbox, FinishedOnlyOnceClosedAndDrainedAndPushesAfterCloseAreIgnored) {
  Outbox box;
  std::atomic<int> wakes{0};
  box.set_wake([&] { ++wakes; });
  box.push_ack(1, 1);
  box.close(engine::unavailable("server shutting down"));
  box.push_ack(2, 2);
  engine::Status closing;
  EXPECT_FALSE(box.finished(&closing));
  std::vector<v1::ServerMessage> out;
  ASSERT_TRUE(box.take(out, kWireCode));
  EXPECT_EQ(out.size(), 1u);
  EXPECT_TRUE(box.finished(&closing));
  EXPECT_EQ(closing.code(), engine::ErrorCode::kUnavailable);
  EXPECT_EQ(closing.message(), "server shutting down");
  EXPECT_GE(wakes.load(), 2);  // set_wake itself, the ack, the close
  box.clear_wake();
  const int before = wakes.load();
  box.push_presence(std::make_shared<v1::Presence>());
  EXPECT_EQ(wakes.load(), before);
}

TEST(Strand, RunsTasksInOrderOneAtATimeWhileStrandsRunInParallel) {
  ThreadPool pool(4);
  auto a = Strand::create(pool), b = Strand::create(pool);
  std::vector<int> order_a;
  std::atomic<int> inside_a{0}, max_inside_a{0};
  std::atomic<bool> b_ran_while_a_busy{false};
  std::promise<void> a_started;
  std::promise<void> release_a;
  auto release = release_a.get_future().share();
  a->post([&, release] {
    a_started.set_value();
    release.wait();  // a is busy: b must still run
  });
  a_started.get_future().wait();
  std::promise<void> b_done;
  b->post([&] {
    b_ran_while_a_busy = true;
    b_done.set_value();
  });
  EXPECT_EQ(b_done.get_future().wait_for(std::chrono::seconds(5)), std::future_status::ready);
  release_a.set_value();
  // from several threads; each thread's own posts keep their order
  std::vector<std::thread> posters;
  std::mutex m;
  for (int t = 0; t < 3; ++t) {
    posters.emplace_back([&, t] {
      for (int i = 0; i < 200; ++i) {
        a->post([&, t, i] {
          const int now = ++inside_a;
          max_inside_a = std::max(max_inside_a.load(), now);
          {
            std::lock_guard lock(m);
            order_a.push_back(t * 1000 + i);
          }
          --inside_a;
        });
      }
    });
  }
  for (auto& p : posters) p.join();
  std::promise<void> drained;
  a->post([&] { drained.set_value(); });
  ASSERT_EQ(drained.get_future().wait_for(std::chrono::seconds(10)), std::future_status::ready);
  EXPECT_TRUE(b_ran_while_a_busy);
  EXPECT_EQ(max_inside_a.load(), 1);
  ASSERT_EQ(order_a.size(), 600u);
  int last[3] = {-1, -1, -1};
  for (int v : order_a) {
    const int t = v / 1000, i = v % 1000;
    EXPECT_GT(i, last[t]);
    last[t] = i;
  }
}

TEST(ThreadPool, HasAnIdleThreadOnlyWhileOneWaitsForWork) {
  ThreadPool pool(2);
  const auto eventually = [&](bool want) {
    for (int i = 0; i < 2000 && pool.has_idle_thread() != want; ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    return pool.has_idle_thread() == want;
  };
  EXPECT_TRUE(eventually(true));
  std::promise<void> release;
  std::shared_future<void> released = release.get_future().share();
  std::atomic<int> running{0};
  for (int i = 0; i < 2; ++i)
    pool.post([&, released] {
      ++running;
      released.wait();
    });
  for (int i = 0; i < 2000 && running.load() < 2; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  ASSERT_EQ(running.load(), 2);
  EXPECT_FALSE(pool.has_idle_thread());  // both threads hold a task
  release.set_value();
  EXPECT_TRUE(eventually(true));
}

// Holds a pool's only thread until released, so that what is posted meanwhile queues up.
class Blocker {
 public:
  explicit Blocker(ThreadPool& pool) {
    std::promise<void> started;
    pool.post([&started, release = release_.get_future().share()] {
      started.set_value();
      release.wait();
    });
    started.get_future().wait();
  }
  void release() { release_.set_value(); }

 private:
  std::promise<void> release_;
};

// Records the order in which tasks ran, from any thread.
struct RunOrder {
  std::mutex mutex;
  std::vector<std::string> names;
  std::function<void()> task(std::string name) {
    return [this, name = std::move(name)] {
      std::lock_guard lock(mutex);
      names.push_back(name);
    };
  }
};

TEST(ThreadPool, UrgentTasksRunBeforeQueuedNewWorkInTheirOwnOrder) {
  ThreadPool pool(1);
  RunOrder order;
  Blocker blocker(pool);
  pool.post(order.task("n1"));
  pool.post(order.task("n2"));
  pool.post_urgent(order.task("u1"));
  pool.post_urgent(order.task("u2"));
  std::promise<void> done;
  pool.post([&] { done.set_value(); });
  blocker.release();
  ASSERT_EQ(done.get_future().wait_for(std::chrono::seconds(10)), std::future_status::ready);
  EXPECT_EQ(order.names, (std::vector<std::string>{"u1", "u2", "n1", "n2"}));
}

TEST(ClaimableTask, ThePosterRunsWorkNoPoolThreadHasStarted) {
  // the pool's only thread is busy: waiting for it would never end if it waited on us
  ThreadPool pool(1);
  Blocker blocker(pool);
  std::atomic<int> runs{0};
  std::thread::id ran_on;
  const auto task = ClaimableTask::post_urgent(pool, [&] {
    ++runs;
    ran_on = std::this_thread::get_id();
  });
  task->run_or_wait();
  EXPECT_EQ(runs.load(), 1);
  EXPECT_EQ(ran_on, std::this_thread::get_id());
  blocker.release();
  std::promise<void> drained;
  pool.post([&] { drained.set_value(); });
  ASSERT_EQ(drained.get_future().wait_for(std::chrono::seconds(10)), std::future_status::ready);
  EXPECT_EQ(runs.load(), 1);  // the pool's claim found it taken
}

TEST(ClaimableTask, ThePosterWaitsForWorkAPoolThreadHasStarted) {
  ThreadPool pool(1);
  std::promise<void> started;
  std::promise<void> release;
  std::atomic<bool> finished{false};
  const auto task = ClaimableTask::post_urgent(pool, [&] {
    started.set_value();
    release.get_future().wait();
    finished = true;
  });
  started.get_future().wait();
  std::thread releaser([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    release.set_value();
  });
  task->run_or_wait();  // returns only once the pool thread has finished it
  EXPECT_TRUE(finished.load());
  releaser.join();
}

TEST(Strand, AnUrgentTaskRunsBeforeTheQueuedOnesAndTheStrandBeforeOtherStrands) {
  ThreadPool pool(1);
  auto s = Strand::create(pool), other = Strand::create(pool);
  RunOrder order;
  Blocker blocker(pool);
  other->post(order.task("other"));
  s->post(order.task("a"));
  s->post([&] {
    order.task("b")();
    // posted while the strand runs: after this task, the urgent one first
    s->post(order.task("d"));
    s->post_urgent(order.task("c"));
  });
  s->post_urgent(order.task("u1"));
  s->post_urgent(order.task("u2"));
  EXPECT_EQ(s->queued(), 4u);
  std::promise<void> done;
  pool.post([&] { done.set_value(); });
  blocker.release();
  ASSERT_EQ(done.get_future().wait_for(std::chrono::seconds(10)), std::future_status::ready);
  // s's urgent turn ran ahead of `other`'s turn, posted first; the normal turn s posted
  // before it found the strand empty
  EXPECT_EQ(order.names, (std::vector<std::string>{"u1", "u2", "a", "b", "c", "d", "other"}));
  EXPECT_EQ(s->pending(), 0u);
  EXPECT_EQ(other->pending(), 0u);
}

}  // namespace
}  // namespace sculpt::session
