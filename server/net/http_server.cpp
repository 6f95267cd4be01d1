#include "net/http_server.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <boost/asio/dispatch.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/ssl/context.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket/rfc6455.hpp>
#include <cctype>
#include <exception>
#include <fstream>
#include <mutex>
#include <optional>
#include <sstream>
#include <system_error>
#include <thread>
#include <type_traits>

#include "net/websocket_accept.h"
#include "telemetry/log.h"

namespace sculpt::net {
namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
using tcp = asio::ip::tcp;
using telemetry::Level;
using telemetry::log;

constexpr std::string_view kServerName = "sculpt-server";
constexpr std::string_view kDefaultContentType = "text/plain; charset=utf-8";
// after an error answer: how long to read and discard what the peer still sends, so that
// closing with unread bytes (which resets the connection) cannot destroy the answer in flight
constexpr std::chrono::milliseconds kLinger{2000};
constexpr std::chrono::milliseconds kAcceptRetry{100};

struct Shared {
  HttpAsyncHandler handler;
  HttpServerOptions options;
  bool tls = false;
  WebSocketRoutes websockets;
  // registers an upgraded connection with the server (so stop() can close it); false
  // when the server is stopping
  std::function<bool(const std::shared_ptr<WebSocketConnection>&)> adopt;
};

std::string endpoint_text(const std::string& address, std::uint16_t port) {
  if (address.find(':') != std::string::npos) {
    return "[" + address + "]:" + std::to_string(port);
  }
  return address + ":" + std::to_string(port);
}

// note: Beast 1.74 speaks boost::string_view
beast::string_view beast_view(std::string_view s) { return {s.data(), s.size()}; }

bool is_header_safe(std::string_view name, std::string_view value) {
  if (name.empty()) return false;
  for (const char c : name) {
    const auto u = static_cast<unsigned char>(c);
    if (u <= 0x20 || u >= 0x7f || c == ':') return false;
  }
  return value.find_first_of("\r\n") == std::string_view::npos &&
         value.find('\0') == std::string_view::npos;
}

HttpResponse plain(int status, std::string body) {
  HttpResponse res;
  res.status = status;
  res.body = std::move(body);
  return res;
}

// What the server holds of a connection, whatever its stream.
class ConnectionBase {
 public:
  virtual ~ConnectionBase() = default;
  virtual void start() = 0;
  // From any thread: closes the socket on the strand; pending operations end aborted.
  virtual void close() = 0;
};

// One accepted connection over `Stream` (PlainStream, or TlsStream after its handshake):
// read a request, answer it, repeat while keep-alive holds. Owned by its pending
// operation's handler (shared_from_this); every member is touched only on the connection's
// strand.
template <class Stream>
class Connection final : public ConnectionBase,
                         public std::enable_shared_from_this<Connection<Stream>> {
 public:
  // `args` make the stream: a socket, and for TLS the SSL context.
  template <class... Args>
  explicit Connection(std::shared_ptr<const Shared> shared, Args&&... args)
      : stream_(std::forward<Args>(args)...), shared_(std::move(shared)) {}

  void start() override {
    asio::dispatch(stream_.get_executor(), [self = this->shared_from_this()] {
      if constexpr (std::is_same_v<Stream, TlsStream>) {
        // note: the handshake counts against the read timeout, as a slow request would
        beast::get_lowest_layer(self->stream_).expires_after(self->shared_->options.read_timeout);
        self->stream_.async_handshake(asio::ssl::stream_base::server, [self](beast::error_code ec) {
          if (ec) {
            log(Level::kDebug, "tls handshake failed", {{"error", ec.message()}});
            return self->shut();
          }
          self->read_request();
        });
      } else {
        self->read_request();
      }
    });
  }

  void close() override {
    asio::dispatch(stream_.get_executor(), [self = this->shared_from_this()] { self->shut(); });
  }

 private:
  void read_request() {
    if (closed_) return;
    parser_.emplace();
    parser_->body_limit(static_cast<std::uint64_t>(shared_->options.max_request_bytes));
    parser_->header_limit(shared_->options.max_header_bytes);
    beast::get_lowest_layer(stream_).expires_after(shared_->options.read_timeout);
    http::async_read(stream_, buffer_, *parser_,
                     beast::bind_front_handler(&Connection::on_read, this->shared_from_this()));
  }

  void on_read(beast::error_code ec, std::size_t /*bytes*/) {
    if (ec) {
      // note: end_of_stream is the peer closing between requests; timeouts and socket
      // errors leave nobody to answer; every other parser error is the peer's mistake
      if (ec == http::error::end_of_stream ||
          ec.category() != http::make_error_code(http::error::end_of_stream).category()) {
        shut();
        return;
      }
      if (ec == http::error::body_limit) {
        answer_error(413, "request body too large\n");
      } else if (ec == http::error::header_limit) {
        answer_error(431, "request header too large\n");
      } else {
        answer_error(400, "bad request: " + ec.message() + "\n");
      }
      return;
    }
    http::request<http::string_body> req = parser_->release();

    // note: the WebSocket upgrade comes before the handler: the stream leaves this
    // connection, which then ends (closed_ keeps close() off the moved-from stream)
    if (beast::websocket::is_upgrade(req)) {
      const std::string_view target(req.target().data(), req.target().size());
      const auto route = shared_->websockets.find(target.substr(0, target.find('?')));
      if (route == shared_->websockets.end()) {
        answer_error(404, "no WebSocket endpoint at this path\n");
        return;
      }
      const auto origin = req.find(http::field::origin);
      if (origin != req.end() &&
          !is_allowed_origin(
              std::string_view(origin->value().data(), origin->value().size()),
              std::string_view(req[http::field::host].data(), req[http::field::host].size()),
              shared_->tls, shared_->options.websocket.allowed_origins)) {
        answer_error(403, "this origin may not open a WebSocket here (docs/server.md, Origin)\n");
        return;
      }
      closed_ = true;
      auto ws = accept_websocket(std::move(stream_), std::move(req), shared_->options.websocket,
                                 route->second);
      if (!shared_->adopt(ws)) abort_websocket(ws);
      return;
    }

    const bool head = req.method() == http::verb::head;
    HttpRequest request;
    request.method = head ? std::string("GET") : std::string(req.method_string());
    request.target = std::string(req.target());
    request.body = std::move(req.body());
    beast::error_code endpoint_ec;
    const tcp::endpoint remote =
        beast::get_lowest_layer(stream_).socket().remote_endpoint(endpoint_ec);
    if (!endpoint_ec) request.remote_address = remote.address().to_string();
    for (const auto& field : req) {
      std::string name(field.name_string().data(), field.name_string().size());
      for (char& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
      request.headers.emplace_back(std::move(name),
                                   std::string(field.value().data(), field.value().size()));
    }

    call_handler(request, req.version(), req.keep_alive(), head);
  }

  // The handler answers through a responder, now or later from any thread; its answer is
  // sent on this connection's strand. The next request is read only after it is sent.
  void call_handler(const HttpRequest& request, unsigned version, bool keep_alive, bool head) {
    auto answered = std::make_shared<std::atomic<bool>>(false);
    HttpResponder respond = [self = this->shared_from_this(), answered, target = request.target,
                             version, keep_alive, head](HttpResponse answer) {
      if (answered->exchange(true)) return;  // note: only the first answer counts
      if (answer.status < 100 || answer.status > 599) {
        log(Level::kError, "http handler returned a bad status",
            {{"target", target}, {"status", answer.status}});
        answer = plain(500, "internal server error\n");
      }
      asio::dispatch(self->stream_.get_executor(),
                     [self, answer = std::move(answer), version, keep_alive, head]() mutable {
                       self->send(std::move(answer), version, keep_alive, head);
                     });
    };
    try {
      shared_->handler(request, respond);
      return;
    } catch (const std::exception& e) {
      log(Level::kError, "http handler threw",
          {{"method", request.method}, {"target", request.target}, {"error", e.what()}});
    } catch (...) {
      log(Level::kError, "http handler threw",
          {{"method", request.method}, {"target", request.target}, {"error", "unknown"}});
    }
    respond(plain(500, "internal server error\n"));
  }

  void answer_error(int status, std::string body) {
    send(plain(status, std::move(body)), 11, /*keep_alive=*/false, /*head=*/false);
  }

  void send(HttpResponse answer, unsigned version, bool keep_alive, bool head) {
    if (closed_) return;  // stopped while the handler worked
    res_ = http::response<http::string_body>{};
    res_.version(version);
    res_.result(static_cast<unsigned>(answer.status));
    res_.set(http::field::server, beast_view(kServerName));
    res_.set(http::field::content_type,
             beast_view(answer.content_type.empty() ? kDefaultContentType : answer.content_type));
    for (const auto& [name, value] : shared_->options.headers) res_.set(name, value);
    for (auto& [name, value] : answer.headers) {
      // note: a CR or LF from a handler would split the header block (response splitting)
      if (!is_header_safe(name, value)) {
        log(Level::kError, "http handler returned a bad header", {{"name", name}});
        continue;
      }
      res_.set(name, value);
    }
    // 1xx, 204 and 304 carry no body (Beast refuses to frame one)
    const unsigned code = res_.result_int();
    if (code < 200 || code == 204 || code == 304) answer.body.clear();
    const std::size_t body_size = answer.body.size();
    res_.body() = std::move(answer.body);
    res_.keep_alive(keep_alive);
    res_.prepare_payload();
    if (head) {
      res_.body().clear();
      if (code >= 200 && code != 204 && code != 304) res_.content_length(body_size);
    }
    const bool close_after = !res_.keep_alive();
    beast::get_lowest_layer(stream_).expires_after(shared_->options.write_timeout);
    http::async_write(stream_, res_,
                      [self = this->shared_from_this(), close_after](
                          beast::error_code ec, std::size_t) { self->on_write(close_after, ec); });
  }

  void on_write(bool close_after, beast::error_code ec) {
    if (ec) {
      shut();
      return;
    }
    if (close_after) {
      linger();
      return;
    }
    read_request();
  }

  // Half-closes, then reads and discards until the peer closes or kLinger passes.
  void linger() {
    if (closed_) return;
    beast::error_code ignored;
    beast::get_lowest_layer(stream_).socket().shutdown(tcp::socket::shutdown_send, ignored);
    beast::get_lowest_layer(stream_).expires_after(kLinger);
    drain();
  }

  void drain() {
    stream_.async_read_some(asio::buffer(drain_buffer_),
                            [self = this->shared_from_this()](beast::error_code ec, std::size_t) {
                              if (ec) {
                                self->shut();
                                return;
                              }
                              self->drain();
                            });
  }

  void shut() {
    if (closed_) return;
    closed_ = true;
    beast::error_code ignored;
    beast::get_lowest_layer(stream_).socket().shutdown(tcp::socket::shutdown_both, ignored);
    beast::get_lowest_layer(stream_).close();
  }

  Stream stream_;
  std::shared_ptr<const Shared> shared_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  http::response<http::string_body> res_;  // the answer being written
  std::array<char, 4096> drain_buffer_{};
  bool closed_ = false;
};

}  // namespace

std::string_view HttpRequest::path() const {
  const std::string_view t = target;
  return t.substr(0, t.find('?'));
}

std::string_view HttpRequest::query() const {
  const std::string_view t = target;
  const std::size_t q = t.find('?');
  return q == std::string_view::npos ? std::string_view() : t.substr(q + 1);
}

std::string_view HttpRequest::header(std::string_view lower_case_name) const {
  for (const auto& [name, value] : headers)
    if (name == lower_case_name) return value;
  return {};
}

void HttpRouter::add(std::string method, std::string path, HttpHandler handler) {
  add_async(std::move(method), std::move(path),
            [handler = std::move(handler)](const HttpRequest& request, HttpResponder respond) {
              respond(handler(request));
            });
}

void HttpRouter::add_async(std::string method, std::string path, HttpAsyncHandler handler) {
  routes_[std::move(path)][std::move(method)] = std::move(handler);
}

void HttpRouter::set_fallback(HttpHandler handler) { fallback_ = std::move(handler); }

HttpResponse HttpRouter::operator()(const HttpRequest& request) const {
  // note: only for routers without asynchronous routes (see the header)
  std::optional<HttpResponse> answer;
  dispatch(request, [&answer](HttpResponse r) { answer = std::move(r); });
  return answer ? std::move(*answer) : plain(500, "internal server error\n");
}

void HttpRouter::dispatch(const HttpRequest& request, HttpResponder respond) const {
  const auto route = routes_.find(request.path());
  if (route == routes_.end()) {
    respond(fallback_ ? fallback_(request) : plain(404, "not found\n"));
    return;
  }
  const auto method = route->second.find(request.method);
  if (method == route->second.end()) {
    HttpResponse res = plain(405, "method not allowed\n");
    std::string allow;
    for (const auto& [name, handler] : route->second) {
      if (!allow.empty()) allow += ", ";
      allow += name;
      if (name == "GET") allow += ", HEAD";
    }
    res.headers.emplace_back("Allow", std::move(allow));
    respond(std::move(res));
    return;
  }
  method->second(request, std::move(respond));
}

namespace {

std::string lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

}  // namespace

bool is_allowed_origin(std::string_view origin, std::string_view host, bool tls,
                       const std::vector<std::string>& allowed) {
  const std::string o = lower(origin);
  if (o == "null") return false;
  if (!host.empty() && o == (tls ? "https://" : "http://") + lower(host)) return true;
  for (const std::string& a : allowed)
    if (o == lower(a)) return true;
  return false;
}

namespace {

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

// %xx decoded once ('+' stays '+': this is a path, not a form); false on a bad escape
bool percent_decode(std::string_view in, std::string& out) {
  out.clear();
  for (std::size_t i = 0; i < in.size(); ++i) {
    if (in[i] != '%') {
      out += in[i];
      continue;
    }
    if (i + 3 > in.size()) return false;
    const int hi = hex_value(in[i + 1]);
    const int lo = hex_value(in[i + 2]);
    if (hi < 0 || lo < 0) return false;
    out += static_cast<char>(hi * 16 + lo);
    i += 2;
  }
  return true;
}

bool is_within(const std::filesystem::path& root, const std::filesystem::path& p) {
  const auto [r, q] = std::mismatch(root.begin(), root.end(), p.begin(), p.end());
  return r == root.end();
}

}  // namespace

StaticFiles::StaticFiles(std::filesystem::path root, std::string missing_message)
    : missing_message_(std::move(missing_message)) {
  std::error_code ec;
  root_ = std::filesystem::canonical(root, ec);
  if (ec) {
    root_ = std::move(root);
    if (missing_message_.empty()) missing_message_ = "no web root at " + root_.string() + "\n";
  }
}

std::string_view StaticFiles::content_type(std::string_view path) {
  const std::size_t slash = path.rfind('/');
  const std::string_view name = slash == std::string_view::npos ? path : path.substr(slash + 1);
  const std::size_t dot = name.rfind('.');
  const std::string_view ext =
      dot == std::string_view::npos ? std::string_view() : name.substr(dot);
  if (ext == ".html") return "text/html; charset=utf-8";
  if (ext == ".js" || ext == ".mjs") return "text/javascript; charset=utf-8";
  if (ext == ".css") return "text/css; charset=utf-8";
  if (ext == ".wasm") return "application/wasm";
  if (ext == ".png") return "image/png";
  if (ext == ".svg") return "image/svg+xml";
  if (ext == ".json" || ext == ".map") return "application/json";
  if (ext == ".ico") return "image/x-icon";
  if (ext == ".txt") return "text/plain; charset=utf-8";
  return "application/octet-stream";
}

HttpResponse StaticFiles::operator()(const HttpRequest& request) const {
  if (!missing_message_.empty()) return plain(404, missing_message_);
  if (request.method != "GET") {
    HttpResponse res = plain(405, "method not allowed\n");
    res.headers.emplace_back("Allow", "GET, HEAD");
    return res;
  }
  std::string path;
  if (!percent_decode(request.path(), path)) return plain(400, "bad percent escape in the path\n");
  if (path.empty() || path[0] != '/') return plain(400, "the path must start with '/'\n");
  if (path == "/") path = "/index.html";
  // note: decoded once and checked after decoding: "%2e%2e" is "..", "%252e" stays "%2e"
  std::filesystem::path relative;
  std::size_t start = 1;
  while (start <= path.size()) {
    std::size_t end = path.find('/', start);
    if (end == std::string::npos) end = path.size();
    const std::string_view segment(path.data() + start, end - start);
    if (segment.empty() || segment == "." || segment == ".." ||
        segment.find('\\') != std::string_view::npos ||
        segment.find('\0') != std::string_view::npos) {
      return plain(400, "bad path\n");
    }
    relative /= std::string(segment);
    start = end + 1;
  }
  std::error_code ec;
  // note: canonical() resolves symlinks; what leaves the root is not served
  const std::filesystem::path file = std::filesystem::canonical(root_ / relative, ec);
  if (ec || !is_within(root_, file) || !std::filesystem::is_regular_file(file, ec) || ec)
    return plain(404, "not found\n");
  const auto size = std::filesystem::file_size(file, ec);
  if (ec) return plain(404, "not found\n");
  const auto mtime = std::filesystem::last_write_time(file, ec);
  if (ec) return plain(404, "not found\n");

  HttpResponse res;
  res.content_type = std::string(content_type(path));
  const bool hashed = path.starts_with("/assets/");
  if (hashed) {
    res.headers.emplace_back("Cache-Control", "public, max-age=31536000, immutable");
  } else {
    std::ostringstream etag;
    etag << '"' << std::hex << size << '-'
         << static_cast<unsigned long long>(mtime.time_since_epoch().count()) << '"';
    res.headers.emplace_back("Cache-Control", "no-cache");
    res.headers.emplace_back("ETag", etag.str());
    const std::string_view match = request.header("if-none-match");
    if (!match.empty() && match.find(etag.str()) != std::string_view::npos) {
      res.status = 304;
      return res;
    }
  }
  std::ifstream in(file, std::ios::binary);
  if (!in) return plain(404, "not found\n");
  res.body.resize(static_cast<std::size_t>(size));
  in.read(res.body.data(), static_cast<std::streamsize>(size));
  res.body.resize(static_cast<std::size_t>(in.gcount()));
  res.headers.emplace_back("X-Content-Type-Options", "nosniff");
  return res;
}

struct HttpServer::Impl {
  // note: declared before the io_context, destroyed after every stream that uses it
  std::optional<asio::ssl::context> tls;
  // note: declared first, destroyed last: every socket, timer and pending handler belongs to it
  asio::io_context ioc;
  tcp::acceptor acceptor{asio::make_strand(ioc)};
  asio::steady_timer accept_retry{acceptor.get_executor()};
  std::shared_ptr<const Shared> shared;
  std::uint16_t port = 0;
  std::vector<std::thread> threads;

