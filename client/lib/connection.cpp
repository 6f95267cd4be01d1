#include "lib/connection.h"

#include <algorithm>
#include <cstdio>
#include <thread>
#include <utility>

namespace sculpt::client {

namespace v1 = sculpt::v1;
using std::chrono::milliseconds;
using Clock = std::chrono::steady_clock;

namespace {

// How long one pump waits for a message before it re-checks close / drop requests.
constexpr milliseconds kPollInterval{50};

// Stream ends that look like a network or server failure, not like an answer.
bool is_retryable(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::UNAVAILABLE:
    case grpc::StatusCode::CANCELLED:
    case grpc::StatusCode::UNKNOWN:
    case grpc::StatusCode::INTERNAL:
    case grpc::StatusCode::ABORTED:
      return true;
    default:
      return false;
  }
}

std::string describe_status(const grpc::Status& s) {
  return std::string(status_code_name(s.error_code())) + ": " + s.error_message();
}

milliseconds ms_until(Clock::time_point t) {
  return std::chrono::duration_cast<milliseconds>(t - Clock::now());
}

double ms_between(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

std::string hex(std::uint64_t v) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(v));
  return buf;
}

bool dab_settled(const EventOutcome& o) {
  return o.delta_at.has_value() || o.delta_missed || o.kind == EventOutcome::kRefused ||
         o.kind == EventOutcome::kLost;
}

}  // namespace

const char* connection_state_name(ConnectionState state) {
  switch (state) {
    case ConnectionState::kLive:
      return "live";
    case ConnectionState::kReconnecting:
      return "reconnecting";
    case ConnectionState::kClosed:
      return "closed";
    case ConnectionState::kFailed:
      return "failed";
  }
  return "unknown";
}

// One Join or Watch stream on its own channel.
struct Connection::Stream {
  explicit Stream(SessionClient c) : client(std::move(c)) {}
  detail::StreamBase& base() {
    return join ? static_cast<detail::StreamBase&>(*join)
                : static_cast<detail::StreamBase&>(*watch);
  }

  SessionClient client;
  std::unique_ptr<JoinStream> join;
  std::unique_ptr<WatchStream> watch;
  std::uint64_t resume_after_seq = 0;
  bool joined = false;
  bool got_mesh = false;            // the first Snapshot or Delta arrived
  bool resumed_with_delta = false;  // ... and it was a Delta answering resume_after_seq
  bool cancelled_by_us = false;     // simulate_drop()
};

Connection::Connection(ConnectionOptions options)
    : options_(std::move(options)), next_client_seq_(options_.first_client_seq) {}

std::unique_ptr<Connection> Connection::open(const ConnectionOptions& options,
                                             grpc::Status* status) {
  std::unique_ptr<Connection> c(new Connection(options));
  const auto give_up_at = Clock::now() + options.open_timeout;
  for (int failed = 0;; ++failed) {
    grpc::Status st;
    bool reached = false;
    const milliseconds left = std::max(milliseconds(100), ms_until(give_up_at));
    if (c->attach(0, left, &st, &reached)) break;
    // note: only a target that answered "not here, not now" is worth asking again
    const milliseconds delay = backoff_delay(options.reconnect, failed);
    if (st.error_code() != grpc::StatusCode::UNAVAILABLE || !reached ||
        Clock::now() + delay >= give_up_at) {
      if (status) *status = st;
      return nullptr;
    }
    write_log(options.log, "sculpt: session " + options.session_id +
                               ": open: " + describe_status(st) + "; retrying in " +
                               std::to_string(delay.count()) + " ms");
    std::this_thread::sleep_for(delay);
  }
  c->thread_ = std::thread([raw = c.get()] { raw->run(); });
  if (status) *status = grpc::Status::OK;
  return c;
}

Connection::~Connection() { close(); }

// --- the thread ------------------------------------------------------------------------------

