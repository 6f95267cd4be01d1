#pragma once
// A thin client of the Sculpt gRPC service (proto/sculpt/v1/sculpt.proto) on the synchronous
// gRPC API: unary calls with a deadline, and the two streams (Join, Watch) as objects that
// read on their own thread into a queue the caller polls with a timeout.
//
//   auto client = SessionClient::connect("127.0.0.1:50051");
//   auto created = client.create_session("demo", "icosphere:4");  // remembers its editor key
//   sculpt::v1::Hello hello;
//   hello.set_session_id(created.value.session_id());
//   hello.set_display_name("ada");
//   auto join = client.join(hello);
//   join->send_event(make_begin(brush), 1);
//   while (auto m = join->next(std::chrono::milliseconds(100))) replica.apply(*m, &error);
//   grpc::Status status = join->finish();
//
// Threads: a stream's send_*() may be called from any thread (writes are serialized); next()
// and next_timed() from one consumer thread at a time. Each stream owns one reader thread.
// Every blocking call is bounded: unary calls by their deadline, next() by its timeout,
// finish() by its timeout, the streams by an optional overall deadline.
//
// Access (docs/server.md, "Access"): every call about a session sends the key the client
// knows for it as gRPC metadata `x-sculpt-key` (the editor key of each session this client
// created, or one given with set_key()), and every call sends the operator token as
// `authorization: Bearer <token>` once set_operator_token() gave one.
//
// Routing (docs/cluster.md, "Routing"): every call about a session (GetSession, Export,
// DeleteSession, Join, Watch) carries its id as the metadata `x-sculpt-session`, the key a
// proxy hashes to pick the session's replica. GetSession, Export and DeleteSession that end
// with UNAVAILABLE are retried with backoff (RetryPolicy) while the channel is connected:
// the replica stopped serving the session (it moved, the replica is stopping) or the proxy had
// no replica for it; a target that cannot be reached at all fails at once. Each retry is
// logged (LogSink) with the `x-sculpt-owner` the refusal named, if any. Replies say which
// server replica answered (`x-sculpt-replica`: CallResult::served_by, StreamBase::served_by();
// not to be confused with Replica, the client's copy of a session's chunks).

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "sculpt/v1/sculpt.grpc.pb.h"
#include "sculpt/v1/sculpt.pb.h"

