#include "net/stream_keepalive.h"

#include <algorithm>
#include <utility>

namespace sculpt::net {

struct StreamKeepAlive::Entry {
  std::mutex mutex;  // held while the tick runs
  std::function<void()> tick;
};

StreamKeepAlive::StreamKeepAlive(std::chrono::milliseconds idle) : idle_(idle) {
  if (idle_.count() > 0) thread_ = std::thread([this] { run(); });
}

StreamKeepAlive::~StreamKeepAlive() {
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
}

std::shared_ptr<StreamKeepAlive::Entry> StreamKeepAlive::add(std::function<void()> tick) {
  auto entry = std::make_shared<Entry>();
  entry->tick = std::move(tick);
  if (idle_.count() > 0) {
    std::lock_guard lock(mutex_);
    entries_.push_back(entry);
  }
  return entry;
}

void StreamKeepAlive::remove(const std::shared_ptr<Entry>& entry) {
  if (!entry) return;
  std::lock_guard lock(entry->mutex);
  entry->tick = nullptr;
}

void StreamKeepAlive::run() {
  const auto period = std::max(std::chrono::milliseconds(1), idle_ / 4);
  std::unique_lock lock(mutex_);
  while (!wake_.wait_for(lock, period, [this] { return stopping_; })) {
    std::vector<std::shared_ptr<Entry>> live;
    std::vector<std::weak_ptr<Entry>> kept;
    for (const std::weak_ptr<Entry>& weak : entries_) {
      if (auto entry = weak.lock()) {
        live.push_back(std::move(entry));
        kept.push_back(weak);
      }
    }
    entries_.swap(kept);
    // note: ticks run without the list's lock: a tick may start a write whose completion
    // registers or ends another stream
    lock.unlock();
    for (const auto& entry : live) {
      std::lock_guard entry_lock(entry->mutex);
      if (entry->tick) entry->tick();
    }
    live.clear();
    lock.lock();
  }
}

}  // namespace sculpt::net