std::shared_ptr<Connection::Stream> Connection::attach(std::uint64_t resume_after_seq,
                                                       milliseconds timeout, grpc::Status* status,
                                                       bool* reached) {
  // note: a fresh channel per attempt, so gRPC's own reconnect backoff (up to minutes) never
  // delays ours
  auto s = std::make_shared<Stream>(SessionClient::connect(options_.target, options_.channel));
  s->client.set_key(options_.session_id, options_.key);
  s->client.set_operator_token(options_.operator_token);
  s->resume_after_seq = resume_after_seq;
  StreamOptions so;
  so.deadline = options_.stream_deadline;
  so.wait_for_ready = false;  // a server that is down fails the attempt at once, with gRPC's reason
  if (options_.viewer) {
    v1::WatchRequest request;
    request.set_session_id(options_.session_id);
    request.set_resume_after_seq(resume_after_seq);
    s->watch = s->client.watch(request, so);
  } else {
    v1::Hello hello;
    hello.set_session_id(options_.session_id);
    hello.set_display_name(options_.display_name);
    hello.set_resume_after_seq(resume_after_seq);
    {
      // note: the undo identity the server gave the first stream: a reconnect keeps
      // undoing its own strokes (docs/server.md, "Undo")
      std::lock_guard<std::mutex> lock(mutex_);
      hello.set_author(author_);
    }
    s->join = s->client.join(hello, so);
  }
  const auto deadline = Clock::now() + timeout;
  for (;;) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (closing_) {
        *status = grpc::Status(grpc::StatusCode::CANCELLED, "connection closed while connecting");
        return nullptr;
      }
    }
    if (s->joined && s->got_mesh) {
      if (!s->resumed_with_delta || !options_.verify_resume) break;
      if (!verify_resume(*s, std::max(milliseconds(100), ms_until(deadline)), status))
        return nullptr;
      break;
    }
    const milliseconds left = ms_until(deadline);
    if (left.count() <= 0) {
      *status = grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED,
                             "no Joined and Snapshot/Delta from " + options_.target + " within " +
                                 std::to_string(timeout.count()) + " ms");
      return nullptr;
    }
    std::optional<Received> r = s->base().next_timed(std::min(left, kPollInterval));
    if (r) {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!handle_locked(*r, *s)) {
        *status = grpc::Status(grpc::StatusCode::ABORTED,
                               "the replica refused the first message: " + replica_errors_.back());
        return nullptr;
      }
    } else if (s->base().ended() && s->base().queued() == 0) {
      *status = s->base().status().value_or(
          grpc::Status(grpc::StatusCode::UNKNOWN, "stream ended without a status"));
      if (reached)
        *reached = s->client.channel()->GetState(false) != GRPC_CHANNEL_TRANSIENT_FAILURE;
      if (status->error_code() == grpc::StatusCode::UNAVAILABLE && !s->base().owner().empty())
        log_end(*s, *status, "");
      return nullptr;
    }
  }
  std::lock_guard<std::mutex> lock(mutex_);
  served_by_ = s->base().served_by();
  stream_ = s;
  state_ = ConnectionState::kLive;
  cv_.notify_all();
  return s;
}

bool Connection::verify_resume(Stream& s, milliseconds timeout, grpc::Status* status) {
  const auto info =
      s.client.get_session(options_.session_id, std::min(timeout, milliseconds(5000)));
  std::lock_guard<std::mutex> lock(mutex_);
  if (!info.ok() || info.value.seq() != replica_.seq()) {
    ++stats_.resumes_unverified;  // note: someone sculpted meanwhile; the next delta may tell
    return true;
  }
  const std::uint64_t mine = replica_.checksum();
  if (mine == info.value.mirror_checksum()) {
    ++stats_.resumes_verified;
    return true;
  }
  replica_errors_.push_back("resume from seq " + std::to_string(s.resume_after_seq) +
                            " answered by a Delta to seq " + std::to_string(replica_.seq()) +
                            " left the replica at checksum " + hex(mine) + ", the session has " +
                            hex(info.value.mirror_checksum()) + "; resyncing with a snapshot");
  ++stats_.resume_mismatches;
  need_resync_ = true;
  *status = grpc::Status(grpc::StatusCode::ABORTED, replica_errors_.back());
  return false;
}

