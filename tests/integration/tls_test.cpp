// TLS on both ports (serve --tls-cert FILE --tls-key FILE): a self-signed certificate made
// with the `openssl` binary at test time (CN localhost, SAN localhost and 127.0.0.1), the
// suite's join/stroke/export case over gRPC with TLS against the offline replay, a plaintext
// client refused, HTTPS GET /healthz and a WSS handshake (OpenSSL directly), the clients'
// --tls/--ca, and start-up failures for bad files.

#include <arpa/inet.h>
#include <netinet/in.h>
#include <openssl/err.h>
#include <openssl/ssl.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "integration/support.h"

namespace sculpt::integration {
namespace {

namespace fs = std::filesystem;

// A self-signed certificate for localhost / 127.0.0.1 and its key, in `dir`.
struct Certificate {
  std::string cert, key;
};

::testing::AssertionResult make_certificate(const std::string& dir, const std::string& name,
                                            Certificate* out) {
  out->cert = dir + "/" + name + ".crt";
  out->key = dir + "/" + name + ".key";
  const ProcessResult r = run_process(
      {"/usr/bin/openssl", "req", "-x509", "-newkey", "ec", "-pkeyopt",
       "ec_paramgen_curve:prime256v1", "-nodes", "-days", "2", "-subj", "/CN=localhost", "-addext",
       "subjectAltName=DNS:localhost,IP:127.0.0.1", "-keyout", out->key, "-out", out->cert},
      milliseconds(30000));
  if (!r.status.exited || r.status.code != 0)
    return ::testing::AssertionFailure() << "openssl req: " << r.status.describe() << "\n" << r.err;
  return ::testing::AssertionSuccess();
}

// What a TLS client on a raw socket got: the handshake's verdict and the bytes read.
struct TlsExchange {
  bool handshake = false;
  std::string error;
  std::string received;
};

// Connects to 127.0.0.1:port with TLS, verifying the server against `ca_file` for the name
// "localhost", sends `request` and reads until the peer closes, `until` appears, or 5 s pass.
TlsExchange tls_exchange(int port, const std::string& ca_file, const std::string& request,
                         const std::string& until = {}) {
  TlsExchange x;
  SSL_CTX* ctx = SSL_CTX_new(TLS_client_method());
  SSL_CTX_set_verify(ctx, SSL_VERIFY_PEER, nullptr);
  if (SSL_CTX_load_verify_locations(ctx, ca_file.c_str(), nullptr) != 1) {
    x.error = "cannot load " + ca_file;
    SSL_CTX_free(ctx);
    return x;
  }
  const int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<std::uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  timeval tv{5, 0};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
  setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof(tv));
  SSL* ssl = SSL_new(ctx);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0) {
    SSL_set_fd(ssl, fd);
    SSL_set_tlsext_host_name(ssl, "localhost");
    SSL_set1_host(ssl, "localhost");
    if (SSL_connect(ssl) == 1) {
      x.handshake = true;
      SSL_write(ssl, request.data(), static_cast<int>(request.size()));
      const auto deadline = Clock::now() + milliseconds(5000);
      char buf[4096];
      while (Clock::now() < deadline &&
             (until.empty() || x.received.find(until) == std::string::npos)) {
        const int n = SSL_read(ssl, buf, sizeof(buf));
        if (n <= 0) break;
        x.received.append(buf, static_cast<std::size_t>(n));
      }
    } else {
      char text[256];
      ERR_error_string_n(ERR_get_error(), text, sizeof(text));
      x.error = text;
    }
  } else {
    x.error = "connect failed";
  }
  SSL_free(ssl);
  close(fd);
  SSL_CTX_free(ctx);
  return x;
}

