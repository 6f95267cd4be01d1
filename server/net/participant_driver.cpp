#include "net/participant_driver.h"

#include <algorithm>
#include <cctype>
#include <utility>
#include <vector>

#include "net/routing.h"
#include "net/status.h"
#include "telemetry/log.h"

namespace sculpt::net {

using session::Participant;
using session::Session;
using telemetry::Level;
using telemetry::log;

namespace {

grpc::Status invalid(std::string message) {
  return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, std::move(message));
}

grpc::Status shutting_down() {
  return grpc::Status(grpc::StatusCode::UNAVAILABLE, "server shutting down");
}

}  // namespace

StreamMetrics::StreamMetrics(telemetry::Registry& r)
    : bytes_out(r.counter("sculpt_bytes_out_total", "Bytes of stream messages sent to clients")),
      messages_out(r.counter("sculpt_messages_out_total", "Stream messages sent to clients")),
      streams(r.counter("sculpt_streams_total", "Join and Watch streams opened")) {}

std::shared_ptr<StreamMetrics> StreamMetrics::create(telemetry::Registry* registry) {
  return registry ? std::make_shared<StreamMetrics>(*registry) : nullptr;
}

ParticipantDriver::ParticipantDriver(session::SessionRegistry& registry, const Access& access,
                                     Credentials credentials, Transport& transport,
                                     std::shared_ptr<StreamMetrics> metrics)
    : registry_(registry),
      access_(access),
      credentials_(std::move(credentials)),
      metrics_(std::move(metrics)),
      transport_(&transport) {
  if (metrics_) metrics_->streams.inc();
}

bool ParticipantDriver::on_message(const v1::ClientMessage& message,
                                   std::chrono::milliseconds* pause) {
  if (const std::size_t size = message.ByteSizeLong(); size > kMaxJoinMessageBytes) {
    fail(grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                      "a Join message of " + std::to_string(size) +
                          " bytes is above the limit of " + std::to_string(kMaxJoinMessageBytes)));
    return false;
  }
  std::shared_ptr<Session> session;
  std::shared_ptr<Participant> participant;
  {
    std::lock_guard lock(mutex_);
    if (ending_locked()) return false;
    first_message_ = true;
    session = session_;
    participant = participant_;
  }
  if (!participant) return hello(message);
  // note: outside the lock: a refusal pushes to the outbox, whose wake pumps here
  const auto wait = session->submit(participant, message);
  if (pause) *pause = std::chrono::ceil<std::chrono::milliseconds>(wait);
  return true;
}

void ParticipantDriver::on_hello_deadline(const std::string& opened) {
  {
    std::lock_guard lock(mutex_);
    if (first_message_ || ending_locked()) return;
  }
  fail(grpc::Status(
      grpc::StatusCode::INVALID_ARGUMENT,
      "no Hello within " + std::to_string(kHelloTimeout.count() / 1000) + " s of " + opened));
}

bool ParticipantDriver::hello(const v1::ClientMessage& message) {
  if (!message.has_hello()) {
    fail(invalid("the first message of a Join stream must be a Hello"));
    return false;
  }
  const v1::Hello& h = message.hello();
  if (grpc::Status s = check_routing_key(routing_key_, h.session_id(), routing_carrier_); !s.ok()) {
    fail(s);
    return false;
  }
  if (h.display_name().empty() || h.display_name().size() > kMaxDisplayNameBytes) {
    fail(invalid("display name must be 1.." + std::to_string(kMaxDisplayNameBytes) +
                 " bytes, got " + std::to_string(h.display_name().size())));
    return false;
  }
  // note: a token others could guess would let them undo this participant's strokes
  const std::string& author = h.author();
  if (!author.empty() && (author.size() < 16 || author.size() > 128 ||
                          !std::all_of(author.begin(), author.end(), [](char c) {
                            return std::isalnum(static_cast<unsigned char>(c)) || c == '-' ||
                                   c == '_';
                          }))) {
    fail(invalid("author must be 16..128 characters of A-Z a-z 0-9 - _, or unset"));
    return false;
  }
  if (!registry_.accepting()) {
    fail(shutting_down());
    return false;
  }
  std::shared_ptr<Session> session = find_session(h.session_id());
  if (!session) return false;
  Credentials credentials = credentials_;
  if (credentials.key.empty()) credentials.key = h.key();
  bool read_only = false;
  if (grpc::Status s = access_.check_join(*session, credentials, &read_only); !s.ok()) {
    fail(s);
    return false;
  }
  std::shared_ptr<Participant> participant =
      session->join(h.display_name(), h.resume_after_seq(), /*viewer=*/read_only, author);
  if (!participant && registry_.accepting()) {
    // note: it was being unloaded as we found it (idle); finding it again reloads it
    session = registry_.find(h.session_id());
    if (session)
      participant =
          session->join(h.display_name(), h.resume_after_seq(), /*viewer=*/read_only, author);
  }
  if (!participant) {
    fail(shutting_down());
    return false;
  }
  log(Level::kDebug, "join",
      {{"remote", transport_->peer()},
       {"session", h.session_id()},
       {"participant", participant->id()},
       {"read_only", read_only}});
  attach(std::move(session), std::move(participant));
  return true;
}

