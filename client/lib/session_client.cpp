#include "lib/session_client.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iostream>
#include <sstream>
#include <thread>
#include <utility>

namespace sculpt::client {

namespace v1 = sculpt::v1;
using std::chrono::milliseconds;
using Clock = std::chrono::steady_clock;

namespace {

bool read_file(const std::string& path, std::string* out, std::string* why) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    if (why) *why = std::strerror(errno);
    return false;
  }
  std::ostringstream text;
  text << in.rdbuf();
  *out = text.str();
  return true;
}

// Whether `id` goes into x-sculpt-session: one no session could have (longer than any id the
// server makes, or bytes a header cannot carry) would only make gRPC refuse the call before
// the server could say NOT_FOUND.
bool is_routable(const std::string& id) {
  if (id.empty() || id.size() > kMaxRoutedSessionIdBytes) return false;
  return std::all_of(id.begin(), id.end(), [](char c) { return c >= 0x21 && c <= 0x7e; });
}

}  // namespace

std::string check_channel_options(const ChannelOptions& options) {
  if (options.ca_file.empty()) return {};
  if (!options.tls) return "--ca " + options.ca_file + " needs --tls";
  std::string pem, why;
  if (!read_file(options.ca_file, &pem, &why))
    return "cannot read --ca " + options.ca_file + ": " + why;
  if (pem.find("-----BEGIN CERTIFICATE-----") == std::string::npos)
    return "--ca " + options.ca_file + ": no PEM certificate in it";
  return {};
}

std::shared_ptr<grpc::Channel> make_channel(const std::string& target,
                                            const ChannelOptions& options) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(options.max_receive_message_bytes);
  if (options.own_connection) args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  if (options.stream_window_bytes > 0) {
    args.SetInt(GRPC_ARG_HTTP2_STREAM_LOOKAHEAD_BYTES, options.stream_window_bytes);
  }
  if (!options.bdp_probe) args.SetInt(GRPC_ARG_HTTP2_BDP_PROBE, 0);
  if (options.keepalive.count() > 0) {
    args.SetInt(GRPC_ARG_KEEPALIVE_TIME_MS, static_cast<int>(options.keepalive.count()));
    args.SetInt(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, static_cast<int>(options.keepalive_timeout.count()));
    args.SetInt(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
    // note: gRPC stops pinging after 2 pings without data by default; an idle stream has none
    args.SetInt(GRPC_ARG_HTTP2_MAX_PINGS_WITHOUT_DATA, 0);
  }
  if (!options.tls)
    return grpc::CreateCustomChannel(target, grpc::InsecureChannelCredentials(), args);
  grpc::SslCredentialsOptions ssl;
  if (!options.ca_file.empty()) read_file(options.ca_file, &ssl.pem_root_certs, nullptr);
  return grpc::CreateCustomChannel(target, grpc::SslCredentials(ssl), args);
}

milliseconds backoff_delay(const RetryPolicy& policy, int failed) {
  const double base =
      static_cast<double>(std::max<milliseconds::rep>(0, policy.initial_backoff.count()));
  const double cap =
      static_cast<double>(std::max<milliseconds::rep>(0, policy.max_backoff.count()));
  const double m = std::max(1.0, policy.multiplier);
  double d = base * std::pow(m, std::max(0, failed));
  if (!std::isfinite(d) || d > cap) d = cap;
  return milliseconds(static_cast<milliseconds::rep>(d));
}

void write_log(const LogSink& sink, const std::string& line) {
  if (sink) return sink(line);
  std::cerr << line << '\n';
}

std::string metadata_value(const std::multimap<grpc::string_ref, grpc::string_ref>& metadata,
                           const char* name) {
  const auto it = metadata.find(name);
  return it == metadata.end() ? std::string() : std::string(it->second.data(), it->second.size());
}