void Connection::run() {
  std::shared_ptr<Stream> s;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    s = stream_;
  }
  const ReconnectPolicy& policy = options_.reconnect;
  for (;;) {
    // pump the live stream until it ends, the replica refuses a message, or close()
    bool resync = false;
    for (;;) {
      bool closing = false, drop = false;
      milliseconds close_timeout{0};
      {
        std::lock_guard<std::mutex> lock(mutex_);
        closing = closing_;
        drop = drop_requested_;
        drop_requested_ = false;
        close_timeout = close_timeout_;
      }
      if (closing) {
        grpc::Status st;
        if (s->join) {
          st = s->join->finish(close_timeout);
        } else {
          s->watch->cancel();  // a Watch never ends by itself
          st = s->watch->finish(close_timeout);
          if (st.error_code() == grpc::StatusCode::CANCELLED) st = grpc::Status::OK;
        }
        std::lock_guard<std::mutex> lock(mutex_);
        // what the server sent before it ended the stream still counts
        while (std::optional<Received> r = s->base().next_timed(milliseconds(0))) {
          if (!handle_locked(*r, *s)) break;
        }
        mark_unanswered_lost_locked("the connection was closed before the answer");
        stream_.reset();
        state_ = ConnectionState::kClosed;
        final_status_ = st;
        cv_.notify_all();
        return;
      }
      if (drop) {
        s->cancelled_by_us = true;
        s->base().cancel();
      }
      std::optional<Received> r = s->base().next_timed(kPollInterval);
      if (r) {
        std::lock_guard<std::mutex> lock(mutex_);
        if (!handle_locked(*r, *s)) {
          resync = true;
          break;
        }
      } else if (s->base().ended() && s->base().queued() == 0) {
        break;
      }
    }

    // the stream is over (or must be replaced)
    const grpc::Status st =
        resync ? grpc::Status(grpc::StatusCode::ABORTED, "replica refused a message; resyncing")
               : s->base().status().value_or(
                     grpc::Status(grpc::StatusCode::UNKNOWN, "stream ended without a status"));
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stream_.reset();
      last_drop_status_ = st;
      mark_unanswered_lost_locked("the stream ended before the answer (" + describe_status(st) +
                                  ")");
      // note: the server ends a participant's open stroke when its stream goes away
      if (stroke_open_) stroke_interrupted_ = true;
      stroke_open_ = false;
      if (closing_) {
        state_ = ConnectionState::kClosed;
        cv_.notify_all();
        return;
      }
      const bool retry = resync || s->cancelled_by_us || is_retryable(st.error_code());
      if (!retry || policy.max_attempts <= 0) {
        state_ = ConnectionState::kFailed;
        final_status_ = st;
        cv_.notify_all();
        return;
      }
      state_ = ConnectionState::kReconnecting;
      ++stats_.drops;
      cv_.notify_all();
    }
    if (!s->cancelled_by_us) log_end(*s, st, "reconnecting");
    s.reset();  // cancels the old stream if it is still open, joins its reader

    // reconnect with backoff, bounded by attempts and total time
    const auto dropped_at = Clock::now();
    const auto give_up_at = dropped_at + policy.max_total;
    std::shared_ptr<Stream> next;
    grpc::Status last;
    int attempts = 0;
    for (; attempts < policy.max_attempts; ++attempts) {
      if (attempts > 0) {
        const milliseconds delay = std::min(backoff_delay(policy, attempts - 1),
                                            std::max(milliseconds(0), ms_until(give_up_at)));
        std::unique_lock<std::mutex> lock(mutex_);
        cv_.wait_for(lock, delay, [&] { return closing_; });
        if (closing_) {
          state_ = ConnectionState::kClosed;
          cv_.notify_all();
          return;
        }
        if (Clock::now() >= give_up_at) break;
      }
      std::uint64_t resume = 0;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        resume = need_resync_ || !replica_.has_snapshot() ? 0 : replica_.seq();
        ++stats_.reconnect_attempts;
      }
      const milliseconds timeout =
          std::max(milliseconds(100), std::min(policy.attempt_timeout, ms_until(give_up_at)));
      next = attach(resume, timeout, &last);
      if (next) break;
      std::lock_guard<std::mutex> lock(mutex_);
      if (closing_) {
        state_ = ConnectionState::kClosed;
        cv_.notify_all();
        return;
      }
      last_drop_status_ = last;
      const bool retry = is_retryable(last.error_code()) ||
                         last.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED;
      if (!retry) {  // e.g. NOT_FOUND: the session is gone
        state_ = ConnectionState::kFailed;
        final_status_ = last;
        cv_.notify_all();
        return;
      }
    }
    if (!next) {
      std::lock_guard<std::mutex> lock(mutex_);
      state_ = ConnectionState::kFailed;
      final_status_ = grpc::Status(
          grpc::StatusCode::UNAVAILABLE,
          "gave up reconnecting to " + options_.target + " after " + std::to_string(attempts) +
              " attempts in " +
              std::to_string(static_cast<long long>(ms_between(dropped_at, Clock::now()))) +
              " ms; last: " + describe_status(last));
      cv_.notify_all();
      return;
    }
    {
      std::lock_guard<std::mutex> lock(mutex_);
      ++stats_.reconnects;
    }
    s = std::move(next);
  }
}

