#pragma once
// The HttpServer side of net/websocket.h: turns an upgraded HTTP connection, plain or TLS,
// into a WebSocket. Internal to net/ (it speaks Beast types); endpoints include websocket.h
// only.

#include <boost/beast/core/tcp_stream.hpp>
#include <boost/beast/http/message.hpp>
#include <boost/beast/http/string_body.hpp>
#include <boost/beast/ssl/ssl_stream.hpp>
#include <memory>

#include "net/websocket.h"

namespace sculpt::net {

// The two transports of both HttpServer and its WebSockets: one code path, templated on these.
using PlainStream = boost::beast::tcp_stream;
using TlsStream = boost::beast::ssl_stream<boost::beast::tcp_stream>;

// A WebSocket as the HttpServer holds it (to end it at stop()).
class WebSocketConnection : public WebSocket {
 public:
  // Closes the socket now, from any thread: pending operations end aborted and on_closed
  // runs with kCloseAbnormal.
  virtual void abort() = 0;
};

// Takes over `stream` (a connection whose `request` is a WebSocket upgrade; the caller
// checked it; a TLS stream has done its handshake), answers the handshake and, once it is
// done, calls `handler` with the connection on its strand. A failed handshake just closes
// the stream (logged at debug). Call on the stream's strand; returns the connection (kept
// alive by its own operations), for abort_websocket().
std::shared_ptr<WebSocketConnection> accept_websocket(
    PlainStream stream, boost::beast::http::request<boost::beast::http::string_body> request,
    const WebSocketOptions& options, WebSocketHandler handler);
std::shared_ptr<WebSocketConnection> accept_websocket(
    TlsStream stream, boost::beast::http::request<boost::beast::http::string_body> request,
    const WebSocketOptions& options, WebSocketHandler handler);

// connection->abort() (HttpServer::stop); null is ignored.
void abort_websocket(const std::shared_ptr<WebSocketConnection>& connection);

}  // namespace sculpt::net
