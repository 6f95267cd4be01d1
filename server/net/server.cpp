#include "net/server.h"

#include <google/protobuf/util/json_util.h>
#include <grpcpp/grpcpp.h>

#include <chrono>
#include <filesystem>
#include <thread>

#include "adapter/base_mesh.h"
#include "net/access.h"
#include "net/creation_limit.h"
#include "net/grpc_service.h"
#include "net/http_server.h"
#include "net/routing.h"
#include "net/status.h"
#include "net/tls.h"
#include "net/websocket_join.h"
#include "telemetry/log.h"
#include "telemetry/metrics.h"

namespace sculpt::net {

using telemetry::Level;
using telemetry::log;

namespace {

constexpr const char* kJson = "application/json";
// the WebSocket route of the browser client
constexpr const char* kWebSocketPath = "/ws";

std::string json_escape(std::string_view in) {
  std::string out;
  for (const char c : in) {
    const auto u = static_cast<unsigned char>(c);
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (u < 0x20) {
      static constexpr char kHex[] = "0123456789abcdef";
      out += "\\u00";
      out += kHex[u >> 4];
      out += kHex[u & 15];
    } else {
      out += c;
    }
  }
  return out;
}

HttpResponse json_response(int status, std::string body) {
  HttpResponse r;
  r.status = status;
  r.content_type = kJson;
  r.body = std::move(body);
  r.body += '\n';
  r.headers.emplace_back("Cache-Control", "no-store");
  return r;
}

// {"code": <gRPC code number>, "status": "NOT_FOUND", "message": "..."}
std::string error_body(const grpc::Status& s) {
  const int code = static_cast<int>(s.error_code());
  return "{\"code\":" + std::to_string(code) + ",\"status\":\"" + grpc_code_name(code) +
         "\",\"message\":\"" + json_escape(s.error_message()) + "\"}";
}

// The error's body with the HTTP status of that error (net/status.h).
HttpResponse api_error(const grpc::Status& s) {
  return json_response(http_status(s.error_code()), error_body(s));
}

// The caller's credentials on the JSON API: the operator token of `Authorization: Bearer`.
Credentials http_credentials(const HttpRequest& request) {
  return Credentials{{}, bearer_token(request.header("authorization"))};
}

// The proto3 JSON mapping with the .proto field names, every field printed.
std::string to_json(const google::protobuf::Message& m) {
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  std::string out;
  (void)google::protobuf::util::MessageToJsonString(m, &out, options);
  return out;
}

// GET /api/sessions: ListSessionsResponse as JSON; the operator's (net/access.h).
HttpResponse list_sessions(const session::SessionRegistry& registry, const Access& access,
                           const HttpRequest& request) {
  if (grpc::Status s = access.check_list(http_credentials(request)); !s.ok()) {
    HttpResponse r = api_error(s);
    if (s.error_code() == grpc::StatusCode::UNAUTHENTICATED)
      r.headers.emplace_back("WWW-Authenticate", "Bearer");
    return r;
  }
  v1::ListSessionsResponse response;
  for (const session::SessionSummary& s : registry.list())
    *response.add_sessions() = session::to_session_info(s);
  return json_response(200, to_json(response));
}

// POST /api/sessions: a CreateSessionRequest as JSON -> 201 and its SessionInfo, keys
// included, answered when the registry's creation thread is done; counted against the
// remote address's creation limit.
void create_session(session::SessionRegistry& registry, const Access& access, CreationLimit& limit,
                    const HttpRequest& request, HttpResponder respond) {
  // note: a JSON content type makes a cross-site POST need a CORS preflight, which this
  // server never grants: another site cannot create sessions through a visitor's browser
  const std::string_view type = request.header("content-type");
  if (type.substr(0, type.find(';')) != "application/json") {
    return respond(
        json_response(415, error_body(grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                                                   "the body must be application/json"))));
  }
  v1::CreateSessionRequest create;
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = false;
  const auto parsed = google::protobuf::util::JsonStringToMessage(request.body, &create, options);
  if (!parsed.ok()) {
    return respond(api_error(
        grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                     "the body must be a sculpt.v1.CreateSessionRequest in JSON, e.g. "
                     "{\"name\": \"demo\", \"base\": {\"primitive\": \"icosphere:4\"}}: " +
                         engine::quote_text(
                             std::string_view(parsed.message().data(), parsed.message().size())))));
  }
  const bool limited = !access.unlimited_creation(http_credentials(request));
  if (limited) {
    if (grpc::Status s = limit.take(request.remote_address); !s.ok()) {
      log(Level::kInfo, "create session refused",
          {{"code", "RESOURCE_EXHAUSTED"},
           {"remote", request.remote_address},
           {"error", s.error_message()}});
      return respond(api_error(s));
    }
  }
  // note: off the io thread: a big base takes seconds to build and encode (registry.h)
  registry.create_async(
      std::move(create), [&limit, limited, remote = request.remote_address,
                          respond = std::move(respond)](engine::Status s, v1::SessionInfo info) {
        if (!s) {
          if (limited) limit.give_back(remote);
          log(Level::kInfo, "create session refused",
              {{"code", engine::error_code_name(s.code())}, {"error", s.message()}});
          return respond(api_error(to_grpc(s)));
        }
        respond(json_response(201, to_json(info)));
      });
}