bool Connection::handle_locked(const Received& r, Stream& s) {
  const v1::ServerMessage& m = r.message;
  ++stats_.messages_received;
  stats_.bytes_received += m.ByteSizeLong();
  bool ok = true;
  switch (m.message_case()) {
    case v1::ServerMessage::kJoined:
      s.joined = true;
      participant_id_ = m.joined().participant_id();
      if (!m.joined().author().empty()) author_ = m.joined().author();
      break;
    case v1::ServerMessage::kSnapshot:
    case v1::ServerMessage::kDelta: {
      std::string error;
      if (!replica_.apply(m, &error)) {
        replica_errors_.push_back(
            std::string(m.has_snapshot() ? "snapshot" : "delta") + " seq " +
            std::to_string(m.has_snapshot() ? m.snapshot().seq() : m.delta().seq()) +
            " (replica seq " + std::to_string(replica_.seq()) + "): " + error);
        ++stats_.resyncs;
        need_resync_ = true;
        ok = false;
        break;
      }
      if (m.has_snapshot()) {
        need_resync_ = false;
        ++stats_.snapshots;
        stats_.chunks_updated += static_cast<std::uint64_t>(m.snapshot().chunks_size());
      } else {
        ++stats_.deltas;
        stats_.chunks_updated += static_cast<std::uint64_t>(m.delta().updates_size());
        stats_.chunks_removed += static_cast<std::uint64_t>(m.delta().removed_chunks_size());
        for (const std::uint64_t d : m.delta().dabs()) {
          const auto it = outcomes_.find(d);
          if (it == outcomes_.end() || !it->second.is_dab || it->second.delta_at) continue;
          const bool was_settled = dab_settled(it->second);
          it->second.delta_at = r.received_at;
          if (!was_settled && dabs_unseen_ > 0) --dabs_unseen_;
        }
      }
      if (!s.got_mesh) {
        s.got_mesh = true;
        if (s.resume_after_seq > 0) {
          if (m.has_snapshot()) {
            ++stats_.resumed_with_snapshot;
          } else {
            ++stats_.resumed_with_delta;
            s.resumed_with_delta = true;
          }
        }
      }
      stats_.seq = replica_.seq();
      stats_.faces = replica_.face_count();
      stats_.chunks = replica_.chunk_count();
      break;
    }
    case v1::ServerMessage::kAck: {
      ++stats_.acks;
      const auto it = outcomes_.find(m.ack().client_seq());
      if (it != outcomes_.end() && it->second.kind == EventOutcome::kPending) {
        it->second.kind = EventOutcome::kAcked;
        it->second.seq = m.ack().seq();
        it->second.answered_at = r.received_at;
        if (unanswered_ > 0) --unanswered_;
      }
      break;
    }
    case v1::ServerMessage::kError: {
      ++stats_.errors;
      const auto it = outcomes_.find(m.error().client_seq());
      if (it != outcomes_.end() && it->second.kind == EventOutcome::kPending) {
        const bool was_settled = !it->second.is_dab || dab_settled(it->second);
        it->second.kind = EventOutcome::kRefused;
        it->second.error = m.error();
        it->second.answered_at = r.received_at;
        if (unanswered_ > 0) --unanswered_;
        if (!was_settled && dabs_unseen_ > 0) --dabs_unseen_;
      }
      break;
    }
    case v1::ServerMessage::kPresence:
      presence_ = m.presence();
      break;
    default:
      break;
  }
  cv_.notify_all();
  return ok;
}

