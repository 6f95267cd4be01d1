#include "load/load_client.h"

#include <algorithm>
#include <cmath>

#include "lib/events.h"

namespace sculpt::load {

namespace v1 = sculpt::v1;
using std::chrono::milliseconds;

namespace {

// How far behind its schedule a client may fall before it skips the slots it missed.
constexpr auto kResyncLag = milliseconds(250);

}  // namespace

// --- ErrorLog -------------------------------------------------------------------------------

void ErrorLog::add(int stage, const std::string& kind, const std::string& message,
                   std::uint64_t count) {
  std::lock_guard<std::mutex> lock(mutex_);
  total_ += count;
  by_stage_[stage] += count;
  by_kind_[kind] += count;
  if (samples_.size() < kMaxSamples) samples_.push_back(kind + ": " + message);
}

std::uint64_t ErrorLog::total() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return total_;
}

std::uint64_t ErrorLog::in_stage(int stage) const {
  std::lock_guard<std::mutex> lock(mutex_);
  const auto it = by_stage_.find(stage);
  return it == by_stage_.end() ? 0 : it->second;
}

std::map<std::string, std::uint64_t> ErrorLog::by_kind() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return by_kind_;
}

std::vector<std::string> ErrorLog::samples() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return samples_;
}

// --- ClientCounters -------------------------------------------------------------------------

ClientCounters& ClientCounters::operator+=(const ClientCounters& o) {
  events_sent += o.events_sent;
  dabs_sent += o.dabs_sent;
  strokes += o.strokes;
  bytes_out += o.bytes_out;
  acks += o.acks;
  event_errors += o.event_errors;
  deltas += o.deltas;
  snapshots += o.snapshots;
  bytes_in += o.bytes_in;
  dabs_confirmed += o.dabs_confirmed;
  unknown_dabs += o.unknown_dabs;
  late_dabs += o.late_dabs;
  missed_slots += o.missed_slots;
  max_lag_ms = std::max(max_lag_ms, o.max_lag_ms);
  return *this;
}

ClientCounters ClientCounters::operator-(const ClientCounters& o) const {
  ClientCounters d;
  d.events_sent = events_sent - o.events_sent;
  d.dabs_sent = dabs_sent - o.dabs_sent;
  d.strokes = strokes - o.strokes;
  d.bytes_out = bytes_out - o.bytes_out;
  d.acks = acks - o.acks;
  d.event_errors = event_errors - o.event_errors;
  d.deltas = deltas - o.deltas;
  d.snapshots = snapshots - o.snapshots;
  d.bytes_in = bytes_in - o.bytes_in;
  d.dabs_confirmed = dabs_confirmed - o.dabs_confirmed;
  d.unknown_dabs = unknown_dabs - o.unknown_dabs;
  d.late_dabs = late_dabs - o.late_dabs;
  d.missed_slots = missed_slots - o.missed_slots;
  d.max_lag_ms = max_lag_ms;  // note: a maximum does not subtract; the later one is kept
  return d;
}

// --- LoadClient -----------------------------------------------------------------------------

LoadClient::LoadClient(ClientSetup setup, RunContext& context)
    : setup_(std::move(setup)), context_(context), generator_(setup_.seed, setup_.strokes) {}

LoadClient::~LoadClient() {
  stop();
  if (stream_ && !stream_->ended()) stream_->cancel();
  if (consumer_.joinable()) consumer_.join();
  stream_.reset();  // joins the reader thread
}

void LoadClient::error(const std::string& kind, const std::string& message, std::uint64_t count) {
  context_.errors.add(context_.stage.load(), kind,
                      "client " + std::to_string(setup_.index) + ": " + message, count);
}