// The export formats of GET /api/export by their `format` parameter: the file's extension.
struct ExportFormat {
  std::string_view name;
  v1::UploadedMesh::Format format;
  std::string_view content_type;
};
constexpr ExportFormat kExportFormats[] = {
    {"obj", v1::UploadedMesh::FORMAT_OBJ, "model/obj"},
    {"ply", v1::UploadedMesh::FORMAT_PLY, "application/octet-stream"},
    {"drc", v1::UploadedMesh::FORMAT_DRACO, "application/octet-stream"},
    {"glb", v1::UploadedMesh::FORMAT_GLB, "model/gltf-binary"},
};

// GET /api/export?session=ID&format=obj|ply|drc|glb with the session's editor or viewer key
// in `x-sculpt-key` (the operator's token in Authorization also opens it): the mesh file, as
// the gRPC Export gives it (glb: codec/glb.h), with its seq in `x-sculpt-seq`. The session
// id is a query parameter so a proxy routes it as it routes /ws?session=ID
// (docs/cluster.md). Refusals are the JSON API's errors: 400 (no session, an unknown
// format), 401/403 (no key, a wrong one), 404, 503 (served elsewhere, shutting down).
void export_session(session::SessionRegistry& registry, const Access& access,
                    const HttpRequest& request, HttpResponder respond) {
  const std::string id = query_param(request.query(), kSessionQueryParam);
  const std::string format_name = query_param(request.query(), "format");
  if (id.empty())
    return respond(api_error(grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                                          "name the session: /api/export?session=ID&format=glb")));
  const ExportFormat* format = nullptr;
  for (const ExportFormat& f : kExportFormats)
    if (f.name == format_name) format = &f;
  if (!format)
    return respond(api_error(grpc::Status(
        grpc::StatusCode::INVALID_ARGUMENT,
        "format must be obj, ply, drc or glb, got " + engine::quote_text(format_name))));
  session::Lookup found = registry.lookup(id);
  if (!found.session) return respond(api_error(lookup_failure(id, found.status)));
  Credentials credentials = http_credentials(request);
  credentials.key = std::string(request.header(kKeyMetadata));
  if (grpc::Status s = access.check(*found.session, credentials, Need::kView); !s.ok())
    return respond(api_error(s));
  found.session->export_mesh(format->format, [format, respond = std::move(respond)](
                                                 engine::Status s, v1::ExportResponse out) {
    if (!s) return respond(api_error(to_grpc(s)));
    HttpResponse r;
    r.content_type = std::string(format->content_type);
    r.body = std::move(*out.mutable_data());
    r.headers.emplace_back("Cache-Control", "no-store");
    r.headers.emplace_back("x-sculpt-seq", std::to_string(out.seq()));
    respond(std::move(r));
  });
}