const char* status_code_name(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::OK:
      return "OK";
    case grpc::StatusCode::CANCELLED:
      return "CANCELLED";
    case grpc::StatusCode::UNKNOWN:
      return "UNKNOWN";
    case grpc::StatusCode::INVALID_ARGUMENT:
      return "INVALID_ARGUMENT";
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return "DEADLINE_EXCEEDED";
    case grpc::StatusCode::NOT_FOUND:
      return "NOT_FOUND";
    case grpc::StatusCode::ALREADY_EXISTS:
      return "ALREADY_EXISTS";
    case grpc::StatusCode::PERMISSION_DENIED:
      return "PERMISSION_DENIED";
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      return "RESOURCE_EXHAUSTED";
    case grpc::StatusCode::FAILED_PRECONDITION:
      return "FAILED_PRECONDITION";
    case grpc::StatusCode::ABORTED:
      return "ABORTED";
    case grpc::StatusCode::OUT_OF_RANGE:
      return "OUT_OF_RANGE";
    case grpc::StatusCode::UNIMPLEMENTED:
      return "UNIMPLEMENTED";
    case grpc::StatusCode::INTERNAL:
      return "INTERNAL";
    case grpc::StatusCode::UNAVAILABLE:
      return "UNAVAILABLE";
    case grpc::StatusCode::DATA_LOSS:
      return "DATA_LOSS";
    case grpc::StatusCode::UNAUTHENTICATED:
      return "UNAUTHENTICATED";
    default:
      return "UNKNOWN_CODE";
  }
}

// --- MessageQueue ---------------------------------------------------------------------------

namespace detail {

void MessageQueue::push(v1::ServerMessage message) {
  const std::size_t bytes = message.ByteSizeLong();
  Received received{std::move(message), Clock::now()};
  {
    std::lock_guard<std::mutex> lock(mutex_);
    ++received_count_;
    received_bytes_ += bytes;
    if (!on_message_) messages_.push_back(std::move(received));
  }
  if (on_message_) return on_message_(std::move(received));
  cv_.notify_all();
}

void MessageQueue::close(grpc::Status status) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (closed_) return;
    closed_ = true;
    status_ = std::move(status);
  }
  cv_.notify_all();
}

std::optional<Received> MessageQueue::pop(milliseconds timeout) {
  std::unique_lock<std::mutex> lock(mutex_);
  cv_.wait_for(lock, timeout, [&] { return !messages_.empty() || closed_; });
  if (messages_.empty()) return std::nullopt;
  Received r = std::move(messages_.front());
  messages_.pop_front();
  return r;
}

bool MessageQueue::wait_closed(milliseconds timeout) {
  std::unique_lock<std::mutex> lock(mutex_);
  return cv_.wait_for(lock, timeout, [&] { return closed_; });
}

bool MessageQueue::closed() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return closed_;
}

std::optional<grpc::Status> MessageQueue::status() const {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!closed_) return std::nullopt;
  return status_;
}

std::size_t MessageQueue::size() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return messages_.size();
}

std::uint64_t MessageQueue::received_count() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return received_count_;
}

std::uint64_t MessageQueue::received_bytes() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return received_bytes_;
}

// --- StreamBase -----------------------------------------------------------------------------

StreamBase::StreamBase(const StreamOptions& options) : queue_(options.on_message) {
  if (options.deadline.count() > 0) {
    context_.set_deadline(std::chrono::system_clock::now() + options.deadline);
  }
  context_.set_wait_for_ready(options.wait_for_ready);
}

StreamBase::~StreamBase() {
  // note: the derived destructor has stopped the reader (it reads the derived stream)
}

std::optional<v1::ServerMessage> StreamBase::next(milliseconds timeout) {
  std::optional<Received> r = queue_.pop(timeout);
  if (!r) return std::nullopt;
  return std::move(r->message);
}

std::optional<Received> StreamBase::next_timed(milliseconds timeout) { return queue_.pop(timeout); }

void StreamBase::cancel() {
  context_.TryCancel();
  resume_reading();
}

void StreamBase::pause_reading() {
  std::lock_guard<std::mutex> lock(pause_mutex_);
  paused_ = true;
}

void StreamBase::resume_reading() {
  {
    std::lock_guard<std::mutex> lock(pause_mutex_);
    paused_ = false;
  }
  pause_cv_.notify_all();
}

void StreamBase::wait_while_paused() {
  std::unique_lock<std::mutex> lock(pause_mutex_);
  pause_cv_.wait(lock, [&] { return !paused_ || stopping_; });
}