JoinOutcome LoadClient::join(milliseconds connect_timeout, milliseconds ready_timeout,
                             std::string* error_message) {
  client::ChannelOptions channel_options;
  channel_options.own_connection = true;
  channel_options.tls = setup_.tls;
  channel_options.ca_file = setup_.ca_file;
  client_ = std::make_unique<client::SessionClient>(
      client::SessionClient::connect(setup_.target, channel_options));
  client_->set_key(setup_.session_id, setup_.key);
  client_->set_operator_token(setup_.operator_token);
  if (!client_->wait_connected(connect_timeout)) {
    *error_message = "cannot connect to " + setup_.target;
    return JoinOutcome::kUnreachable;
  }
  v1::Hello hello;
  hello.set_session_id(setup_.session_id);
  hello.set_display_name("load-" + std::to_string(setup_.index));
  client::StreamOptions stream_options;
  // note: without a replica there is nothing slow to do per message, so the stream's reader
  // thread handles each one itself: one thread wake per message instead of two
  if (!setup_.keep_replica) stream_options.on_message = [this](client::Received&& r) { handle(r); };
  stream_ = client_->join(hello, stream_options);
  consumer_ = std::thread([this] { consume(); });
  const Clock::time_point deadline = Clock::now() + ready_timeout;
  std::unique_lock<std::mutex> lock(mutex_);
  cv_.wait_until(lock, deadline, [&] { return (joined_ && has_seq_) || ended_; });
  if (joined_ && has_seq_) return JoinOutcome::kOk;
  lock.unlock();
  if (!ended_) {
    *error_message =
        "no Joined and snapshot within " + std::to_string(ready_timeout.count()) + " ms";
    return JoinOutcome::kFailed;
  }
  const grpc::Status status = stream_->status().value_or(grpc::Status::OK);
  *error_message = std::string("join refused: ") + client::status_code_name(status.error_code()) +
                   " \"" + status.error_message() + "\"";
  switch (status.error_code()) {
    case grpc::StatusCode::UNAVAILABLE:
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return JoinOutcome::kUnreachable;
    case grpc::StatusCode::NOT_FOUND:
    case grpc::StatusCode::INVALID_ARGUMENT:
      return JoinOutcome::kRefused;
    default:
      return JoinOutcome::kFailed;
  }
}

void LoadClient::consume() {
  for (;;) {
    // note: with a replica-less client's handler, next_timed() only waits for the end
    std::optional<client::Received> r = stream_->next_timed(milliseconds(100));
    if (!r) {
      if (stream_->ended()) break;
      continue;
    }
    handle(*r);
  }
  const grpc::Status status = stream_->status().value_or(grpc::Status::OK);
  bool expected = false, was_joined = false;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    ended_ = true;
    expected = finishing_;
    was_joined = joined_;
  }
  cv_.notify_all();
  if (!expected && was_joined) {
    error("stream_ended", std::string("the stream ended early: ") +
                              client::status_code_name(status.error_code()) + " \"" +
                              status.error_message() + "\"");
  }
}

void LoadClient::handle(const client::Received& r) {
  const v1::ServerMessage& m = r.message;
  switch (m.message_case()) {
    case v1::ServerMessage::kJoined: {
      std::lock_guard<std::mutex> lock(mutex_);
      joined_ = true;
      break;
    }
    case v1::ServerMessage::kAck: {
      acks_.fetch_add(1, std::memory_order_relaxed);
      std::lock_guard<std::mutex> lock(mutex_);
      answered_client_seq_ = std::max(answered_client_seq_, m.ack().client_seq());
      break;
    }
    case v1::ServerMessage::kError: {
      event_errors_.fetch_add(1, std::memory_order_relaxed);
      const v1::EventError& e = m.error();
      error(std::string("event_error:") +
                client::status_code_name(static_cast<grpc::StatusCode>(e.code())),
            "event " + std::to_string(e.client_seq()) + " refused: " + e.message());
      std::lock_guard<std::mutex> lock(mutex_);
      answered_client_seq_ = std::max(answered_client_seq_, e.client_seq());
      pending_.erase(e.client_seq());  // a refused dab is never named in a delta
      break;
    }
    case v1::ServerMessage::kDelta: {
      deltas_.fetch_add(1, std::memory_order_relaxed);
      std::uint64_t unknown = 0;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        for (const std::uint64_t dab : m.delta().dabs()) {
          const auto it = pending_.find(dab);
          if (it == pending_.end()) {
            ++unknown;
            continue;
          }
          const float ms =
              std::chrono::duration<float, std::milli>(r.received_at - it->second.sent_at).count();
          const auto phase = static_cast<std::size_t>(it->second.phase);
          if (by_phase_.size() <= phase) by_phase_.resize(phase + 1);
          by_phase_[phase].push_back(ms);
          recent_.push_back(ms);
          pending_.erase(it);
        }
      }
      dabs_confirmed_.fetch_add(static_cast<std::uint64_t>(m.delta().dabs_size()) - unknown,
                                std::memory_order_relaxed);
      if (unknown > 0) {
        unknown_dabs_.fetch_add(unknown, std::memory_order_relaxed);
        error("unknown_dab",
              "a delta of seq " + std::to_string(m.delta().seq()) + " names " +
                  std::to_string(unknown) +
                  " dab numbers this client did not send (or named twice)",
              unknown);
      }
      apply_to_replica(m, m.delta().seq(), false);
      break;
    }
    case v1::ServerMessage::kSnapshot:
      snapshots_.fetch_add(1, std::memory_order_relaxed);
      apply_to_replica(m, m.snapshot().seq(), true);
      break;
    default:
      return;  // presence: nothing to count
  }
  cv_.notify_all();
}

