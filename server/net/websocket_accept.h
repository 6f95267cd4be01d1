#pragma once
// The HttpServer side of net/websocket.h: turns an upgraded HTTP connection into a
// WebSocket. Internal to net/ (it speaks Beast types); endpoints include websocket.h only.

#include <boost/beast/core/tcp_stream.hpp>
#include <boost/beast/http/message.hpp>
#include <boost/beast/http/string_body.hpp>
#include <memory>

#include "net/websocket.h"

namespace sculpt::net {

class WebSocketConnection;

// Takes over `stream` (a connection whose `request` is a WebSocket upgrade; the caller
// checked it), answers the handshake and, once it is done, calls `handler` with the
// connection on its strand. A failed handshake just closes the stream (logged at debug).
// Call on the stream's strand; returns the connection (kept alive by its own operations),
// for abort_websocket().
std::shared_ptr<WebSocketConnection> accept_websocket(
    boost::beast::tcp_stream stream,
    boost::beast::http::request<boost::beast::http::string_body> request,
    const WebSocketOptions& options, WebSocketHandler handler);

// Closes the socket now, from any thread (HttpServer::stop): pending operations end
// aborted and on_closed runs with kCloseAbnormal.
void abort_websocket(const std::shared_ptr<WebSocketConnection>& connection);

}  // namespace sculpt::net