std::string StreamBase::served_by() const {
  std::lock_guard<std::mutex> lock(metadata_mutex_);
  return served_by_;
}

std::string StreamBase::owner() const {
  std::lock_guard<std::mutex> lock(metadata_mutex_);
  return owner_;
}

void StreamBase::note_initial_metadata() {
  std::string replica = metadata_value(context_.GetServerInitialMetadata(), kReplicaMetadata);
  std::lock_guard<std::mutex> lock(metadata_mutex_);
  served_by_ = std::move(replica);
}

void StreamBase::note_trailing_metadata() {
  const auto& trailing = context_.GetServerTrailingMetadata();
  std::string initial = metadata_value(context_.GetServerInitialMetadata(), kReplicaMetadata);
  std::lock_guard<std::mutex> lock(metadata_mutex_);
  // note: a stream that ends before any message sends its metadata with the status alone
  served_by_ = !initial.empty() ? std::move(initial) : metadata_value(trailing, kReplicaMetadata);
  owner_ = metadata_value(trailing, kOwnerMetadata);
}

template <class ReadFn, class FinishFn>
void StreamBase::start_reader(ReadFn read, FinishFn finish) {
  reader_ = std::thread([this, read = std::move(read), finish = std::move(finish)]() mutable {
    for (bool first = true;; first = false) {
      wait_while_paused();
      v1::ServerMessage message;
      if (!read(message)) break;
      if (first) note_initial_metadata();
      queue_.push(std::move(message));
    }
    // note: Finish only after Read returned false (gRPC sync API contract)
    grpc::Status status = finish();
    note_trailing_metadata();
    queue_.close(std::move(status));
  });
}

void StreamBase::stop_reader(milliseconds timeout) {
  {
    std::lock_guard<std::mutex> lock(pause_mutex_);
    stopping_ = true;
  }
  pause_cv_.notify_all();
  if (!queue_.wait_closed(timeout)) {
    context_.TryCancel();
    // note: after TryCancel the pending Read returns false promptly; this wait is a backstop
    queue_.wait_closed(std::chrono::seconds(30));
  }
  if (reader_.joinable()) reader_.join();
}

}  // namespace detail

// --- JoinStream -----------------------------------------------------------------------------

JoinStream::JoinStream(v1::Sculpt::Stub& stub, const StreamOptions& options,
                       const Metadata& metadata)
    : StreamBase(options) {
  for (const auto& [name, value] : metadata) context_.AddMetadata(name, value);
  stream_ = stub.Join(&context_);
  start_reader([this](v1::ServerMessage& m) { return stream_->Read(&m); },
               [this] { return stream_->Finish(); });
}

JoinStream::~JoinStream() {
  if (!ended()) context_.TryCancel();
  stop_reader(std::chrono::seconds(5));
}

bool JoinStream::send(const v1::ClientMessage& message) {
  std::lock_guard<std::mutex> lock(write_mutex_);
  if (writes_done_ || write_failed_) return false;
  if (!stream_->Write(message)) {
    write_failed_ = true;
    return false;
  }
  return true;
}

bool JoinStream::send_event(const v1::StrokeEvent& event, std::uint64_t client_seq) {
  v1::ClientMessage m;
  *m.mutable_event() = event;
  m.set_client_seq(client_seq);
  return send(m);
}

bool JoinStream::send_cursor(const v1::Vec3& position, std::uint64_t client_seq) {
  v1::ClientMessage m;
  *m.mutable_cursor()->mutable_position() = position;
  m.set_client_seq(client_seq);
  return send(m);
}

bool JoinStream::send_hello(const v1::Hello& hello) {
  v1::ClientMessage m;
  *m.mutable_hello() = hello;
  return send(m);
}

grpc::Status JoinStream::finish(milliseconds timeout) {
  if (final_status_) return *final_status_;
  {
    std::lock_guard<std::mutex> lock(write_mutex_);
    if (!writes_done_ && !write_failed_) stream_->WritesDone();
    writes_done_ = true;
  }
  resume_reading();
  stop_reader(timeout);
  final_status_ = status().value_or(grpc::Status(grpc::StatusCode::UNKNOWN, "stream not ended"));
  return *final_status_;
}