class Tls : public ServerTest {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("sculpt-tls-" + std::to_string(getpid()) + "-" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
    ASSERT_TRUE(make_certificate(dir_.string(), "server", &cert_));
  }
  void TearDown() override {
    ServerTest::TearDown();
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  // The server with TLS on both ports, and a client that trusts its certificate.
  void start_tls_server() {
    auto args = access_args();
    const auto defaults = default_args();
    args.insert(args.end(), defaults.begin(), defaults.end());
    args.insert(args.end(), {"--tls-cert", cert_.cert, "--tls-key", cert_.key});
    ServerOptions options;
    options.extra_args = args;
    server_ = std::make_unique<ServerProcess>(options);
    std::string error;
    ASSERT_TRUE(server_->start(&error)) << error;
    client::ChannelOptions tls;
    tls.tls = true;
    tls.ca_file = cert_.cert;
    ASSERT_EQ(client::check_channel_options(tls), "");
    // note: the certificate names localhost, so that is the name the client asks for
    client_ = std::make_unique<client::SessionClient>(
        client::SessionClient::connect("localhost:" + std::to_string(server_->grpc_port()), tls));
    ASSERT_TRUE(client_->wait_connected(milliseconds(10000)));
  }

  fs::path dir_;
  Certificate cert_;
};

TEST_F(Tls, JoinStrokeAndExportOverTlsMatchTheOfflineReplay) {
  ASSERT_NO_FATAL_FAILURE(start_tls_server());
  EXPECT_TRUE(server_->wait_for_log({{"msg", "listening"}, {"tls", "on"}}, milliseconds(1000)))
      << "the start-up line says tls=on";
  const std::string id = create_session("icosphere:2", "tls").session_id();
  Participant p(*client_, id, "ada", 1);
  ASSERT_TRUE(p.wait_ready());
  const auto events = stroke(test_brush(), arc_dabs(24, 0.2, 0.0, 2.0));
  ASSERT_TRUE(send_all(p, events));
  EXPECT_TRUE(p.errors.empty());
  ASSERT_TRUE(p.wait_replica_seq(events.size()));
  const v1::SessionInfo info = get_session(id);
  std::string error;
  const auto expected = replay_fingerprint("icosphere:2", events, dir_.string(), &error);
  ASSERT_TRUE(expected) << error;
  EXPECT_EQ(hex64(info.mesh_fingerprint()), hex64(*expected));
  EXPECT_EQ(p.replica().checksum(), info.mirror_checksum()) << "the replica over TLS matches";
  const auto exported = client_->export_mesh(id, v1::UploadedMesh::FORMAT_PLY);
  ASSERT_TRUE(exported.ok()) << describe(exported.status);
  const PlyInfo ply = parse_ply(exported.value.data());
  ASSERT_TRUE(ply.ok) << ply.error;
  EXPECT_EQ(ply.faces, info.faces());
}

TEST_F(Tls, APlaintextClientCannotTalkToTheTlsPort) {
  ASSERT_NO_FATAL_FAILURE(start_tls_server());
  auto plain = client::SessionClient::connect(server_->grpc_target());
  const auto r = plain.list_sessions(milliseconds(3000));
  EXPECT_FALSE(r.ok());
  EXPECT_TRUE(r.status.error_code() == grpc::StatusCode::UNAVAILABLE ||
              r.status.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED)
      << describe(r.status);
  // nor a TLS client that does not trust the certificate (the system's roots only)
  client::ChannelOptions untrusting;
  untrusting.tls = true;
  auto stranger = client::SessionClient::connect(
      "localhost:" + std::to_string(server_->grpc_port()), untrusting);
  EXPECT_FALSE(stranger.list_sessions(milliseconds(3000)).ok());
  // plain HTTP against the HTTPS port gets no HTTP answer
  EXPECT_EQ(http_get(server_->http_port(), "/healthz", milliseconds(3000)).status, 0);
  // and the server still serves its TLS clients
  EXPECT_FALSE(create_session("icosphere:1", "still served").session_id().empty());
}

TEST_F(Tls, HttpsHealthzAndAWssHandshakeWork) {
  ASSERT_NO_FATAL_FAILURE(start_tls_server());
  const int port = server_->http_port();
  const std::string host = "Host: localhost:" + std::to_string(port) + "\r\n";
  const TlsExchange health =
      tls_exchange(port, cert_.cert, "GET /healthz HTTP/1.0\r\n" + host + "\r\n");
  ASSERT_TRUE(health.handshake) << health.error;
  EXPECT_EQ(health.received.rfind("HTTP/1.0 200", 0), 0u) << health.received;
  EXPECT_NE(health.received.find("\r\n\r\nok\n"), std::string::npos) << health.received;
  // the page's own origin over https is same-origin
  const TlsExchange ws = tls_exchange(
      port, cert_.cert,
      "GET /ws HTTP/1.1\r\n" + host +
          "Upgrade: websocket\r\nConnection: Upgrade\r\n"
          "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n"
          "Origin: https://localhost:" +
          std::to_string(port) + "\r\n\r\n",
      "\r\n\r\n");
  ASSERT_TRUE(ws.handshake) << ws.error;
  EXPECT_EQ(ws.received.rfind("HTTP/1.1 101", 0), 0u) << ws.received;
  EXPECT_NE(ws.received.find("s3pPLMBiTxaQ9kYGzzhZRbK+xOo="), std::string::npos) << ws.received;
}

TEST_F(Tls, TheCliSpeaksTlsWithCa) {
  ASSERT_NO_FATAL_FAILURE(start_tls_server());
  const std::string id = create_session("icosphere:1", "cli").session_id();
  const std::string cli =
      (fs::path(server_binary()).parent_path().parent_path() / "client" / "sculpt-client").string();
  const std::string target = "localhost:" + std::to_string(server_->grpc_port());
  const ProcessResult ok = run_process({cli, "--server", target, "--tls", "--ca", cert_.cert,
                                        "--key", client_->key(id), "info", id});
  EXPECT_EQ(ok.status.code, 0) << ok.out << ok.err;
  EXPECT_NE(ok.out.find(id), std::string::npos) << ok.out;
  const ProcessResult missing =
      run_process({cli, "--server", target, "--tls", "--ca", dir_.string() + "/none.pem", "list"});
  EXPECT_EQ(missing.status.code, 2);
  EXPECT_NE(missing.err.find("cannot read --ca"), std::string::npos) << missing.err;
}

TEST_F(Tls, BadCertificateFilesFailStartWithAClearError) {
  Certificate other;
  ASSERT_TRUE(make_certificate(dir_.string(), "other", &other));
  const std::string garbage = dir_.string() + "/garbage.pem";
  std::ofstream(garbage) << "not a certificate\n";
  struct Case {
    std::vector<std::string> flags;
    std::string message;
  };
  const std::vector<Case> cases = {
      {{"--tls-cert", dir_.string() + "/missing.crt", "--tls-key", cert_.key},
       "--tls-cert " + dir_.string() + "/missing.crt: cannot read it"},
      {{"--tls-cert", garbage, "--tls-key", cert_.key}, "no PEM certificate"},
      {{"--tls-cert", cert_.cert, "--tls-key", garbage}, "no unencrypted PEM private key"},
      {{"--tls-cert", cert_.cert, "--tls-key", other.key}, "is not the private key of"},
      {{"--tls-cert", cert_.cert}, "needs both --tls-cert FILE and --tls-key FILE"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.message);
    std::vector<std::string> argv = {server_binary(), "serve",
                                     "--bind",        "127.0.0.1",
                                     "--grpc-port",   "0",
                                     "--http-port",   "0",
                                     "--data-dir",    dir_.string() + "/data"};
    argv.insert(argv.end(), c.flags.begin(), c.flags.end());
    const ProcessResult r = run_process(argv, milliseconds(20000));
    EXPECT_TRUE(r.status.exited) << r.status.describe();
    EXPECT_EQ(r.status.code, 1) << r.err;
    EXPECT_NE(r.err.find(c.message), std::string::npos) << r.err;
    EXPECT_EQ(r.err.find("msg=listening"), std::string::npos) << "it must not listen: " << r.err;
  }
}

}  // namespace
}  // namespace sculpt::integration