namespace sculpt::client {

// How a channel is made. The defaults suit the CLI and the load generator.
struct ChannelOptions {
  // Largest message the client accepts, bytes; -1 = unlimited (gRPC's default is 4 MiB, below
  // what a snapshot or an export of a big mesh takes).
  int max_receive_message_bytes = -1;
  // Give this channel its own TCP connection instead of sharing one with other channels of
  // the same target and arguments (the load generator wants one connection per client).
  bool own_connection = true;
  // HTTP/2 flow control: the initial per-stream receive window in bytes (0: gRPC's default,
  // 64 KiB) and whether gRPC may grow it by bandwidth-delay probing. A test of a slow
  // consumer sets a small fixed window so that what it does not read stays at the server.
  int stream_window_bytes = 0;
  bool bdp_probe = true;
  // TLS (a server started with --tls-cert): the server's certificate is verified against
  // `ca_file` (PEM: the CA, or a self-signed server certificate itself), or against the
  // system's roots when it is empty; its name must match the target's host.
  bool tls = false;
  std::string ca_file;
  // HTTP/2 keepalive: a PING after this long without activity, the connection dropped when
  // no answer comes within keepalive_timeout; also while no call is open. Proxies cut idle
  // streams (HAProxy at its client/server timeouts, nginx at 60 s): the pings keep them busy
  // and find a dead peer. Zero: no pings. The server's policy accepts them (docs/cluster.md).
  std::chrono::milliseconds keepalive{20000};
  std::chrono::milliseconds keepalive_timeout{10000};
};

// Empty when `options` can make a channel; else why not, naming the file ("cannot read
// --ca FILE: No such file or directory"). The CLI and the load generator check it first.
std::string check_channel_options(const ChannelOptions& options);

// A channel to `target` ("host:port"): plaintext, or TLS with options.tls. A ca_file that
// check_channel_options() refuses leaves the channel with the system's roots only.
std::shared_ptr<grpc::Channel> make_channel(const std::string& target,
                                            const ChannelOptions& options = {});

inline constexpr char kSessionMetadata[] = "x-sculpt-session";
inline constexpr char kReplicaMetadata[] = "x-sculpt-replica";
inline constexpr char kOwnerMetadata[] = "x-sculpt-owner";
// Session ids longer than this, or with bytes outside printable ASCII, are not sent as
// x-sculpt-session (no session has one; the server answers NOT_FOUND without a routing key).
inline constexpr std::size_t kMaxRoutedSessionIdBytes = 128;

// Where the library writes its few lines (a retry, a reconnect); empty: stderr.
using LogSink = std::function<void(const std::string& line)>;

// How a session-scoped call that ended with UNAVAILABLE is tried again: after failed attempt
// `failed` (0-based) the client waits backoff_delay(policy, failed) = initial_backoff x
// multiplier^failed, at most max_backoff (no jitter: tests and logs stay reproducible), and
// gives up once another wait would end more than max_total after the first attempt began.
struct RetryPolicy {
  std::chrono::milliseconds initial_backoff{100};
  // note: at most a second apart, so a session re-homed after a replica died (within the
  // 2 s lease, docs/cluster.md) is found again within about a second
  std::chrono::milliseconds max_backoff{1000};
  double multiplier = 2.0;
  std::chrono::milliseconds max_total{15000};  // zero: no retry
};
std::chrono::milliseconds backoff_delay(const RetryPolicy& policy, int failed);

// The status and response of one unary call; `value` is default-constructed unless ok().
template <class Response>
struct CallResult {
  grpc::Status status;
  Response value;
  // The reply's x-sculpt-replica (the server replica that answered) and x-sculpt-owner (the
  // one that owns the session, when this one refused to serve it); empty when absent.
  std::string served_by;
  std::string owner;
  int attempts = 1;  // 1 + the retries (RetryPolicy)
  bool ok() const { return status.ok(); }
};

// One received message and when the reader thread took it off the stream (steady clock), so
// that latency measurements do not include the consumer's own delay.
struct Received {
  sculpt::v1::ServerMessage message;
  std::chrono::steady_clock::time_point received_at;
};

// Options of a Join or Watch stream.
struct StreamOptions {
  // Overall deadline of the stream from its opening; zero = none (the stream lives until
  // finish() or cancel()). Tests set one so that no stream can outlive them.
  std::chrono::milliseconds deadline{0};
  // Wait for the channel to connect instead of failing at once when it cannot (gRPC
  // wait_for_ready); bounded by the deadline when there is one.
  bool wait_for_ready = false;
  // When set, the reader thread hands every message to it instead of queueing it, so no
  // consumer thread wakes per message; next() then only reports the end (nullopt). It must
  // be quick and must not call the stream's next(). The counts still count.
  std::function<void(Received&&)> on_message;
};

// gRPC metadata (key, value) pairs to send with a call.
using Metadata = std::vector<std::pair<std::string, std::string>>;

namespace detail {

// The queue a stream's reader thread fills. Unbounded by design: the reader never blocks
// on the consumer, so gRPC flow control never sees a slow consumer of this process (the
// server's coalescing is what bounds a slow *network* consumer). A consumer that stops
// polling grows it without limit: the load generator reads continuously; a caller that
// wants the server to see back-pressure uses pause_reading().
class MessageQueue {
 public:
  // `on_message`: see StreamOptions::on_message (empty: queue every message).
  explicit MessageQueue(std::function<void(Received&&)> on_message = {})
      : on_message_(std::move(on_message)) {}
  void push(sculpt::v1::ServerMessage message);
  // Marks the end of the stream with its final status; wakes every waiter.
  void close(grpc::Status status);
  // The next message, waiting up to `timeout`; nullopt on timeout or when the stream has
  // ended and everything was taken.
  std::optional<Received> pop(std::chrono::milliseconds timeout);
  // Waits up to `timeout` for close(); true when closed.
  bool wait_closed(std::chrono::milliseconds timeout);
  bool closed() const;
  // The final status once closed, else nullopt.
  std::optional<grpc::Status> status() const;
  std::size_t size() const;
  std::uint64_t received_count() const;
  std::uint64_t received_bytes() const;

 private:
  const std::function<void(Received&&)> on_message_;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<Received> messages_;
  bool closed_ = false;
  grpc::Status status_;
  std::uint64_t received_count_ = 0;
  std::uint64_t received_bytes_ = 0;
};

// What JoinStream and WatchStream share: the context, the queue, the reader thread and the
// pause switch.
class StreamBase {
 public:
  StreamBase(const StreamBase&) = delete;
  StreamBase& operator=(const StreamBase&) = delete;

  // The next server message, waiting up to `timeout`. nullopt on timeout, or when the stream
  // has ended and every message was taken (then ended() is true and status() is set).
  std::optional<sculpt::v1::ServerMessage> next(std::chrono::milliseconds timeout);
  // The same with the time the reader thread received it.
  std::optional<Received> next_timed(std::chrono::milliseconds timeout);

