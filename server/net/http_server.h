#pragma once
// HttpServer: the HTTP/1.1 endpoint of sculpt-server (GET /metrics, /healthz, the browser
// client's JSON API and static files) and its WebSocket endpoints, on Boost.Beast.
//
//   HttpRouter router;
//   router.add("GET", "/metrics", [&](const HttpRequest&) {
//     return HttpResponse{200, std::string(telemetry::kPrometheusContentType), registry.render()};
//   });
//   router.set_fallback(StaticFiles("web/dist"));        // every other path: a file
//   WebSocketRoutes websockets{{"/ws", join_endpoint}};  // net/websocket.h
//   std::string error;
//   auto http = HttpServer::start("127.0.0.1", 8080, router, &error, {}, websockets);
//   if (!http) { ... error says why ... }
//   ...
//   http->stop();
//
// Connections: HTTP/1.1 keep-alive (HTTP/1.0 closes after each response unless asked),
// requests on one connection answered in order. Each connection runs on its own strand of
// `io_threads` threads, so one connection's requests never run concurrently, but different
// connections' may: the handler must be thread-safe when io_threads > 1. The handler runs
// on an io thread: it must not block (it holds up every connection on that thread) and must
// not call stop(). Slow work goes through an asynchronous handler (HttpAsyncHandler,
// HttpRouter::add_async): it hands the work to another thread and answers from there; the
// connection reads its next request once the answer is sent, the others go on meanwhile.
//
// TLS: with HttpServerOptions::tls_cert_pem and tls_key_pem every connection is HTTPS (and
// its WebSockets WSS): the same code path over a TLS stream, after a TLS handshake that
// must finish within read_timeout (TLS 1.2 or newer).
//
// What the server answers itself, without calling the handler (and then closes):
//   400  a malformed request (bad request line, header or chunk encoding)
//   413  a body larger than `max_request_bytes` (Content-Length checked before reading)
//   431  a header block larger than `max_header_bytes`
// A handler that throws gets 500 (logged; the connection stays usable); a handler status
// outside 100..599 becomes 500. A request that takes longer than `read_timeout` to arrive,
// counted from the end of the previous response, idle keep-alive time included, has its
// connection closed without an answer, so idle sockets cannot pile up.
//
// HEAD: the handler sees method "GET" and the server sends the headers of its answer
// (Content-Length included) without the body.
//
// WebSocket: a GET with `Upgrade: websocket` whose path is a key of `websockets` is checked
// in the connection's request step, before the handler: the connection's stream becomes a
// WebSocket (RFC 6455 handshake by Beast) and, once the handshake is done, that route's
// WebSocketHandler gets it (net/websocket.h). An upgrade request for any other path gets
// 404, one whose Origin is_allowed_origin() refuses 403 (before any handshake); plain
// requests keep going through the HttpHandler.
//
// Thread-safety: start(), port() and stop() may be called from any thread but not from
// a handler; stop() is idempotent and may race with itself.

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "net/websocket.h"

namespace sculpt::net {

struct HttpRequest {
  std::string method;  // "GET", "POST", ... as sent (a HEAD request arrives as "GET")
  std::string target;  // path and query as sent: "/metrics?x=1"
  std::string body;
  // Every request header, names lower-cased ("if-none-match"), in arrival order.
  std::vector<std::pair<std::string, std::string>> headers;
  // The peer's IP address as text ("127.0.0.1", "::1"); empty when the socket cannot say.
  std::string remote_address;

  // The target before '?': "/metrics".
  std::string_view path() const;
  // The target after '?' (empty when there is none): "x=1".
  std::string_view query() const;
  // The first header of that (lower-case) name; empty when there is none.
  std::string_view header(std::string_view lower_case_name) const;
};

struct HttpResponse {
  int status = 200;
  std::string content_type;  // empty: "text/plain; charset=utf-8"
  std::string body;
  // More headers, e.g. {"Cache-Control", "no-store"}; Content-Length, Content-Type, Server
  // and Connection are the server's. A header whose name is not a token or whose value holds
  // CR, LF or NUL is dropped (and logged): no response splitting.
  std::vector<std::pair<std::string, std::string>> headers;
};

using HttpHandler = std::function<HttpResponse(const HttpRequest&)>;
// Sends the answer of one request; call it once, from any thread (later calls are ignored).
using HttpResponder = std::function<void(HttpResponse)>;
// A handler that may answer later: it copies what it needs of the request (which is gone
// when it returns) and calls `respond` when done, e.g. from a worker thread.
using HttpAsyncHandler = std::function<void(const HttpRequest&, HttpResponder respond)>;

// Whether a page of `origin` (the Origin header of a WebSocket upgrade) may open one on this
// server: its own origin (scheme by `tls`, then the Host header, compared case-insensitively)
// or one of `allowed`. "null" (sandboxed frames, file: pages) never is. A request without an
// Origin is not a browser's and is not checked (the caller skips it): Origin defends a
// visitor's browser against other sites, and a non-browser client could send any Origin.
bool is_allowed_origin(std::string_view origin, std::string_view host, bool tls,
                       const std::vector<std::string>& allowed);

// Routes by exact path and method: 405 (with an Allow header) for a known path and another
// method; an unknown path goes to the fallback (404 without one). A HEAD request matches
// the GET route. Add every route before the router is handed to a server; after that
// dispatch() and operator() are thread-safe. Copyable.
class HttpRouter {
 public:
  // Replaces any handler of the same method and path. `method` is upper case ("GET").
  void add(std::string method, std::string path, HttpHandler handler);
  // The same for a handler that answers later (see HttpAsyncHandler).
  void add_async(std::string method, std::string path, HttpAsyncHandler handler);
  // Answers every request whose path has no route (e.g. StaticFiles).
  void set_fallback(HttpHandler handler);