void ParticipantDriver::watch(const v1::WatchRequest& request) {
  if (grpc::Status s = check_routing_key(routing_key_, request.session_id(), routing_carrier_);
      !s.ok())
    return fail(s);
  if (!registry_.accepting()) return fail(shutting_down());
  std::shared_ptr<Session> session = find_session(request.session_id());
  if (!session) return;
  if (grpc::Status s = access_.check(*session, credentials_, Need::kView); !s.ok()) return fail(s);
  std::shared_ptr<Participant> participant =
      session->join("viewer", request.resume_after_seq(), /*viewer=*/true);
  if (!participant && registry_.accepting()) {
    // note: it was being unloaded as we found it (idle); finding it again reloads it
    session = registry_.find(request.session_id());
    if (session) participant = session->join("viewer", request.resume_after_seq(), true);
  }
  if (!participant) return fail(shutting_down());
  attach(std::move(session), std::move(participant));
}

void ParticipantDriver::expect_session(std::string routing_key, std::string carrier) {
  std::lock_guard lock(mutex_);
  routing_key_ = std::move(routing_key);
  routing_carrier_ = std::move(carrier);
}

void ParticipantDriver::keep_alive(std::chrono::milliseconds idle) {
  std::unique_lock lock(mutex_);
  if (writing_ || ending_locked() || !transport_ || !participant_) return;
  if (std::chrono::steady_clock::now() - last_write_ < idle) return;
  current_.Clear();
  current_.mutable_keepalive();
  writing_ = true;
  last_write_ = std::chrono::steady_clock::now();
  Transport* const transport = transport_;
  lock.unlock();
  transport->start_write(current_);
}

void ParticipantDriver::on_read_end() {
  bool joined;
  {
    std::lock_guard lock(mutex_);
    joined = participant_ != nullptr;
  }
  if (joined) {
    leave();  // closes the outbox: the pump ends the stream
  } else {
    fail(invalid("the stream ended before a Hello"));
  }
}

void ParticipantDriver::attach(std::shared_ptr<Session> session,
                               std::shared_ptr<Participant> participant) {
  {
    std::lock_guard lock(mutex_);
    session_ = std::move(session);
    participant_ = participant;
  }
  // note: set_wake() wakes once at once, for what the session pushed meanwhile
  participant->outbox().set_wake([this] { pump(); });
}

void ParticipantDriver::pump() {
  std::unique_lock lock(mutex_);
  if (writing_ || ending_locked() || !transport_ || !participant_) return;
  if (queue_.empty()) {
    std::vector<v1::ServerMessage> batch;
    if (participant_->outbox().take(batch, wire_code))
      for (v1::ServerMessage& m : batch) queue_.push_back(std::move(m));
  }
  Transport* const transport = transport_;
  if (queue_.empty()) {
    engine::Status closing;
    if (!participant_->outbox().finished(&closing)) return;
    finished_ = true;
    lock.unlock();
    transport->finish(grpc::Status(grpc_code(closing.code()), closing.message()));
    return;
  }
  current_ = std::move(queue_.front());
  queue_.pop_front();
  writing_ = true;
  last_write_ = std::chrono::steady_clock::now();
  if (metrics_) {
    metrics_->bytes_out.add(static_cast<std::uint64_t>(current_.ByteSizeLong()));
    metrics_->messages_out.inc();
  }
  lock.unlock();
  transport->start_write(current_);
}

void ParticipantDriver::on_write_done(bool ok) {
  std::optional<grpc::Status> end;
  Transport* transport = nullptr;
  {
    std::lock_guard lock(mutex_);
    writing_ = false;
    if (!ok) {
      // the client is gone (or cancelled): nothing more can be written
      queue_.clear();
      if (!pending_finish_)
        pending_finish_ = grpc::Status(grpc::StatusCode::CANCELLED, "stream broken");
    }
    if (pending_finish_ && !finished_ && transport_) {
      end = std::move(pending_finish_);
      finished_ = true;
      transport = transport_;
    }
  }
  if (end) return transport->finish(*end);
  pump();
}

void ParticipantDriver::on_cancel() {
  leave();
  fail(grpc::Status::CANCELLED);
}

std::shared_ptr<Session> ParticipantDriver::find_session(const std::string& id) {
  session::Lookup found = registry_.lookup(id);
  if (found.session) return std::move(found.session);
  if (!found.owner_address.empty()) {
    std::lock_guard lock(mutex_);
    if (transport_) transport_->set_owner_hint(found.owner_address);
  }
  fail(lookup_failure(id, found.status));
  return nullptr;
}

void ParticipantDriver::fail(const grpc::Status& status) {
  Transport* transport;
  {
    std::lock_guard lock(mutex_);
    if (ending_locked() || !transport_) return;
    if (writing_) {
      pending_finish_ = status;  // on_write_done() ends it
      return;
    }
    finished_ = true;
    queue_.clear();
    transport = transport_;
  }
  transport->finish(status);
}

bool ParticipantDriver::ending() const {
  std::lock_guard lock(mutex_);
  return ending_locked();
}

void ParticipantDriver::on_done() {
  std::shared_ptr<Participant> participant;
  {
    std::lock_guard lock(mutex_);
    participant = participant_;
  }
  // note: returns once no wake runs, and none comes after it (so none reaches the transport)
  if (participant) participant->outbox().clear_wake();
  {
    std::lock_guard lock(mutex_);
    transport_ = nullptr;
    finished_ = true;
    queue_.clear();
  }
  leave();
}

void ParticipantDriver::leave() {
  std::shared_ptr<Session> session;
  std::shared_ptr<Participant> participant;
  {
    std::lock_guard lock(mutex_);
    if (left_ || !participant_) return;
    left_ = true;
    session = session_;
    participant = participant_;
  }
  session->leave(participant);  // closes the outbox
}

}  // namespace sculpt::net