  // True once the server ended the stream (or it was cancelled or broke); messages received
  // before may still be queued.
  bool ended() const { return queue_.closed(); }
  // The final status once ended(), else nullopt.
  std::optional<grpc::Status> status() const { return queue_.status(); }
  // Waits up to `timeout` for the stream to end; true when it has.
  bool wait_ended(std::chrono::milliseconds timeout) { return queue_.wait_closed(timeout); }

  // Cancels the call (gRPC TryCancel): the server sees the stream end, the reader thread stops
  // and the status becomes CANCELLED unless the stream had ended before. Non-blocking.
  void cancel();

  // Stops taking messages off the stream after the one being read (if any), so they stay in
  // gRPC's flow-control window and then at the server: simulates a consumer that does not
  // read. resume_reading() continues. finish() and cancel() resume implicitly.
  void pause_reading();
  void resume_reading();

  // The server's x-sculpt-replica (initial metadata once the first message arrived, or the
  // trailing metadata) and x-sculpt-owner (trailing metadata, once ended()); empty when
  // absent or not yet known.
  std::string served_by() const;
  std::string owner() const;

  // Messages in the queue, and received so far (count and serialized bytes).
  std::size_t queued() const { return queue_.size(); }
  std::uint64_t received_count() const { return queue_.received_count(); }
  std::uint64_t received_bytes() const { return queue_.received_bytes(); }

 protected:
  explicit StreamBase(const StreamOptions& options);
  ~StreamBase();
  // Starts the reader thread; `read` reads one message (false at the end of the stream),
  // `finish` returns the call's final status.
  template <class ReadFn, class FinishFn>
  void start_reader(ReadFn read, FinishFn finish);
  // Joins the reader thread (after cancelling when it does not end within `timeout`).
  void stop_reader(std::chrono::milliseconds timeout);

  grpc::ClientContext context_;
  MessageQueue queue_;

 private:
  void wait_while_paused();
  // Takes what the reader needs of the server's metadata (reader thread).
  void note_initial_metadata();
  void note_trailing_metadata();

  mutable std::mutex metadata_mutex_;
  std::string served_by_;
  std::string owner_;
  std::mutex pause_mutex_;
  std::condition_variable pause_cv_;
  bool paused_ = false;
  bool stopping_ = false;
  std::thread reader_;
};

}  // namespace detail

// A participant's Join stream. Open it with SessionClient::join (sends the Hello) or
// SessionClient::open_join (sends nothing, for tests of a missing Hello).
class JoinStream : public detail::StreamBase {
 public:
  ~JoinStream();

  // Writes one message. False when the stream is already broken or half-closed (the reason
  // comes with status() once the reader has seen the end). Blocks while gRPC flow control
  // holds the write (the server reads continuously; bounded by the stream deadline).
  bool send(const sculpt::v1::ClientMessage& message);
  // A ClientMessage with this event and client_seq (echoed in the Ack or EventError).
  bool send_event(const sculpt::v1::StrokeEvent& event, std::uint64_t client_seq);
  // A ClientMessage with a Cursor at `position`.
  bool send_cursor(const sculpt::v1::Vec3& position, std::uint64_t client_seq = 0);
  bool send_hello(const sculpt::v1::Hello& hello);

  // Half-closes (WritesDone), lets the reader drain what the server still sends until the
  // server ends the stream, and returns the final status. Waits at most `timeout` for the
  // server to end it, then cancels (status CANCELLED). Idempotent: later calls return the
  // same status. Queued messages stay available through next().
  grpc::Status finish(std::chrono::milliseconds timeout = std::chrono::seconds(10));

 private:
  friend class SessionClient;
  JoinStream(sculpt::v1::Sculpt::Stub& stub, const StreamOptions& options,
             const Metadata& metadata);

  std::mutex write_mutex_;
  bool writes_done_ = false;
  bool write_failed_ = false;
  std::unique_ptr<grpc::ClientReaderWriter<sculpt::v1::ClientMessage, sculpt::v1::ServerMessage>>
      stream_;
  std::optional<grpc::Status> final_status_;
};

// A viewer's Watch stream: Joined, Snapshot (or Delta on resume), Presence, then Deltas.
class WatchStream : public detail::StreamBase {
 public:
  ~WatchStream();

  // Waits up to `timeout` for the server to end the stream, cancels when it does not, and
  // returns the final status (CANCELLED after a cancel). Idempotent.
  grpc::Status finish(std::chrono::milliseconds timeout = std::chrono::seconds(10));

 private:
  friend class SessionClient;
  WatchStream(sculpt::v1::Sculpt::Stub& stub, const sculpt::v1::WatchRequest& request,
              const StreamOptions& options, const Metadata& metadata);

  std::unique_ptr<grpc::ClientReader<sculpt::v1::ServerMessage>> stream_;
  std::optional<grpc::Status> final_status_;
};

class SessionClient {
 public:
  // The default deadline of unary calls.
  static constexpr std::chrono::milliseconds kDefaultDeadline{10000};

