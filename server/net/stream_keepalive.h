#pragma once
// StreamKeepAlive: one thread that makes every open gRPC stream write a KeepAlive message
// when it has written nothing for `idle` (ParticipantDriver::keep_alive), so that a proxy in
// front sees it active. HTTP/2 PINGs are not enough: HAProxy answers them itself and ends a
// stream that carried no data for its client or server timeout (measured: a Watch through
// `timeout server 3s` ended after 3 s with a PING every second; docs/cluster.md, "Routing").
// WebSockets need none of this: their pings are frames in the proxy's tunnel.
//
//   StreamKeepAlive keepalive(std::chrono::seconds(20));
//   auto entry = keepalive.add([&driver] { driver.keep_alive(std::chrono::seconds(20)); });
//   ...
//   keepalive.remove(entry);  // returns once no tick of it runs; none runs after
//
// Ticks run on the keepalive thread every idle / 4, so a stream stays silent for at most
// 1.25 x idle. Thread-safe.

#include <chrono>
#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

namespace sculpt::net {

class StreamKeepAlive {
 public:
  struct Entry;

  // `idle` zero: no thread; add() registers nothing that ever runs.
  explicit StreamKeepAlive(std::chrono::milliseconds idle);
  // Stops and joins the thread.
  ~StreamKeepAlive();
  StreamKeepAlive(const StreamKeepAlive&) = delete;
  StreamKeepAlive& operator=(const StreamKeepAlive&) = delete;

  std::chrono::milliseconds idle() const { return idle_; }
  // Registers `tick`: it runs on the keepalive thread every idle / 4 until remove().
  std::shared_ptr<Entry> add(std::function<void()> tick);
  // Unregisters: returns once a tick of it that is running has returned; none starts after.
  // Null is ignored.
  void remove(const std::shared_ptr<Entry>& entry);

 private:
  void run();

  const std::chrono::milliseconds idle_;
  std::mutex mutex_;
  std::condition_variable wake_;
  bool stopping_ = false;
  std::vector<std::weak_ptr<Entry>> entries_;
  std::thread thread_;
};

}  // namespace sculpt::net