  // Routes `request`; `respond` gets the answer (at once, or later for an async route).
  void dispatch(const HttpRequest& request, HttpResponder respond) const;
  // The answer of a router whose routes all answer at once (500 for one that did not).
  HttpResponse operator()(const HttpRequest& request) const;

 private:
  std::map<std::string, std::map<std::string, HttpAsyncHandler>, std::less<>>
      routes_;  // path -> method
  HttpHandler fallback_;
};

// Serves the regular files under `root` for GET (and HEAD): "/" is "/index.html". The
// path is percent-decoded once; a decoded path holding "..", ".", an empty segment, a
// backslash or a NUL is refused with 400; what does not resolve (symlinks included) to a
// regular file under the root gets 404, as does a directory. Other methods get 405.
// Content-Type by extension (.html .js .mjs .css .wasm .png .svg .json .ico .txt .map;
// else application/octet-stream). Caching: files under "/assets/" are taken to carry a
// content hash in their name (the bundler's) and are cached for a year ("immutable");
// everything else is "no-cache" with an ETag (size and mtime), and a matching
// If-None-Match gets 304. Files are read per request (no cache in the server).
//
// With `missing_message` set (the root does not exist), every request gets 404 with that
// message instead. Thread-safe; copyable.
class StaticFiles {
 public:
  explicit StaticFiles(std::filesystem::path root, std::string missing_message = {});
  HttpResponse operator()(const HttpRequest& request) const;

  // The MIME type answered for `path`'s extension.
  static std::string_view content_type(std::string_view path);

 private:
  std::filesystem::path root_;  // canonical
  std::string missing_message_;
};

struct HttpServerOptions {
  int io_threads = 1;                               // >= 1
  std::size_t max_request_bytes = 1 << 20;          // body limit (1 MiB); larger -> 413
  std::uint32_t max_header_bytes = 16 << 10;        // request line + headers; larger -> 431
  std::chrono::milliseconds read_timeout{30'000};   // a whole request, idle time included
  std::chrono::milliseconds write_timeout{30'000};  // a whole response
  WebSocketOptions websocket;                       // every WebSocket route
  // Headers of every response the server sends, its own refusals and WebSocket upgrades
  // included (e.g. x-sculpt-replica, net/routing.h); a handler's header of the same name
  // replaces one.
  std::vector<std::pair<std::string, std::string>> headers;
  // Both set: HTTPS and WSS with this certificate chain and private key (PEM text). A chain
  // or key that does not parse, or a key that is not the certificate's, fails start().
  std::string tls_cert_pem;
  std::string tls_key_pem;
};

class HttpServer {
 public:
  // Binds `bind_address` (a numeric IPv4 or IPv6 address: "127.0.0.1", "0.0.0.0", "::";
  // or "localhost", meaning 127.0.0.1; no DNS lookup) on
  // `port` (0: any free port; see port()) and starts serving with `handler` on its own io
  // threads. On failure (bad address, port in use, no permission) returns null and, if
  // `error` is not null, sets *error to one line naming the address and the reason.
  // `websockets`: the WebSocket endpoints by exact path (see above).
  static std::unique_ptr<HttpServer> start(const std::string& bind_address, std::uint16_t port,
                                           HttpHandler handler, std::string* error,
                                           const HttpServerOptions& options = {},
                                           WebSocketRoutes websockets = {});
  // The same with a router, whose asynchronous routes answer later.
  static std::unique_ptr<HttpServer> start(const std::string& bind_address, std::uint16_t port,
                                           HttpRouter router, std::string* error,
                                           const HttpServerOptions& options = {},
                                           WebSocketRoutes websockets = {});
  // The same with one handler that answers through its responder.
  static std::unique_ptr<HttpServer> start_async(const std::string& bind_address,
                                                 std::uint16_t port, HttpAsyncHandler handler,
                                                 std::string* error,
                                                 const HttpServerOptions& options = {},
                                                 WebSocketRoutes websockets = {});

  // Stops and joins (see stop()).
  ~HttpServer();
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  // The port actually bound.
  std::uint16_t port() const;

  // Stops accepting, closes every HTTP connection (a request whose handler is running
  // finishes first; its answer is dropped), gives open WebSockets up to `grace` to end by
  // themselves (their close handshake), closes the rest and joins the io threads.
  // Idempotent. Returns promptly unless a handler is blocked.
  void stop(std::chrono::milliseconds grace = std::chrono::milliseconds(0));

 private:
  struct Impl;
  explicit HttpServer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace sculpt::net