void LoadClient::apply_to_replica(const v1::ServerMessage& m, std::uint64_t seq, bool snapshot) {
  if (setup_.keep_replica) {
    std::string why;
    bool ok = false;
    {
      std::lock_guard<std::mutex> lock(replica_mutex_);
      ok = replica_.apply(m, &why);
    }
    if (!ok) error("mirror_apply", "seq " + std::to_string(seq) + ": " + why);
  }
  std::lock_guard<std::mutex> lock(mutex_);
  // note: a snapshot may be older than what was seen (it replaces the replica)
  seen_seq_ = snapshot ? seq : std::max(seen_seq_, seq);
  has_seq_ = true;
}

bool LoadClient::send_event(v1::StrokeEvent event, bool is_dab, int phase) {
  if (write_failed_) return false;
  const std::uint64_t seq = next_client_seq_++;
  v1::ClientMessage message;
  if (is_dab) event.mutable_dab()->set_client_seq(seq);
  *message.mutable_event() = std::move(event);
  message.set_client_seq(seq);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    // note: the send time is taken before the write, which may block on flow control: that
    // wait is part of what a user would feel
    if (is_dab) pending_[seq] = Pending{Clock::now(), phase};
    last_sent_client_seq_ = seq;
  }
  const std::size_t bytes = message.ByteSizeLong();
  if (!stream_->send(message)) {
    write_failed_ = true;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      pending_.erase(seq);
      last_sent_client_seq_ = seq - 1;
    }
    error("send_failed", "the stream refused a write (it ended)");
    return false;
  }
  events_sent_.fetch_add(1, std::memory_order_relaxed);
  bytes_out_.fetch_add(bytes, std::memory_order_relaxed);
  if (is_dab) dabs_sent_.fetch_add(1, std::memory_order_relaxed);
  return true;
}

bool LoadClient::sleep_until(Clock::time_point until) {
  std::unique_lock<std::mutex> lock(mutex_);
  cv_.wait_until(lock, until, [&] { return stopping_; });
  return !stopping_;
}

void LoadClient::stop() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
  }
  cv_.notify_all();
}

void LoadClient::run_phase(const Phase& phase, double offset_fraction) {
  using Seconds = std::chrono::duration<double>;
  const double interval_s = 1.0 / phase.rate;
  const auto slot_at = [&](std::uint64_t k) {
    return phase.start + std::chrono::duration_cast<Clock::duration>(
                             Seconds((offset_fraction + static_cast<double>(k)) * interval_s));
  };
  // the first slot at or after `t`
  const auto slot_after = [&](Clock::time_point t) -> std::uint64_t {
    const double x = Seconds(t - phase.start).count() / interval_s - offset_fraction;
    return x <= 0.0 ? 0 : static_cast<std::uint64_t>(std::ceil(x));
  };
  std::uint64_t dabs = 0;
  for (std::uint64_t k = 0;;) {
    if (write_failed_ || (phase.max_dabs > 0 && dabs >= phase.max_dabs)) return;
    const Clock::time_point slot = slot_at(k);
    if (slot >= phase.end) return;
    if (!stroke_ && slot < pause_until_) {
      k = std::max(k + 1, slot_after(pause_until_));
      continue;
    }
    if (!sleep_until(slot)) return;
    const Clock::time_point now = Clock::now();
    const auto lag = now - slot;
    if (lag > kResyncLag) {  // fell behind: skip what was missed rather than burst
      const std::uint64_t resume = slot_after(now);
      missed_slots_.fetch_add(resume - k, std::memory_order_relaxed);
      k = resume;
      continue;
    }
    const std::int64_t lag_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(lag).count();
    if (lag_ns > max_lag_ns_.load(std::memory_order_relaxed))
      max_lag_ns_.store(lag_ns, std::memory_order_relaxed);
    if (Seconds(lag).count() > interval_s) late_dabs_.fetch_add(1, std::memory_order_relaxed);

    if (!stroke_) {
      stroke_ = generator_.next();
      stroke_dab_ = 0;
      strokes_.fetch_add(1, std::memory_order_relaxed);
      if (!send_event(client::make_begin(stroke_->brush, next_stroke_id_++), false, phase.index))
        return;
    }
    if (!send_event(stroke_->dabs[stroke_dab_++], true, phase.index)) return;
    ++dabs;
    if (stroke_dab_ == stroke_->dabs.size()) {
      const double pause_ms = stroke_->pause_ms;
      stroke_.reset();
      if (!send_event(client::make_end(), false, phase.index)) return;
      pause_until_ = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                        std::chrono::duration<double, std::milli>(pause_ms));
    }
    ++k;
  }
}

