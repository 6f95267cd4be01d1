#include "net/server.h"

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <thread>

#include "net/grpc_service.h"
#include "net/http_server.h"
#include "telemetry/log.h"
#include "telemetry/metrics.h"

namespace sculpt::net {

using telemetry::Level;
using telemetry::log;

struct SculptServer::Impl {
  ServeOptions options;
  telemetry::Registry metrics;
  std::unique_ptr<session::SessionRegistry> registry;
  std::unique_ptr<SculptService> service;
  std::unique_ptr<grpc::Server> grpc_server;
  int grpc_port = 0;
  std::unique_ptr<HttpServer> http;
  bool shut_down = false;
};

SculptServer::SculptServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

SculptServer::~SculptServer() { shutdown(); }

std::uint16_t SculptServer::grpc_port() const {
  return static_cast<std::uint16_t>(impl_->grpc_port);
}
std::uint16_t SculptServer::http_port() const { return impl_->http->port(); }

std::unique_ptr<SculptServer> SculptServer::start(const ServeOptions& options, std::string* error) {
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  const auto t0 = std::chrono::steady_clock::now();
  impl->registry = session::SessionRegistry::open(options.registry, &impl->metrics, error);
  if (!impl->registry) return nullptr;
  log(Level::kInfo, "store open",
      {{"data_dir", options.registry.data_dir}, {"sessions", impl->registry->size()},
       {"ms", std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count()}});

  impl->service = std::make_unique<SculptService>(*impl->registry, &impl->metrics);
  grpc::ServerBuilder builder;
  const std::string address = options.bind_address + ":" + std::to_string(options.grpc_port);
  builder.AddListeningPort(address, grpc::InsecureServerCredentials(), &impl->grpc_port);
  builder.RegisterService(impl->service.get());
  // an upload travels in one message: allow it, plus room for the rest of the request
  const std::size_t max_message = options.registry.max_upload_bytes + (std::size_t{1} << 20);
  builder.SetMaxReceiveMessageSize(static_cast<int>(std::min<std::size_t>(max_message, INT32_MAX)));
  builder.SetMaxSendMessageSize(INT32_MAX);
  impl->grpc_server = builder.BuildAndStart();
  if (!impl->grpc_server || impl->grpc_port == 0) {
    if (error) *error = "cannot listen for gRPC on " + address + " (address in use or invalid)";
    impl->registry->shutdown();
    return nullptr;
  }

  HttpRouter router;
  telemetry::Registry* metrics = &impl->metrics;
  router.add("GET", "/metrics", [metrics](const HttpRequest&) {
    HttpResponse r;
    r.content_type = "text/plain; version=0.0.4; charset=utf-8";
    r.body = metrics->render();
    return r;
  });
  session::SessionRegistry* registry = impl->registry.get();
  router.add("GET", "/healthz", [registry](const HttpRequest&) {
    HttpResponse r;
    r.status = registry->accepting() ? 200 : 503;
    r.body = registry->accepting() ? "ok\n" : "shutting down\n";
    return r;
  });
  impl->http = HttpServer::start(options.bind_address, options.http_port, router, error);
  if (!impl->http) {
    impl->grpc_server->Shutdown();
    impl->registry->shutdown();
    return nullptr;
  }
  log(Level::kInfo, "listening",
      {{"grpc", options.bind_address + ":" + std::to_string(impl->grpc_port)},
       {"http", options.bind_address + ":" + std::to_string(impl->http->port())},
       {"tick_hz", options.registry.tick_hz}});
  return std::unique_ptr<SculptServer>(new SculptServer(std::move(impl)));
}

void SculptServer::shutdown() {
  if (!impl_ || impl_->shut_down) return;
  impl_->shut_down = true;
  log(Level::kInfo, "shutting down");
  impl_->registry->shutdown();  // streams end with UNAVAILABLE once their outboxes drain
  // note: give the streams up to 2 s to deliver what is pending and their status; then
  // cancel what is left (a client that stopped reading) and unary calls after 0.5 s more
  const auto streams_deadline = std::chrono::steady_clock::now() + std::chrono::seconds(2);
  while (impl_->service->open_streams() > 0 && std::chrono::steady_clock::now() < streams_deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  log(Level::kInfo, "streams ended", {{"still_open", impl_->service->open_streams()}});
  impl_->grpc_server->Shutdown(std::chrono::system_clock::now() + std::chrono::milliseconds(500));
  impl_->grpc_server->Wait();
  impl_->http->stop();
  log(Level::kInfo, "stopped");
}

}  // namespace sculpt::net
