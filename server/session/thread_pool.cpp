#include "session/thread_pool.h"

#include <algorithm>

namespace sculpt::session {

ThreadPool::ThreadPool(std::size_t threads) {
  if (threads == 0) threads = 1;
  heavy_limit_ = threads > 1 ? threads - 1 : 1;
  threads_.reserve(threads);
  for (std::size_t i = 0; i < threads; ++i) threads_.emplace_back([this] { run(); });
}

ThreadPool::~ThreadPool() {
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
  }
  wake_.notify_all();
  for (std::thread& t : threads_) t.join();
}

void ThreadPool::post(Task task, bool heavy) {
  {
    std::lock_guard lock(mutex_);
    tasks_.push_back({std::move(task), heavy});
    if (heavy) ++heavy_queued_;
  }
  wake_.notify_one();
}

void ThreadPool::post_urgent(Task task) {
  {
    std::lock_guard lock(mutex_);
    urgent_.push_back(std::move(task));
  }
  wake_.notify_one();
}

bool ThreadPool::has_idle_thread() {
  std::lock_guard lock(mutex_);
  return idle_ > runnable();
}

std::size_t ThreadPool::runnable() const {
  const std::size_t heavy_room = heavy_limit_ > heavy_running_ ? heavy_limit_ - heavy_running_ : 0;
  return urgent_.size() + (tasks_.size() - heavy_queued_) + std::min(heavy_queued_, heavy_room);
}

std::deque<ThreadPool::Entry>::iterator ThreadPool::next_runnable() {
  const bool heavy_ok = heavy_running_ < heavy_limit_;
  for (auto it = tasks_.begin(); it != tasks_.end(); ++it)
    if (!it->heavy || heavy_ok) return it;
  return tasks_.end();
}

void ThreadPool::run() {
  for (;;) {
    Task task;
    bool heavy = false;
    {
      std::unique_lock lock(mutex_);
      const auto none = [&] { return urgent_.empty() && next_runnable() == tasks_.end(); };
      if (none() && !(stopping_ && tasks_.empty())) {
        ++idle_;
        wake_.wait(lock, [&] { return !none() || (stopping_ && tasks_.empty()); });
        --idle_;
      }
      if (urgent_.empty() && tasks_.empty()) return;  // stopping, and everything posted has run
      if (!urgent_.empty()) {
        task = std::move(urgent_.front());
        urgent_.pop_front();
      } else {
        const auto it = next_runnable();
        task = std::move(it->task);
        heavy = it->heavy;
        tasks_.erase(it);
        if (heavy) {
          --heavy_queued_;
          ++heavy_running_;
        }
      }
    }
    task();
    if (heavy) {
      task = nullptr;
      {
        std::lock_guard lock(mutex_);
        --heavy_running_;
      }
      // note: a heavy task queued behind the limit may start now
      wake_.notify_all();
    }
  }
}

std::shared_ptr<Strand> Strand::create(ThreadPool& pool) {
  return std::shared_ptr<Strand>(new Strand(pool));
}

void Strand::post(ThreadPool::Task task, bool heavy) {
  std::lock_guard lock(mutex_);
  tasks_.push_back({std::move(task), heavy});
  schedule(/*urgent=*/false);
}

void Strand::post_urgent(ThreadPool::Task task) {
  std::lock_guard lock(mutex_);
  tasks_.insert(tasks_.begin() + static_cast<std::ptrdiff_t>(urgent_queued_),
                Entry{std::move(task), false});
  ++urgent_queued_;
  schedule(/*urgent=*/true);
}

void Strand::schedule(bool urgent) {
  if (running_) return;  // the running turn takes the new task (and re-posts if it must)
  if (urgent_turn_posted_ || (!urgent && normal_turn_posted_)) return;
  // note: an urgent turn may join a normal one still waiting on the pool; whichever starts
  // first runs the tasks, the other finds the strand running or empty and returns
  if (urgent) {
    urgent_turn_posted_ = true;
    pool_.post_urgent(
        [self = shared_from_this()] { self->drain(/*urgent=*/true, /*heavy=*/false); });
  } else {
    normal_turn_posted_ = true;
    const bool heavy = tasks_.front().heavy;
    pool_.post([self = shared_from_this(), heavy] { self->drain(/*urgent=*/false, heavy); }, heavy);
  }
}

std::size_t Strand::pending() const {
  std::lock_guard lock(mutex_);
  return tasks_.size() + (running_ ? 1 : 0);
}

std::size_t Strand::queued() const {
  std::lock_guard lock(mutex_);
  return tasks_.size();
}

void Strand::drain(bool urgent, bool heavy) {
  std::unique_lock lock(mutex_);
  (urgent ? urgent_turn_posted_ : normal_turn_posted_) = false;
  if (running_) return;
  running_ = true;
  const auto started = std::chrono::steady_clock::now();
  for (int i = 0; i < kBatch && !tasks_.empty(); ++i) {
    // a heavy task runs only first in a heavy turn: else the turn ends and a heavy one is
    // posted for it
    const bool task_heavy = tasks_.front().heavy;
    if (task_heavy && (i > 0 || !heavy)) break;
    ThreadPool::Task task = std::move(tasks_.front().task);
    tasks_.pop_front();
    if (urgent_queued_ > 0) --urgent_queued_;
    lock.unlock();
    task();
    task = nullptr;  // note: its captures die outside the lock (a destructor may post here)
    lock.lock();
    if (task_heavy || std::chrono::steady_clock::now() - started >= kSlice) break;
  }
  running_ = false;
  // note: a full turn gives the other strands a turn before the rest of this queue
  if (!tasks_.empty()) schedule(/*urgent=*/urgent_queued_ > 0);
}

std::shared_ptr<ClaimableTask> ClaimableTask::post_urgent(ThreadPool& pool, ThreadPool::Task work,
                                                          bool heavy) {
  std::shared_ptr<ClaimableTask> task(new ClaimableTask(std::move(work)));
  if (heavy)
    pool.post([task] { task->claim_and_run(); }, /*heavy=*/true);
  else
    pool.post_urgent([task] { task->claim_and_run(); });
  return task;
}

bool ClaimableTask::claim_and_run() {
  if (claimed_.exchange(true)) return false;
  work_();
  work_ = nullptr;
  {
    std::lock_guard lock(mutex_);
    finished_ = true;
  }
  finished_cv_.notify_all();
  return true;
}

void ClaimableTask::run_or_wait() {
  if (claim_and_run()) return;
  std::unique_lock lock(mutex_);
  finished_cv_.wait(lock, [&] { return finished_; });
}

}  // namespace sculpt::session