  std::mutex mutex;  // guards stopping, connections and websockets
  bool stopping = false;
  std::vector<std::weak_ptr<ConnectionBase>> connections;
  std::vector<std::weak_ptr<WebSocketConnection>> websockets;

  bool adopt(const std::shared_ptr<WebSocketConnection>& ws) {
    std::lock_guard lock(mutex);
    if (stopping) return false;
    std::erase_if(websockets, [](const auto& weak) { return weak.expired(); });
    websockets.push_back(ws);
    return true;
  }

  std::mutex stop_mutex;  // serializes stop()
  bool stopped = false;

  explicit Impl(int io_threads) : ioc(io_threads) {}

  bool is_stopping() {
    std::lock_guard lock(mutex);
    return stopping;
  }

  // runs on the acceptor's strand
  void accept() {
    acceptor.async_accept(asio::make_strand(ioc), [this](beast::error_code ec, tcp::socket socket) {
      if (ec) {
        if (ec == asio::error::operation_aborted || is_stopping()) return;
        // note: EMFILE and friends: back off instead of spinning on a failing accept
        log(Level::kWarn, "http accept failed", {{"error", ec.message()}});
        accept_retry.expires_after(kAcceptRetry);
        accept_retry.async_wait([this](beast::error_code wait_ec) {
          if (!wait_ec && !is_stopping()) accept();
        });
        return;
      }
      // note: small answers (and, later, WebSocket frames) must not wait for Nagle + delayed ACK
      beast::error_code ignored;
      socket.set_option(tcp::no_delay(true), ignored);
      std::shared_ptr<ConnectionBase> connection;
      if (tls) {
        connection = std::make_shared<Connection<TlsStream>>(shared, std::move(socket), *tls);
      } else {
        connection = std::make_shared<Connection<PlainStream>>(shared, std::move(socket));
      }
      {
        std::lock_guard lock(mutex);
        if (stopping) return;  // the socket closes with `connection`
        std::erase_if(connections, [](const auto& weak) { return weak.expired(); });
        connections.push_back(connection);
      }
      connection->start();
      accept();
    });
  }
};

HttpServer::HttpServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

HttpServer::~HttpServer() { stop(); }

std::unique_ptr<HttpServer> HttpServer::start(const std::string& bind_address, std::uint16_t port,
                                              HttpHandler handler, std::string* error,
                                              const HttpServerOptions& options,
                                              WebSocketRoutes websockets) {
  if (!handler) {
    if (error)
      *error = "http: cannot listen on " + endpoint_text(bind_address, port) + ": no handler";
    return nullptr;
  }
  return start_async(
      bind_address, port,
      [handler = std::move(handler)](const HttpRequest& request, HttpResponder respond) {
        respond(handler(request));
      },
      error, options, std::move(websockets));
}

std::unique_ptr<HttpServer> HttpServer::start(const std::string& bind_address, std::uint16_t port,
                                              HttpRouter router, std::string* error,
                                              const HttpServerOptions& options,
                                              WebSocketRoutes websockets) {
  return start_async(
      bind_address, port,
      [router = std::move(router)](const HttpRequest& request, HttpResponder respond) {
        router.dispatch(request, std::move(respond));
      },
      error, options, std::move(websockets));
}

std::unique_ptr<HttpServer> HttpServer::start_async(const std::string& bind_address,
                                                    std::uint16_t port, HttpAsyncHandler handler,
                                                    std::string* error,
                                                    const HttpServerOptions& options,
                                                    WebSocketRoutes websockets) {
  const auto fail = [&](const std::string& why) -> std::unique_ptr<HttpServer> {
    if (error) *error = "http: cannot listen on " + endpoint_text(bind_address, port) + ": " + why;
    return nullptr;
  };
  if (!handler) return fail("no handler");
  if (options.io_threads < 1) return fail("io_threads must be >= 1");

  auto impl = std::make_unique<Impl>(options.io_threads);
  if (!options.tls_cert_pem.empty() || !options.tls_key_pem.empty()) {
    impl->tls.emplace(asio::ssl::context::tls_server);
    asio::ssl::context& ctx = *impl->tls;
    beast::error_code ec;
    ctx.set_options(asio::ssl::context::default_workarounds | asio::ssl::context::no_sslv2 |
                        asio::ssl::context::no_sslv3 | asio::ssl::context::no_tlsv1 |
                        asio::ssl::context::no_tlsv1_1,
                    ec);
    if (!ec) ctx.use_certificate_chain(asio::buffer(options.tls_cert_pem), ec);
    if (ec) return fail("TLS certificate refused: " + ec.message());
    ctx.use_private_key(asio::buffer(options.tls_key_pem), asio::ssl::context::pem, ec);
    if (ec) return fail("TLS private key refused: " + ec.message());
    if (SSL_CTX_check_private_key(ctx.native_handle()) != 1)
      return fail("the TLS private key does not match the certificate");
  }
  Impl* raw_impl = impl.get();
  HttpServerOptions shared_options = options;
  shared_options.websocket.response_headers.insert(shared_options.websocket.response_headers.end(),
                                                   options.headers.begin(), options.headers.end());
  impl->shared = std::make_shared<const Shared>(Shared{
      std::move(handler), std::move(shared_options), impl->tls.has_value(), std::move(websockets),
      [raw_impl](const std::shared_ptr<WebSocketConnection>& ws) { return raw_impl->adopt(ws); }});

  // note: numeric addresses only (and "localhost"): no DNS lookup at startup
  beast::error_code ec;
  const asio::ip::address address = asio::ip::make_address(
      bind_address == "localhost" ? std::string("127.0.0.1") : bind_address, ec);
  if (ec) return fail("not an IP address");
  const tcp::endpoint endpoint(address, port);

  tcp::acceptor& acceptor = impl->acceptor;
  acceptor.open(endpoint.protocol(), ec);
  if (ec) return fail(ec.message());
  // note: lets a restarted server bind while old connections sit in TIME_WAIT; on Linux it
  // does not let two servers listen on one port
  acceptor.set_option(asio::socket_base::reuse_address(true), ec);
  if (ec) return fail(ec.message());
  acceptor.bind(endpoint, ec);
  if (ec) return fail(ec.message());
  acceptor.listen(asio::socket_base::max_listen_connections, ec);
  if (ec) return fail(ec.message());
  impl->port = acceptor.local_endpoint(ec).port();
  if (ec) return fail(ec.message());

  Impl* raw = impl.get();
  asio::dispatch(acceptor.get_executor(), [raw] { raw->accept(); });
  for (int i = 0; i < options.io_threads; ++i) {
    raw->threads.emplace_back([raw] { raw->ioc.run(); });
  }
  return std::unique_ptr<HttpServer>(new HttpServer(std::move(impl)));
}

std::uint16_t HttpServer::port() const { return impl_->port; }

void HttpServer::stop(std::chrono::milliseconds grace) {
  std::lock_guard stop_lock(impl_->stop_mutex);
  if (impl_->stopped) return;
  std::vector<std::weak_ptr<ConnectionBase>> connections;
  std::vector<std::weak_ptr<WebSocketConnection>> websockets;
  {
    std::lock_guard lock(impl_->mutex);
    impl_->stopping = true;
    connections.swap(impl_->connections);
    websockets.swap(impl_->websockets);
  }
  Impl* raw = impl_.get();
  asio::post(raw->acceptor.get_executor(), [raw] {
    beast::error_code ignored;
    raw->acceptor.close(ignored);
    raw->accept_retry.cancel();
  });
  for (const auto& weak : connections) {
    if (const auto connection = weak.lock()) connection->close();
  }
  // WebSockets closing by themselves (e.g. after the registry closed every outbox) get to
  // finish their close handshake; a WebSocket lives as long as an operation is pending
  const auto deadline = std::chrono::steady_clock::now() + grace;
  const auto any_open = [&] {
    return std::any_of(websockets.begin(), websockets.end(),
                       [](const auto& weak) { return !weak.expired(); });
  };
  while (any_open() && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  for (const auto& weak : websockets) {
    if (const auto ws = weak.lock()) abort_websocket(ws);
  }
  // run() returns once the aborted operations have finished: nothing schedules more
  for (std::thread& t : raw->threads) t.join();
  raw->threads.clear();
  impl_->stopped = true;
}

}  // namespace sculpt::net