void Connection::mark_unanswered_lost_locked(const std::string& why) {
  for (auto& [cs, o] : outcomes_) {
    const bool was_settled = !o.is_dab || dab_settled(o);
    if (o.kind == EventOutcome::kPending) {
      o.kind = EventOutcome::kLost;
      o.error.set_code(static_cast<int>(grpc::StatusCode::UNAVAILABLE));
      o.error.set_message(why);
      o.error.set_client_seq(cs);
      o.answered_at = Clock::now();
      ++stats_.lost;
      if (unanswered_ > 0) --unanswered_;
    } else if (o.is_dab && !was_settled) {
      o.delta_missed = true;  // acked, but its delta went with the stream
    }
    if (!was_settled && dabs_unseen_ > 0) --dabs_unseen_;
  }
  cv_.notify_all();
}

// --- the caller's side ---------------------------------------------------------------------

SendResult Connection::send(v1::StrokeEvent event) {
  SendResult result;
  std::shared_ptr<Stream> s;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (options_.viewer) {
      result.status = grpc::Status(grpc::StatusCode::FAILED_PRECONDITION,
                                   "a viewer (Watch) connection cannot send events");
      return result;
    }
    if (closing_ || state_ != ConnectionState::kLive || !stream_) {
      result.status =
          grpc::Status(grpc::StatusCode::UNAVAILABLE,
                       std::string("not sent: the connection is ") +
                           connection_state_name(closing_ ? ConnectionState::kClosed : state_));
      return result;
    }
    if (stroke_interrupted_ && (event.has_dab() || event.has_end())) {
      result.status = grpc::Status(
          grpc::StatusCode::FAILED_PRECONDITION,
          "not sent: stroke interrupted by a reconnect (the server ended it); begin a new stroke");
      return result;
    }
    if (event.has_begin()) {
      stroke_interrupted_ = false;
      stroke_open_ = true;
    } else if (event.has_end()) {
      stroke_open_ = false;
    }
    result.client_seq = next_client_seq_++;
    EventOutcome o;
    o.is_dab = event.has_dab();
    o.sent_at = Clock::now();
    if (o.is_dab) {
      event.mutable_dab()->set_client_seq(result.client_seq);
      ++dabs_unseen_;
    }
    outcomes_[result.client_seq] = o;
    ++unanswered_;
    ++stats_.events_sent;
    s = stream_;
  }
  // note: written outside the lock: a write may wait for gRPC flow control
  if (!s->join->send_event(event, result.client_seq)) {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = outcomes_.find(result.client_seq);
    if (it != outcomes_.end() && it->second.kind == EventOutcome::kPending) {
      it->second.kind = EventOutcome::kLost;
      it->second.error.set_code(static_cast<int>(grpc::StatusCode::UNAVAILABLE));
      it->second.error.set_message("the stream broke while sending");
      it->second.error.set_client_seq(result.client_seq);
      ++stats_.lost;
      if (unanswered_ > 0) --unanswered_;
      if (it->second.is_dab && !it->second.delta_at && dabs_unseen_ > 0) --dabs_unseen_;
    }
    cv_.notify_all();
    result.status = grpc::Status(grpc::StatusCode::UNAVAILABLE, "the stream broke while sending");
  }
  return result;
}

bool Connection::send_cursor(const v1::Vec3& position) {
  std::shared_ptr<Stream> s;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (options_.viewer || closing_ || state_ != ConnectionState::kLive || !stream_) return false;
    s = stream_;
  }
  return s->join->send_cursor(position);
}

bool Connection::wait_live(milliseconds timeout) const {
  std::unique_lock<std::mutex> lock(mutex_);
  cv_.wait_for(lock, timeout, [&] { return state_ != ConnectionState::kReconnecting; });
  return state_ == ConnectionState::kLive;
}