// GET /api/limits: the ServerLimits of this server (what the page may offer).
HttpResponse server_limits(const session::RegistryOptions& options) {
  v1::ServerLimits limits;
  limits.set_max_upload_bytes(options.max_upload_bytes);
  const std::size_t max_faces = options.session.max_session_faces;
  limits.set_max_session_faces(
      static_cast<std::uint32_t>(std::min<std::size_t>(max_faces, UINT32_MAX)));
  int level = -1;
  while (level < adapter::kMaxBaseIcosphereLevel &&
         (std::size_t{20} << (2 * (level + 1))) <= max_faces)
    ++level;
  limits.set_max_icosphere_level(static_cast<std::uint32_t>(std::max(level, 0)));
  for (const std::string_view name : adapter::kPrimitiveNames)
    limits.add_primitives(std::string(name));
  for (const auto f :
       {v1::UploadedMesh::FORMAT_OBJ, v1::UploadedMesh::FORMAT_PLY, v1::UploadedMesh::FORMAT_DRACO})
    limits.add_upload_formats(f);
  for (const ExportFormat& f : kExportFormats) limits.add_export_formats(f.format);
  return json_response(200, to_json(limits));
}

}  // namespace

struct SculptServer::Impl {
  explicit Impl(const ServeOptions& o)
      : options(o), access(o.access), creation_limit(o.max_creates_per_hour) {}
  ServeOptions options;
  Access access;
  CreationLimit creation_limit;
  telemetry::Registry metrics;
  std::unique_ptr<session::SessionRegistry> registry;
  std::unique_ptr<SculptService> service;
  std::unique_ptr<grpc::Server> grpc_server;
  int grpc_port = 0;
  std::unique_ptr<HttpServer> http;
  std::string replica_id;
  std::shared_ptr<ReplicaName> replica_name = std::make_shared<ReplicaName>();
  bool shut_down = false;
};

SculptServer::SculptServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

SculptServer::~SculptServer() {
  shutdown();
  // note: the registry goes first: a creation still queued answers into listeners that are
  // stopped but not yet destroyed
  if (impl_) impl_->registry.reset();
}

std::uint16_t SculptServer::grpc_port() const {
  return static_cast<std::uint16_t>(impl_->grpc_port);
}
std::uint16_t SculptServer::http_port() const { return impl_->http->port(); }
const std::string& SculptServer::replica_id() const { return impl_->replica_id; }
std::size_t SculptServer::creations_in_flight() const {
  return impl_->registry->creations_in_flight();
}