  explicit SessionClient(std::shared_ptr<grpc::Channel> channel);
  // make_channel(target, options) and a client on it.
  static SessionClient connect(const std::string& target, const ChannelOptions& options = {});

  // The key sent with every call about `session_id` (replaces a remembered one; empty
  // forgets it). create_session() sets the editor key of the session it created. Copies of a
  // client share its keys and token. Thread-safe.
  void set_key(const std::string& session_id, std::string key);
  // The key known for `session_id`; empty when none.
  std::string key(const std::string& session_id) const;
  // The operator token sent with every call (empty: none). Thread-safe.
  void set_operator_token(std::string token);
  // From now on this client sends the keys and token `other` knows, and shares them: what
  // either learns later, both send (e.g. a second channel to the same server, or a new one
  // after a server restart).
  void share_credentials(const SessionClient& other) { credentials_ = other.credentials_; }
  // How GetSession, Export and DeleteSession retry UNAVAILABLE (see above); where the
  // retries are logged.
  void set_retry(const RetryPolicy& policy) { retry_ = policy; }
  void set_log(LogSink sink) { log_ = std::move(sink); }

  // Waits up to `timeout` for the channel to be connected; true when it is.
  bool wait_connected(std::chrono::milliseconds timeout);

  CallResult<sculpt::v1::SessionInfo> create_session(
      const sculpt::v1::CreateSessionRequest& request,
      std::chrono::milliseconds deadline = kDefaultDeadline);
  // A session on a primitive base ("icosphere:4", "cube", ...).
  CallResult<sculpt::v1::SessionInfo> create_session(
      const std::string& name, const std::string& primitive,
      std::chrono::milliseconds deadline = kDefaultDeadline);
  CallResult<sculpt::v1::ListSessionsResponse> list_sessions(
      std::chrono::milliseconds deadline = kDefaultDeadline);
  CallResult<sculpt::v1::SessionInfo> get_session(
      const std::string& session_id, std::chrono::milliseconds deadline = kDefaultDeadline);
  // Export (a C++ keyword, hence the name).
  CallResult<sculpt::v1::ExportResponse> export_mesh(
      const std::string& session_id, sculpt::v1::UploadedMesh::Format format,
      std::chrono::milliseconds deadline = kDefaultDeadline);
  // DeleteSession; forgets the session's key when it succeeds.
  CallResult<sculpt::v1::DeleteSessionResponse> delete_session(
      const std::string& session_id, std::chrono::milliseconds deadline = kDefaultDeadline);

  // Opens a Join stream and sends `hello`. Never null; if the call fails the stream ends at
  // once with the status (check ended() / status(), or next() returning nullopt).
  std::unique_ptr<JoinStream> join(const sculpt::v1::Hello& hello,
                                   const StreamOptions& options = {});
  // Opens a Join stream without sending anything; with the key of `session_id` (if known)
  // in its metadata.
  std::unique_ptr<JoinStream> open_join(const StreamOptions& options = {},
                                        const std::string& session_id = {});
  // Opens a Watch stream.
  std::unique_ptr<WatchStream> watch(const sculpt::v1::WatchRequest& request,
                                     const StreamOptions& options = {});

  sculpt::v1::Sculpt::Stub& stub() { return *stub_; }
  const std::shared_ptr<grpc::Channel>& channel() const { return channel_; }
  // The metadata a call about `session_id` carries (empty id: the token alone).
  Metadata metadata(const std::string& session_id) const;

 private:
  struct Credentials {
    mutable std::mutex mutex;
    std::map<std::string, std::string> keys;  // session id -> key
    std::string token;
  };
  // sets the deadline and the metadata of a unary call
  void prepare(grpc::ClientContext& context, const std::string& session_id,
               std::chrono::milliseconds deadline) const;
  // One session-scoped unary call, `invoke(context, &response)`, retried by retry_.
  template <class Response, class Invoke>
  CallResult<Response> call_session(const char* what, const std::string& session_id,
                                    std::chrono::milliseconds deadline, Invoke invoke);

  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<sculpt::v1::Sculpt::Stub> stub_;
  std::shared_ptr<Credentials> credentials_ = std::make_shared<Credentials>();
  RetryPolicy retry_;
  LogSink log_;
};

// Writes `line` to `sink`, or to stderr when it is empty.
void write_log(const LogSink& sink, const std::string& line);
// The value of `name` in gRPC metadata (the first); empty when absent.
std::string metadata_value(const std::multimap<grpc::string_ref, grpc::string_ref>& metadata,
                           const char* name);

// A name for a gRPC status code ("INVALID_ARGUMENT"), for messages.
const char* status_code_name(grpc::StatusCode code);

}  // namespace sculpt::client