bool Connection::wait_answered(std::uint64_t client_seq, milliseconds timeout) const {
  std::unique_lock<std::mutex> lock(mutex_);
  return cv_.wait_for(lock, timeout, [&] {
    const auto it = outcomes_.find(client_seq);
    return it == outcomes_.end() || it->second.kind != EventOutcome::kPending;
  });
}

bool Connection::wait_all_answered(milliseconds timeout) const {
  std::unique_lock<std::mutex> lock(mutex_);
  return cv_.wait_for(lock, timeout, [&] { return unanswered_ == 0; });
}

bool Connection::wait_all_dabs_seen(milliseconds timeout) const {
  std::unique_lock<std::mutex> lock(mutex_);
  return cv_.wait_for(lock, timeout, [&] { return dabs_unseen_ == 0; });
}

bool Connection::wait_seq(std::uint64_t seq, milliseconds timeout) const {
  std::unique_lock<std::mutex> lock(mutex_);
  return cv_.wait_for(lock, timeout,
                      [&] { return replica_.has_snapshot() && replica_.seq() >= seq; });
}

bool Connection::wait_until(const std::function<bool(const ConnectionStats&)>& done,
                            milliseconds timeout) const {
  std::unique_lock<std::mutex> lock(mutex_);
  return cv_.wait_for(lock, timeout, [&] { return done(stats_); });
}

Replica Connection::replica_copy() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return replica_;
}

ConnectionState Connection::state() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return state_;
}

grpc::Status Connection::final_status() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return final_status_;
}

grpc::Status Connection::last_drop_status() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return last_drop_status_;
}

ConnectionStats Connection::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stats_;
}

std::string Connection::served_by() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return served_by_;
}

void Connection::log_end(Stream& stream, const grpc::Status& status, const std::string& next) {
  const std::string replica = stream.base().served_by();
  const std::string owner = stream.base().owner();
  write_log(options_.log,
            "sculpt: session " + options_.session_id + ": stream ended (" +
                describe_status(status) + ")" + (replica.empty() ? "" : " at replica " + replica) +
                (owner.empty() ? "" : ", owner " + owner) + (next.empty() ? "" : "; " + next));
}

std::uint32_t Connection::participant_id() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return participant_id_;
}

v1::Presence Connection::presence() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return presence_;
}

std::optional<EventOutcome> Connection::outcome(std::uint64_t client_seq) const {
  std::lock_guard<std::mutex> lock(mutex_);
  const auto it = outcomes_.find(client_seq);
  if (it == outcomes_.end()) return std::nullopt;
  return it->second;
}

std::map<std::uint64_t, EventOutcome> Connection::outcomes() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return outcomes_;
}

std::vector<double> Connection::dab_latencies_ms() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<double> out;
  for (const auto& [cs, o] : outcomes_)
    if (o.is_dab && o.delta_at) out.push_back(ms_between(o.sent_at, *o.delta_at));
  return out;
}

std::vector<double> Connection::ack_latencies_ms() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<double> out;
  for (const auto& [cs, o] : outcomes_)
    if (o.kind == EventOutcome::kAcked) out.push_back(ms_between(o.sent_at, o.answered_at));
  return out;
}

std::vector<std::string> Connection::replica_errors() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return replica_errors_;
}

bool Connection::simulate_drop() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (state_ != ConnectionState::kLive || closing_) return false;
  drop_requested_ = true;
  return true;
}

grpc::Status Connection::close(milliseconds timeout) {
  std::lock_guard<std::mutex> close_lock(close_mutex_);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!thread_.joinable()) return final_status_;
    closing_ = true;
    close_timeout_ = timeout;
    cv_.notify_all();
  }
  // note: every step of the thread is bounded (polls, backoff waits, finish's timeout)
  thread_.join();
  std::lock_guard<std::mutex> lock(mutex_);
  if (state_ != ConnectionState::kClosed && state_ != ConnectionState::kFailed)
    state_ = ConnectionState::kClosed;
  return final_status_;
}

}  // namespace sculpt::client