void LoadClient::end_open_stroke() {
  if (!stroke_) return;
  stroke_.reset();
  send_event(client::make_end(), false, context_.stage.load());
}

bool LoadClient::wait_answered(Clock::time_point deadline) {
  std::unique_lock<std::mutex> lock(mutex_);
  return cv_.wait_until(lock, deadline, [&] {
    return answered_client_seq_ >= last_sent_client_seq_ || ended_;
  }) && answered_client_seq_ >= last_sent_client_seq_;
}

bool LoadClient::wait_confirmed(Clock::time_point deadline) {
  std::unique_lock<std::mutex> lock(mutex_);
  return cv_.wait_until(lock, deadline, [&] { return pending_.empty() || ended_; }) &&
         pending_.empty();
}

bool LoadClient::wait_seq(std::uint64_t seq, Clock::time_point deadline) {
  std::unique_lock<std::mutex> lock(mutex_);
  return cv_.wait_until(lock, deadline, [&] { return seen_seq_ >= seq || ended_; }) &&
         seen_seq_ >= seq;
}

std::uint64_t LoadClient::seen_seq() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return seen_seq_;
}

std::optional<std::uint64_t> LoadClient::replica_checksum() const {
  if (!setup_.keep_replica) return std::nullopt;
  std::lock_guard<std::mutex> lock(replica_mutex_);
  return replica_.checksum();
}

std::size_t LoadClient::replica_faces() const {
  std::lock_guard<std::mutex> lock(replica_mutex_);
  return replica_.face_count();
}

void LoadClient::finish(milliseconds timeout) {
  if (!stream_) return;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    finishing_ = true;
  }
  const grpc::Status status = stream_->finish(timeout);
  if (consumer_.joinable()) consumer_.join();
  if (!status.ok()) {
    error("finish", std::string("the stream closed with ") +
                        client::status_code_name(status.error_code()) + " \"" +
                        status.error_message() + "\"");
  }
}

ClientCounters LoadClient::counters() const {
  ClientCounters c;
  c.events_sent = events_sent_.load(std::memory_order_relaxed);
  c.dabs_sent = dabs_sent_.load(std::memory_order_relaxed);
  c.strokes = strokes_.load(std::memory_order_relaxed);
  c.bytes_out = bytes_out_.load(std::memory_order_relaxed);
  c.acks = acks_.load(std::memory_order_relaxed);
  c.event_errors = event_errors_.load(std::memory_order_relaxed);
  c.deltas = deltas_.load(std::memory_order_relaxed);
  c.snapshots = snapshots_.load(std::memory_order_relaxed);
  c.bytes_in = stream_ ? stream_->received_bytes() : 0;
  c.dabs_confirmed = dabs_confirmed_.load(std::memory_order_relaxed);
  c.unknown_dabs = unknown_dabs_.load(std::memory_order_relaxed);
  c.late_dabs = late_dabs_.load(std::memory_order_relaxed);
  c.missed_slots = missed_slots_.load(std::memory_order_relaxed);
  c.max_lag_ms = static_cast<double>(max_lag_ns_.load(std::memory_order_relaxed)) / 1e6;
  return c;
}

std::uint64_t LoadClient::pending_dabs() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return pending_.size();
}

std::vector<float> LoadClient::take_recent() {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<float> out;
  out.swap(recent_);
  return out;
}

std::vector<float> LoadClient::phase_samples(int index) const {
  std::lock_guard<std::mutex> lock(mutex_);
  const auto i = static_cast<std::size_t>(index);
  return i < by_phase_.size() ? by_phase_[i] : std::vector<float>{};
}

}  // namespace sculpt::load