// --- WatchStream ----------------------------------------------------------------------------

WatchStream::WatchStream(v1::Sculpt::Stub& stub, const v1::WatchRequest& request,
                         const StreamOptions& options, const Metadata& metadata)
    : StreamBase(options) {
  for (const auto& [name, value] : metadata) context_.AddMetadata(name, value);
  stream_ = stub.Watch(&context_, request);
  start_reader([this](v1::ServerMessage& m) { return stream_->Read(&m); },
               [this] { return stream_->Finish(); });
}

WatchStream::~WatchStream() {
  if (!ended()) context_.TryCancel();
  stop_reader(std::chrono::seconds(5));
}

grpc::Status WatchStream::finish(milliseconds timeout) {
  if (final_status_) return *final_status_;
  resume_reading();
  stop_reader(timeout);
  final_status_ = status().value_or(grpc::Status(grpc::StatusCode::UNKNOWN, "stream not ended"));
  return *final_status_;
}

// --- SessionClient --------------------------------------------------------------------------

SessionClient::SessionClient(std::shared_ptr<grpc::Channel> channel)
    : channel_(std::move(channel)), stub_(v1::Sculpt::NewStub(channel_)) {}

SessionClient SessionClient::connect(const std::string& target, const ChannelOptions& options) {
  return SessionClient(make_channel(target, options));
}

void SessionClient::set_key(const std::string& session_id, std::string key) {
  std::lock_guard<std::mutex> lock(credentials_->mutex);
  if (key.empty()) {
    credentials_->keys.erase(session_id);
  } else {
    credentials_->keys[session_id] = std::move(key);
  }
}

std::string SessionClient::key(const std::string& session_id) const {
  std::lock_guard<std::mutex> lock(credentials_->mutex);
  const auto it = credentials_->keys.find(session_id);
  return it == credentials_->keys.end() ? std::string() : it->second;
}

void SessionClient::set_operator_token(std::string token) {
  std::lock_guard<std::mutex> lock(credentials_->mutex);
  credentials_->token = std::move(token);
}

Metadata SessionClient::metadata(const std::string& session_id) const {
  Metadata m;
  if (is_routable(session_id)) m.emplace_back(kSessionMetadata, session_id);
  std::lock_guard<std::mutex> lock(credentials_->mutex);
  if (!session_id.empty()) {
    const auto it = credentials_->keys.find(session_id);
    if (it != credentials_->keys.end()) m.emplace_back("x-sculpt-key", it->second);
  }
  if (!credentials_->token.empty())
    m.emplace_back("authorization", "Bearer " + credentials_->token);
  return m;
}

void SessionClient::prepare(grpc::ClientContext& context, const std::string& session_id,
                            milliseconds deadline) const {
  context.set_deadline(std::chrono::system_clock::now() + deadline);
  for (const auto& [name, value] : metadata(session_id)) context.AddMetadata(name, value);
}

bool SessionClient::wait_connected(milliseconds timeout) {
  return channel_->WaitForConnected(std::chrono::system_clock::now() + timeout);
}

CallResult<v1::SessionInfo> SessionClient::create_session(const v1::CreateSessionRequest& request,
                                                          milliseconds deadline) {
  grpc::ClientContext context;
  prepare(context, {}, deadline);
  CallResult<v1::SessionInfo> r;
  r.status = stub_->CreateSession(&context, request, &r.value);
  if (r.ok() && !r.value.editor_key().empty()) set_key(r.value.session_id(), r.value.editor_key());
  return r;
}

CallResult<v1::SessionInfo> SessionClient::create_session(const std::string& name,
                                                          const std::string& primitive,
                                                          milliseconds deadline) {
  v1::CreateSessionRequest request;
  request.set_name(name);
  request.mutable_base()->set_primitive(primitive);
  return create_session(request, deadline);
}

CallResult<v1::ListSessionsResponse> SessionClient::list_sessions(milliseconds deadline) {
  grpc::ClientContext context;
  prepare(context, {}, deadline);
  CallResult<v1::ListSessionsResponse> r;
  r.status = stub_->ListSessions(&context, v1::ListSessionsRequest(), &r.value);
  return r;
}

