#pragma once
// A fixed pool of worker threads and strands on it (docs/server.md, "A session": one strand per
// session). A strand runs its tasks one at a time, in the order they were posted (urgent
// ones ahead of the queued ones), on whichever pool thread is free: the events of one
// session are applied in arrival order while many sessions run in parallel.
//
// Two lanes: work that finishes something already under way (a flush's encode, its
// landing) runs before queued new work. A dab crosses the pool three times on its way out
// (applied, encoded, landed); under load each crossing would otherwise wait behind every new
// event queued meanwhile, so the oldest dabs would wait the longest.
//
// Heavy work (a dab estimated above SessionOptions::heavy_dab_ms) never takes the last
// thread: at most size() - 1 heavy tasks run at once (1 on a one-thread pool), so however many
// expensive dabs are queued, one thread is always left for the cheap work of every other
// session, which then waits behind at most one cheap task instead of one expensive dab.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

namespace sculpt::session {

class ThreadPool {
 public:
  using Task = std::function<void()>;

  explicit ThreadPool(std::size_t threads);
  // Runs every task already posted, then joins the threads.
  ~ThreadPool();
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  // `heavy`: counts against the heavy limit (above); it keeps its place in the queue, and
  // light tasks posted after it may pass it while the limit is reached.
  void post(Task task, bool heavy = false);
  // Runs before every task posted with post() that has not started yet.
  void post_urgent(Task task);
  std::size_t size() const { return threads_.size(); }
  // How many heavy tasks may run at once: size() - 1, at least 1.
  std::size_t heavy_limit() const { return heavy_limit_; }
  // True when a thread is waiting for work that no posted task will take first: work
  // posted now would start at once (a hint; it may be stale when acted on).
  bool has_idle_thread();

 private:
  struct Entry {
    Task task;
    bool heavy = false;
  };
  void run();
  // The first task a thread may start now (mutex_ held): urgent, else the oldest light one
  // or the oldest heavy one while under the limit. tasks_.end() when none.
  std::deque<Entry>::iterator next_runnable();
  std::size_t runnable() const;  // how many tasks could start now (mutex_ held)

  std::mutex mutex_;
  std::condition_variable wake_;
  std::deque<Task> urgent_;
  std::deque<Entry> tasks_;
  std::size_t heavy_queued_ = 0;   // heavy entries in tasks_
  std::size_t heavy_running_ = 0;  // heavy tasks started and not finished
  std::size_t heavy_limit_ = 1;
  bool stopping_ = false;
  std::size_t idle_ = 0;  // threads waiting in run()
  std::vector<std::thread> threads_;
};

// Tasks posted to one strand never run concurrently and run in posting order, except that
// an urgent task goes ahead of the tasks still queued. Cheap: a queue and a few flags; it
// holds no thread. A strand's turn on a pool thread runs its tasks for at most a time slice
// (kSlice, or kBatch tasks) and at most one heavy task, then re-posts itself behind the other
// strands' work: sessions take turns, and one session's backlog delays another's task by at
// most one task of its own.
class Strand : public std::enable_shared_from_this<Strand> {
 public:
  static std::shared_ptr<Strand> create(ThreadPool& pool);

  // `heavy`: an expensive task (ThreadPool::post's heavy lane): a turn runs it first or not
  // at all.
  void post(ThreadPool::Task task, bool heavy = false);
  // Runs `task` before the strand's queued tasks (after urgent ones queued earlier, and
  // after the one running), and the strand's next turn before the pool's new work.
  void post_urgent(ThreadPool::Task task);
  // Tasks posted and not yet finished (for tests and metrics).
  std::size_t pending() const;
  // Tasks posted and not yet started: 0 inside a task means nothing is waiting behind it.
  std::size_t queued() const;

 private:
  struct Entry {
    ThreadPool::Task task;
    bool heavy = false;
  };
  explicit Strand(ThreadPool& pool) : pool_(pool) {}
  // Runs a turn of tasks unless another turn runs already; `urgent`: posted with
  // post_urgent; `heavy`: posted to the pool's heavy lane (only such a turn runs a heavy task).
  void drain(bool urgent, bool heavy);
  // Posts a turn if none will pick up the queued tasks (mutex_ held); an urgent one also
  // when only a normal one waits on the pool. A normal turn goes to the heavy lane when the
  // task it will start with is heavy.
  void schedule(bool urgent);

  static constexpr int kBatch = 64;                         // tasks per turn at most
  static constexpr std::chrono::microseconds kSlice{2000};  // a turn's time, at most (+1 task)
  ThreadPool& pool_;
  mutable std::mutex mutex_;
  std::deque<Entry> tasks_;        // urgent ones first
  std::size_t urgent_queued_ = 0;  // how many of tasks_ (a prefix) are urgent
  bool running_ = false;           // a turn is running
  // drain() tasks on the pool, not started (at most one of each)
  bool normal_turn_posted_ = false;
  bool urgent_turn_posted_ = false;
};

// Work handed to the pool that the thread handing it off may still do itself: whoever
// claims it first runs it, exactly once. A pool thread claims it when it gets to it; the
// poster claims it in run_or_wait() if no pool thread has started it by then. So the poster
// never waits on work that nobody has started, and threads that wait on each other's
// hand-offs cannot deadlock the pool (every pool thread could be waiting like this one).
class ClaimableTask {
 public:
  // Posts `work` to `pool`'s urgent lane (it finishes something under way); `heavy` work to
  // its heavy lane instead (it must not take the last thread: ThreadPool).
  static std::shared_ptr<ClaimableTask> post_urgent(ThreadPool& pool, ThreadPool::Task work,
                                                    bool heavy = false);

  // Runs the work on this thread unless a pool thread has claimed it, then waits until it
  // has finished. Called by the poster, at most once.
  void run_or_wait();

 private:
  explicit ClaimableTask(ThreadPool::Task work) : work_(std::move(work)) {}
  bool claim_and_run();  // false: claimed already

  ThreadPool::Task work_;  // released once run (its captures may own the poster)
  std::atomic<bool> claimed_{false};
  std::mutex mutex_;
  std::condition_variable finished_cv_;
  bool finished_ = false;
};

}  // namespace sculpt::session
