#include "session/thread_pool.h"

namespace sculpt::session {

ThreadPool::ThreadPool(std::size_t threads) {
  if (threads == 0) threads = 1;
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

void ThreadPool::post(Task task) {
  {
    std::lock_guard lock(mutex_);
    tasks_.push_back(std::move(task));
  }
  wake_.notify_one();
}

bool ThreadPool::has_idle_thread() {
  std::lock_guard lock(mutex_);
  return idle_ > tasks_.size();
}

void ThreadPool::run() {
  for (;;) {
    Task task;
    {
      std::unique_lock lock(mutex_);
      if (tasks_.empty() && !stopping_) {
        ++idle_;
        wake_.wait(lock, [&] { return stopping_ || !tasks_.empty(); });
        --idle_;
      }
      if (tasks_.empty()) return;  // stopping, and everything posted has run
      task = std::move(tasks_.front());
      tasks_.pop_front();
    }
    task();
  }
}

std::shared_ptr<Strand> Strand::create(ThreadPool& pool) {
  return std::shared_ptr<Strand>(new Strand(pool));
}

void Strand::post(ThreadPool::Task task) {
  bool schedule = false;
  {
    std::lock_guard lock(mutex_);
    tasks_.push_back(std::move(task));
    if (!scheduled_) schedule = scheduled_ = true;
  }
  if (schedule) pool_.post([self = shared_from_this()] { self->drain(); });
}

std::size_t Strand::pending() const {
  std::lock_guard lock(mutex_);
  return tasks_.size() + (scheduled_ ? 1 : 0);
}

std::size_t Strand::queued() const {
  std::lock_guard lock(mutex_);
  return tasks_.size();
}

void Strand::drain() {
  for (int i = 0; i < kBatch; ++i) {
    ThreadPool::Task task;
    {
      std::lock_guard lock(mutex_);
      if (tasks_.empty()) {
        scheduled_ = false;
        return;
      }
      task = std::move(tasks_.front());
      tasks_.pop_front();
    }
    task();
  }
  // note: still scheduled_; give other strands a turn before the rest of this queue
  pool_.post([self = shared_from_this()] { self->drain(); });
}

}  // namespace sculpt::session