template <class Response, class Invoke>
CallResult<Response> SessionClient::call_session(const char* what, const std::string& session_id,
                                                 milliseconds deadline, Invoke invoke) {
  const auto started = Clock::now();
  for (int failed = 0;; ++failed) {
    grpc::ClientContext context;
    prepare(context, session_id, deadline);
    CallResult<Response> r;
    r.status = invoke(context, &r.value);
    r.served_by = metadata_value(context.GetServerInitialMetadata(), kReplicaMetadata);
    if (r.served_by.empty())
      r.served_by = metadata_value(context.GetServerTrailingMetadata(), kReplicaMetadata);
    r.owner = metadata_value(context.GetServerTrailingMetadata(), kOwnerMetadata);
    r.attempts = failed + 1;
    // note: a channel in TRANSIENT_FAILURE never reached anyone (a wrong address, a server
    // that is down with no proxy in front): nobody else to ask, fail at once
    if (r.status.error_code() != grpc::StatusCode::UNAVAILABLE ||
        channel_->GetState(false) == GRPC_CHANNEL_TRANSIENT_FAILURE)
      return r;
    const milliseconds delay = backoff_delay(retry_, failed);
    if (Clock::now() + delay - started > retry_.max_total) return r;
    write_log(log_, std::string("sculpt: ") + what + " " + session_id + ": UNAVAILABLE \"" +
                        r.status.error_message() + "\"" +
                        (r.served_by.empty() ? "" : " from replica " + r.served_by) +
                        (r.owner.empty() ? "" : ", owner " + r.owner) + "; retrying in " +
                        std::to_string(delay.count()) + " ms");
    std::this_thread::sleep_for(delay);
  }
}

CallResult<v1::SessionInfo> SessionClient::get_session(const std::string& session_id,
                                                       milliseconds deadline) {
  v1::GetSessionRequest request;
  request.set_session_id(session_id);
  return call_session<v1::SessionInfo>(
      "GetSession", session_id, deadline,
      [&](grpc::ClientContext& context, v1::SessionInfo* response) {
        return stub_->GetSession(&context, request, response);
      });
}

CallResult<v1::ExportResponse> SessionClient::export_mesh(const std::string& session_id,
                                                          v1::UploadedMesh::Format format,
                                                          milliseconds deadline) {
  v1::ExportRequest request;
  request.set_session_id(session_id);
  request.set_format(format);
  return call_session<v1::ExportResponse>(
      "Export", session_id, deadline,
      [&](grpc::ClientContext& context, v1::ExportResponse* response) {
        return stub_->Export(&context, request, response);
      });
}

CallResult<v1::DeleteSessionResponse> SessionClient::delete_session(const std::string& session_id,
                                                                    milliseconds deadline) {
  v1::DeleteSessionRequest request;
  request.set_session_id(session_id);
  CallResult<v1::DeleteSessionResponse> r = call_session<v1::DeleteSessionResponse>(
      "DeleteSession", session_id, deadline,
      [&](grpc::ClientContext& context, v1::DeleteSessionResponse* response) {
        return stub_->DeleteSession(&context, request, response);
      });
  if (r.ok()) set_key(session_id, {});
  return r;
}

std::unique_ptr<JoinStream> SessionClient::join(const v1::Hello& hello,
                                                const StreamOptions& options) {
  std::unique_ptr<JoinStream> stream = open_join(options, hello.session_id());
  // note: a failed send shows as the stream's final status; nothing more to do here
  stream->send_hello(hello);
  return stream;
}

std::unique_ptr<JoinStream> SessionClient::open_join(const StreamOptions& options,
                                                     const std::string& session_id) {
  return std::unique_ptr<JoinStream>(new JoinStream(*stub_, options, metadata(session_id)));
}

std::unique_ptr<WatchStream> SessionClient::watch(const v1::WatchRequest& request,
                                                  const StreamOptions& options) {
  return std::unique_ptr<WatchStream>(
      new WatchStream(*stub_, request, options, metadata(request.session_id())));
}

}  // namespace sculpt::client