std::unique_ptr<SculptServer> SculptServer::start(const ServeOptions& options, std::string* error) {
  auto impl = std::make_unique<Impl>(options);
  const bool tls = !options.tls_cert_file.empty() || !options.tls_key_file.empty();
  TlsMaterial tls_material;
  if (tls) {
    if (options.tls_cert_file.empty() || options.tls_key_file.empty()) {
      if (error) *error = "TLS needs both --tls-cert FILE and --tls-key FILE";
      return nullptr;
    }
    if (!load_tls_material(options.tls_cert_file, options.tls_key_file, &tls_material, error))
      return nullptr;
  }
  if (!options.replica_id.empty() && !is_valid_replica_id(options.replica_id)) {
    if (error)
      *error = "the replica id " + engine::quote_text(options.replica_id) + " must be 1.." +
               std::to_string(kMaxReplicaIdBytes) +
               " of A-Z a-z 0-9 _ - (it travels in the x-sculpt-replica header)";
    return nullptr;
  }
  const auto t0 = std::chrono::steady_clock::now();
  impl->registry = session::SessionRegistry::open(options.registry, &impl->metrics, error);
  if (!impl->registry) return nullptr;
  log(Level::kInfo, "store open",
      {{"store", store::SessionStore::redact(options.registry.store)},
       {"sessions", impl->registry->size()},
       {"ms",
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count()}});

  const auto keepalive = std::chrono::duration_cast<std::chrono::milliseconds>(options.keepalive);
  impl->service = std::make_unique<SculptService>(*impl->registry, impl->access,
                                                  impl->creation_limit, &impl->metrics, keepalive);
  grpc::ServerBuilder builder;
  const std::string address = options.bind_address + ":" + std::to_string(options.grpc_port);
  std::shared_ptr<grpc::ServerCredentials> credentials = grpc::InsecureServerCredentials();
  if (tls) {
    grpc::SslServerCredentialsOptions ssl;
    ssl.pem_key_cert_pairs.push_back({tls_material.private_key_pem, tls_material.cert_chain_pem});
    credentials = grpc::SslServerCredentials(ssl);
  }
  builder.AddListeningPort(address, credentials, &impl->grpc_port);
  builder.RegisterService(impl->service.get());
  // an upload travels in one message: allow it, plus room for the rest of the request
  const std::size_t max_message = options.registry.max_upload_bytes + (std::size_t{1} << 20);
  builder.SetMaxReceiveMessageSize(static_cast<int>(std::min<std::size_t>(max_message, INT32_MAX)));
  builder.SetMaxSendMessageSize(INT32_MAX);
  if (keepalive.count() > 0) {
    builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, static_cast<int>(keepalive.count()));
    builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 10'000);
    builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
    builder.AddChannelArgument(GRPC_ARG_HTTP2_MAX_PINGS_WITHOUT_DATA, 0);
  }
  // note: clients ping idle connections (the library every 20 s; docs/client.md): accept a
  // ping a second and never answer one with GOAWAY (gRPC's default policy would, for pings
  // more often than every 5 minutes without data)
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS, 1000);
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MAX_PING_STRIKES, 0);
  std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> interceptors;
  interceptors.push_back(replica_interceptor(impl->replica_name));
  builder.experimental().SetInterceptorCreators(std::move(interceptors));
  impl->grpc_server = builder.BuildAndStart();
  if (!impl->grpc_server || impl->grpc_port == 0) {
    if (error) *error = "cannot listen for gRPC on " + address + " (address in use or invalid)";
    impl->registry->shutdown();
    return nullptr;
  }

  impl->replica_id = options.replica_id.empty()
                         ? default_replica_id(static_cast<std::uint16_t>(impl->grpc_port))
                         : options.replica_id;
  impl->replica_name->set(impl->replica_id);

  // the web page: --web-dir, else ./web/dist when it is there
  std::string web_dir = options.web_dir;
  std::string missing_page;
  std::error_code ec;
  if (!web_dir.empty()) {
    if (!std::filesystem::is_directory(web_dir, ec)) {
      if (error) *error = "--web-dir " + web_dir + " is not a directory";
      impl->grpc_server->Shutdown();
      impl->registry->shutdown();
      return nullptr;
    }
  } else if (std::filesystem::is_directory("web/dist", ec)) {
    web_dir = "web/dist";
  } else {
    missing_page =
        "the web page is not built: run `cd web && npm ci && npm run build` in the source "
        "tree and start the server there, or pass --web-dir DIR\n";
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
    // note: a failing store is not "ok": a proxy's health check takes the server out
    const bool failing = registry->store_failing();
    r.status = registry->accepting() && !failing ? 200 : 503;
    r.body = !registry->accepting() ? "shutting down\n"
             : failing              ? "store failing: sessions refuse events until it works\n"
                                    : "ok\n";
    return r;
  });
  const Access* access = &impl->access;
  CreationLimit* limit = &impl->creation_limit;
  router.add("GET", "/api/sessions", [registry, access](const HttpRequest& request) {
    return list_sessions(*registry, *access, request);
  });
  router.add_async("POST", "/api/sessions",
                   [registry, access, limit](const HttpRequest& request, HttpResponder respond) {
                     create_session(*registry, *access, *limit, request, std::move(respond));
                   });
  router.add_async("GET", "/api/export",
                   [registry, access](const HttpRequest& request, HttpResponder respond) {
                     export_session(*registry, *access, request, std::move(respond));
                   });
  router.add("GET", "/api/limits",
             [limits = server_limits(options.registry)](const HttpRequest&) { return limits; });
  router.set_fallback(StaticFiles(web_dir.empty() ? "web/dist" : web_dir, missing_page));

  HttpServerOptions http_options;
  http_options.io_threads = 2;
  http_options.tls_cert_pem = tls_material.cert_chain_pem;
  http_options.tls_key_pem = tls_material.private_key_pem;
  http_options.websocket.allowed_origins = options.allowed_origins;
  http_options.headers.emplace_back(kReplicaMetadata, impl->replica_id);
  // note: Beast pings after half the idle timeout of silence
  if (keepalive.count() > 0) http_options.websocket.idle_timeout = 2 * keepalive;
  // an uploaded base travels base64 in the JSON body: 4/3 of the upload limit, plus slack
  http_options.max_request_bytes = options.registry.max_upload_bytes / 3 * 4 + (64 << 10);
  WebSocketRoutes websockets;
  websockets[kWebSocketPath] = join_endpoint(*impl->registry, impl->access, &impl->metrics);
  impl->http = HttpServer::start(options.bind_address, options.http_port, router, error,
                                 http_options, std::move(websockets));
  if (!impl->http) {
    impl->grpc_server->Shutdown();
    impl->registry->shutdown();
    return nullptr;
  }
  log(Level::kInfo, "listening",
      {{"grpc", options.bind_address + ":" + std::to_string(impl->grpc_port)},
       {"http", options.bind_address + ":" + std::to_string(impl->http->port())},
       {"web_dir", web_dir.empty() ? std::string("(none)") : web_dir},
       {"tls", tls ? "on" : "off"},
       {"replica", impl->replica_id},
       {"keepalive_s", static_cast<long long>(options.keepalive.count())},
       {"tick_hz", options.registry.tick_hz},
       {"access", impl->access.mode()},
       {"operator", impl->access.has_operator() ? "yes" : "no"},
       {"max_creates_per_hour", options.max_creates_per_hour}});
  return std::unique_ptr<SculptServer>(new SculptServer(std::move(impl)));
}

void SculptServer::shutdown() {
  if (!impl_ || impl_->shut_down) return;
  impl_->shut_down = true;
  log(Level::kInfo, "shutting down");
  impl_->registry->shutdown();  // streams end with UNAVAILABLE once their outboxes drain
  // note: the whole stop stays within 3 s of the signal (the sessions dropped their queued
  // events, so the flush above waits for at most one dab and one append): the streams get
  // 1.5 s to deliver what is pending and their status; then what is left (a client that
  // stopped reading) and unary calls are cancelled after 0.5 s more, the WebSockets 0.5 s after
  const auto streams_deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(1500);
  while (impl_->service->open_streams() > 0 && std::chrono::steady_clock::now() < streams_deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  log(Level::kInfo, "streams ended", {{"still_open", impl_->service->open_streams()}});
  impl_->grpc_server->Shutdown(std::chrono::system_clock::now() + std::chrono::milliseconds(500));
  impl_->grpc_server->Wait();
  // the WebSockets closed themselves alongside (1013) once their outboxes drained; those of
  // clients that stopped reading get 0.5 s more
  impl_->http->stop(std::chrono::milliseconds(500));
  log(Level::kInfo, "stopped");
}

}  // namespace sculpt::net
