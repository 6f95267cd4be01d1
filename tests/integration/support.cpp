#include "integration/support.h"

#include <arpa/inet.h>
#include <google/protobuf/util/json_util.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

namespace sculpt::integration {

client::StreamOptions test_stream_options() {
  client::StreamOptions o;
  o.deadline = kStreamDeadline;
  return o;
}

std::string describe(const grpc::Status& status) {
  return std::string(client::status_code_name(status.error_code())) + " (" +
         std::to_string(static_cast<int>(status.error_code())) + "): \"" + status.error_message() +
         "\"";
}

std::string hex64(std::uint64_t v) {
  char buf[17];
  std::snprintf(buf, sizeof(buf), "%016llx", static_cast<unsigned long long>(v));
  return buf;
}

// --- strokes --------------------------------------------------------------------------------

v1::Vec3 sphere_point(double lon, double lat) {
  return client::vec3(static_cast<float>(std::cos(lat) * std::cos(lon)),
                      static_cast<float>(std::cos(lat) * std::sin(lon)),
                      static_cast<float>(std::sin(lat)));
}

v1::BrushSettings test_brush() {
  return client::make_brush(v1::BRUSH_TOOL_DRAW, 0.15f, 0.03f, 0.3f);
}

std::vector<v1::StrokeEvent> arc_dabs(int n, double lat, double lon0, double lon1) {
  std::vector<v1::StrokeEvent> out;
  for (int i = 0; i < n; ++i) {
    const double t = n == 1 ? 0.0 : static_cast<double>(i) / (n - 1);
    const v1::Vec3 p = sphere_point(lon0 + t * (lon1 - lon0), lat);
    out.push_back(client::make_dab(p, p));
  }
  return out;
}

// --- replay ---------------------------------------------------------------------------------

bool write_stroke_file(const std::string& path, const std::vector<v1::StrokeEvent>& events,
                       std::string* error) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) {
    if (error) *error = "cannot write " + path;
    return false;
  }
  for (const v1::StrokeEvent& e : events) {
    std::string json;
    const auto status = google::protobuf::util::MessageToJsonString(e, &json);
    if (!status.ok()) {
      if (error) *error = "MessageToJsonString: " + status.ToString();
      return false;
    }
    out << json << "\n";
  }
  out.close();
  if (!out) {
    if (error) *error = "error writing " + path;
    return false;
  }
  return true;
}

std::optional<std::uint64_t> replay_fingerprint(const std::string& base_spec,
                                                const std::vector<v1::StrokeEvent>& events,
                                                const std::string& work_dir, std::string* error,
                                                std::uint64_t checkpoint_every) {
  static int counter = 0;
  const std::string path = work_dir + "/replay-" + std::to_string(++counter) + ".jsonl";
  if (!write_stroke_file(path, events, error)) return std::nullopt;
  std::vector<std::string> argv = {server_binary(), "replay",    "--base",
                                   base_spec,       "--strokes", path};
  if (checkpoint_every > 0) {
    argv.push_back("--checkpoint-every");
    argv.push_back(std::to_string(checkpoint_every));
  }
  const ProcessResult r = run_process(argv, std::chrono::seconds(60));
  if (!r.status.exited || r.status.code != 0) {
    if (error) *error = "sculpt-server replay " + r.status.describe() + ": " + r.err;
    return std::nullopt;
  }
  const std::string key = "\"fingerprint\"";
  const std::size_t k = r.out.find(key);
  const std::size_t q1 = k == std::string::npos ? k : r.out.find('"', k + key.size());
  const std::size_t q2 = q1 == std::string::npos ? q1 : r.out.find('"', q1 + 1);
  if (q2 == std::string::npos) {
    if (error) *error = "no fingerprint in the replay report: " + r.out;
    return std::nullopt;
  }
  return std::strtoull(r.out.substr(q1 + 1, q2 - q1 - 1).c_str(), nullptr, 16);
}

// --- HTTP -----------------------------------------------------------------------------------

HttpResponse http_get(int port, const std::string& path, milliseconds timeout) {
  return http_request(port, "GET", path, {}, {}, timeout);
}

HttpResponse http_request(int port, const std::string& method, const std::string& path,
                          const std::string& body, const std::vector<std::string>& headers,
                          milliseconds timeout) {
  HttpResponse r;
  const auto deadline = Clock::now() + timeout;
  const int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) {
    r.error = std::string("socket: ") + std::strerror(errno);
    return r;
  }
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<std::uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  timeval tv{static_cast<long>(timeout.count() / 1000),
             static_cast<long>((timeout.count() % 1000) * 1000)};
  setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof(tv));
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
    r.error = std::string("connect: ") + std::strerror(errno);
    close(fd);
    return r;
  }
  std::string request = method + " " + path +
                        " HTTP/1.0\r\nHost: 127.0.0.1:" + std::to_string(port) +
                        "\r\nConnection: close\r\n";
  for (const std::string& h : headers) request += h + "\r\n";
  if (!body.empty()) request += "Content-Length: " + std::to_string(body.size()) + "\r\n";
  request += "\r\n" + body;
  if (send(fd, request.data(), request.size(), MSG_NOSIGNAL) !=
      static_cast<ssize_t>(request.size())) {
    r.error = std::string("send: ") + std::strerror(errno);
    close(fd);
    return r;
  }
  std::string raw;
  char buf[8192];
  for (;;) {
    const auto left = std::chrono::duration_cast<milliseconds>(deadline - Clock::now()).count();
    if (left <= 0) {
      r.error = "timed out reading the response";
      break;
    }
    pollfd p{fd, POLLIN, 0};
    const int pr = poll(&p, 1, static_cast<int>(left));
    if (pr < 0 && errno == EINTR) continue;
    if (pr <= 0) {
      r.error = "timed out reading the response";
      break;
    }
    const ssize_t n = recv(fd, buf, sizeof(buf), 0);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;
    raw.append(buf, static_cast<std::size_t>(n));
  }
  close(fd);
  const std::size_t end = raw.find("\r\n\r\n");
  if (end == std::string::npos) {
    if (r.error.empty()) r.error = "no header end in " + std::to_string(raw.size()) + " bytes";
    return r;
  }
  r.headers = raw.substr(0, end);
  r.body = raw.substr(end + 4);
  // status line: HTTP/1.x CODE REASON
  const std::size_t sp = r.headers.find(' ');
  if (sp != std::string::npos) r.status = std::atoi(r.headers.c_str() + sp + 1);
  return r;
}

std::optional<double> metric_sum(const std::string& text, const std::string& name) {
  std::istringstream in(text);
  std::string line;
  std::optional<double> sum;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    if (line.compare(0, name.size(), name) != 0) continue;
    const char after = line.size() > name.size() ? line[name.size()] : '\0';
    if (after != '{' && after != ' ') continue;
    std::size_t value_at = line.find(' ', line[name.size()] == '{' ? line.find('}') : name.size());
    if (value_at == std::string::npos) continue;
    const double v = std::strtod(line.c_str() + value_at + 1, nullptr);
    sum = sum.value_or(0.0) + v;
  }
  return sum;
}

std::string metric_lines_containing(const std::string& text, const std::string& fragment) {
  std::istringstream in(text);
  std::string line, out;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    const std::string name = line.substr(0, line.find_first_of("{ "));
    if (name.find(fragment) != std::string::npos) out += line + "\n";
  }
  return out;
}

// --- PLY ------------------------------------------------------------------------------------

namespace {

std::size_t ply_type_size(const std::string& t) {
  if (t == "char" || t == "uchar" || t == "int8" || t == "uint8") return 1;
  if (t == "short" || t == "ushort" || t == "int16" || t == "uint16") return 2;
  if (t == "int" || t == "uint" || t == "float" || t == "int32" || t == "uint32" || t == "float32")
    return 4;
  if (t == "double" || t == "float64") return 8;
  return 0;
}

// Reads one binary scalar of type `t` at `p` as a double (host is little endian).
double ply_read(const std::string& t, const unsigned char* p, bool big_endian) {
  unsigned char b[8];
  const std::size_t n = ply_type_size(t);
  for (std::size_t i = 0; i < n; ++i) b[i] = big_endian ? p[n - 1 - i] : p[i];
  if (t == "char" || t == "int8") return static_cast<signed char>(b[0]);
  if (t == "uchar" || t == "uint8") return b[0];
  if (t == "short" || t == "int16") {
    std::int16_t v;
    std::memcpy(&v, b, 2);
    return v;
  }
  if (t == "ushort" || t == "uint16") {
    std::uint16_t v;
    std::memcpy(&v, b, 2);
    return v;
  }
  if (t == "int" || t == "int32") {
    std::int32_t v;
    std::memcpy(&v, b, 4);
    return v;
  }
  if (t == "uint" || t == "uint32") {
    std::uint32_t v;
    std::memcpy(&v, b, 4);
    return v;
  }
  if (t == "float" || t == "float32") {
    float v;
    std::memcpy(&v, b, 4);
    return v;
  }
  double v;
  std::memcpy(&v, b, 8);
  return v;
}

struct PlyProperty {
  bool is_list = false;
  std::string count_type, type, name;
};
struct PlyElement {
  std::string name;
  std::size_t count = 0;
  std::vector<PlyProperty> properties;
};

}  // namespace

PlyInfo parse_ply(const std::string& bytes) {
  PlyInfo info;
  const auto fail = [&](const std::string& why) {
    info.ok = false;
    info.error = why;
    return info;
  };
  const std::size_t header_end = bytes.find("end_header");
  if (bytes.rfind("ply", 0) != 0 || header_end == std::string::npos) return fail("no PLY header");
  std::size_t body = bytes.find('\n', header_end);
  if (body == std::string::npos) return fail("no newline after end_header");
  ++body;
  std::istringstream header(bytes.substr(0, header_end));
  std::string line;
  std::vector<PlyElement> elements;
  while (std::getline(header, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream ls(line);
    std::string word;
    ls >> word;
    if (word == "format") {
      ls >> info.format;
    } else if (word == "element") {
      PlyElement e;
      ls >> e.name >> e.count;
      elements.push_back(e);
    } else if (word == "property") {
      if (elements.empty()) return fail("property before element");
      PlyProperty p;
      std::string t;
      ls >> t;
      if (t == "list") {
        p.is_list = true;
        ls >> p.count_type >> p.type >> p.name;
      } else {
        p.type = t;
        ls >> p.name;
      }
      if (ply_type_size(p.type) == 0 || (p.is_list && ply_type_size(p.count_type) == 0)) {
        return fail("unknown property type in: " + line);
      }
      elements.back().properties.push_back(p);
    }
  }
  if (info.format != "ascii" && info.format != "binary_little_endian" &&
      info.format != "binary_big_endian") {
    return fail("unknown format " + info.format);
  }
  const bool ascii = info.format == "ascii";
  const bool big = info.format == "binary_big_endian";
  std::size_t pos = body;
  std::istringstream text(ascii ? bytes.substr(body) : std::string());
  const auto read_value = [&](const std::string& type, double& v) -> bool {
    if (ascii) return static_cast<bool>(text >> v);
    const std::size_t n = ply_type_size(type);
    if (pos + n > bytes.size()) return false;
    v = ply_read(type, reinterpret_cast<const unsigned char*>(bytes.data()) + pos, big);
    pos += n;
    return true;
  };
  for (const PlyElement& e : elements) {
    const bool is_vertex = e.name == "vertex", is_face = e.name == "face";
    if (is_vertex) info.vertices = e.count;
    if (is_face) info.faces = e.count;
    for (std::size_t i = 0; i < e.count; ++i) {
      for (const PlyProperty& p : e.properties) {
        double v = 0;
        if (!p.is_list) {
          if (!read_value(p.type, v)) return fail("truncated in element " + e.name);
          continue;
        }
        double count = 0;
        if (!read_value(p.count_type, count) || count < 0) {
          return fail("truncated list in element " + e.name);
        }
        if (is_face && count != 3) ++info.non_triangles;
        for (int k = 0; k < static_cast<int>(count); ++k) {
          if (!read_value(p.type, v)) return fail("truncated list in element " + e.name);
          if (is_face && (p.name == "vertex_indices" || p.name == "vertex_index") &&
              (v < 0 || v >= static_cast<double>(info.vertices))) {
            return fail("face " + std::to_string(i) + " has index " + std::to_string(v) + " of " +
                        std::to_string(info.vertices) + " vertices");
          }
        }
      }
    }
  }
  if (!ascii && pos != bytes.size()) {
    return fail(std::to_string(bytes.size() - pos) + " bytes after the last element");
  }
  info.ok = true;
  return info;
}

std::size_t obj_face_count(const std::string& text) {
  std::istringstream in(text);
  std::string line;
  std::size_t n = 0;
  while (std::getline(in, line)) {
    if (line.rfind("f ", 0) == 0) ++n;
  }
  return n;
}

// --- Participant ----------------------------------------------------------------------------

Participant::Participant(client::SessionClient& client, const std::string& session_id,
                         const std::string& display_name, std::uint64_t first_client_seq,
                         std::uint64_t resume_after_seq, const client::StreamOptions& options)
    : Participant(client, session_id, display_name, first_client_seq, resume_after_seq,
                  client::Replica(), options) {}

Participant::Participant(client::SessionClient& client, const std::string& session_id,
                         const std::string& display_name, std::uint64_t first_client_seq,
                         std::uint64_t resume_after_seq, client::Replica replica,
                         const client::StreamOptions& options)
    : Participant(
          client,
          [&] {
            v1::Hello hello;
            hello.set_session_id(session_id);
            hello.set_display_name(display_name);
            hello.set_resume_after_seq(resume_after_seq);
            return hello;
          }(),
          first_client_seq, std::move(replica), options) {}

Participant::Participant(client::SessionClient& client, const v1::Hello& hello,
                         std::uint64_t first_client_seq, client::Replica replica,
                         const client::StreamOptions& options)
    : replica_(std::move(replica)), next_client_seq_(first_client_seq) {
  stream_ = client.join(hello, options);
}

std::uint64_t Participant::send(v1::StrokeEvent event) {
  const std::uint64_t seq = next_client_seq_++;
  if (event.has_dab()) event.mutable_dab()->set_client_seq(seq);
  sent_events.push_back(event);
  sent_client_seqs.push_back(seq);
  sent_at_[seq] = Clock::now();
  if (!stream_->send_event(event, seq)) return 0;
  return seq;
}

void Participant::handle(client::Received r) {
  const v1::ServerMessage& m = r.message;
  order.push_back(m.message_case());
  const auto ms_since = [&](std::uint64_t client_seq) -> std::optional<double> {
    const auto it = sent_at_.find(client_seq);
    if (it == sent_at_.end()) return std::nullopt;
    return std::chrono::duration<double, std::milli>(r.received_at - it->second).count();
  };
  switch (m.message_case()) {
    case v1::ServerMessage::kJoined:
      joined = m.joined();
      break;
    case v1::ServerMessage::kSnapshot:
    case v1::ServerMessage::kDelta: {
      std::string error;
      if (!replica_.apply(m, &error)) {
        apply_errors.push_back(error);
        ADD_FAILURE() << "replica refused a " << (m.has_snapshot() ? "snapshot" : "delta") << ": "
                      << error;
      }
      if (m.has_snapshot()) {
        ++snapshots;
      } else {
        ++deltas;
        for (const std::uint64_t d : m.delta().dabs()) {
          delta_dabs.push_back(d);
          if (const auto ms = ms_since(d)) delta_ms.push_back(*ms);
        }
      }
      break;
    }
    case v1::ServerMessage::kAck:
      acks[m.ack().client_seq()] = m.ack().seq();
      max_ack_seq = std::max(max_ack_seq, m.ack().seq());
      if (const auto ms = ms_since(m.ack().client_seq())) ack_ms.push_back(*ms);
      break;
    case v1::ServerMessage::kError:
      errors[m.error().client_seq()] = m.error();
      break;
    case v1::ServerMessage::kPresence:
      presence = m.presence();
      break;
    default:
      break;
  }
}

bool Participant::pump_until(const std::function<bool()>& done, milliseconds timeout) {
  const auto deadline = Clock::now() + timeout;
  for (;;) {
    if (done()) return true;
    const auto left = std::chrono::duration_cast<milliseconds>(deadline - Clock::now());
    if (left.count() <= 0) return false;
    std::optional<client::Received> r = stream_->next_timed(std::min(left, milliseconds(50)));
    if (r) {
      handle(std::move(*r));
    } else if (stream_->ended() && stream_->queued() == 0) {
      return done();
    }
  }
}

void Participant::pump_for(milliseconds duration) {
  pump_until([] { return false; }, duration);
}

bool Participant::wait_ready(milliseconds timeout) {
  return pump_until([&] { return joined.has_value() && (snapshots + deltas) > 0; }, timeout);
}

bool Participant::wait_answered(std::uint64_t client_seq, milliseconds timeout) {
  return pump_until([&] { return acks.count(client_seq) || errors.count(client_seq); }, timeout);
}

bool Participant::wait_all_answered(milliseconds timeout) {
  return pump_until([&] { return answered() >= sent_client_seqs.size(); }, timeout);
}

bool Participant::wait_replica_seq(std::uint64_t seq, milliseconds timeout) {
  return pump_until([&] { return replica_.has_snapshot() && replica_.seq() >= seq; }, timeout);
}

bool send_all(Participant& p, const std::vector<v1::StrokeEvent>& events, std::size_t window,
              milliseconds timeout) {
  for (const v1::StrokeEvent& e : events) {
    if (!p.pump_until([&] { return p.answered() + window > p.sent_client_seqs.size(); }, timeout)) {
      return false;
    }
    if (p.send(e) == 0) return false;
  }
  return p.wait_all_answered(timeout);
}

std::vector<v1::StrokeEvent> stroke(const v1::BrushSettings& brush,
                                    const std::vector<v1::StrokeEvent>& dabs, bool end) {
  std::vector<v1::StrokeEvent> out;
  out.push_back(client::make_begin(brush));
  out.insert(out.end(), dabs.begin(), dabs.end());
  if (end) out.push_back(client::make_end());
  return out;
}

::testing::AssertionResult acks_strictly_increase(const Participant& p) {
  std::uint64_t last = 0;
  for (const std::uint64_t cs : p.sent_client_seqs) {
    const auto it = p.acks.find(cs);
    if (it == p.acks.end()) continue;
    if (it->second <= last) {
      return ::testing::AssertionFailure() << "ack of client_seq " << cs << " has seq "
                                           << it->second << ", not above the previous " << last;
    }
    last = it->second;
  }
  return ::testing::AssertionSuccess();
}

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const std::size_t i = std::min(v.size() - 1, static_cast<std::size_t>(q * (v.size() - 1) + 0.5));
  return v[i];
}

// --- fixture --------------------------------------------------------------------------------

std::vector<std::string> ServerTest::default_args() {
  return {"--max-events-per-second", "100000"};
}

std::vector<std::string> ServerTest::access_args() const {
  const std::string token_file = secrets_.file("admin-token");
  if (!std::filesystem::exists(token_file)) std::ofstream(token_file) << kOperatorToken << "\n";
  std::vector<std::string> args = {"--admin-token-file", token_file, "--max-creates-per-hour", "0"};
  // note: the tests stream strokes faster than a sculptor (a stroke file at 2000 dabs/s),
  // on a shared machine, and under the sanitizers every dab takes ~10x longer: the default
  // engine budget and queue bound would refuse them. The budget's own tests (HostileBudget) name
  // theirs.
  args.insert(args.end(),
              {"--max-engine-ms-per-second", "100000", "--max-queued-events", "100000"});
  return args;
}

void ServerTest::start_server(std::vector<std::string> extra_args) {
  ServerOptions options;
  options.extra_args = access_args();
  options.extra_args.insert(options.extra_args.end(), extra_args.begin(), extra_args.end());
  server_ = std::make_unique<ServerProcess>(options);
  std::string error;
  ASSERT_TRUE(server_->start(&error)) << error;
  connect();
}

ServerProcess* ServerTest::start_extra_server(std::vector<std::string> extra_args) {
  ServerOptions options;
  options.extra_args = access_args();
  options.extra_args.insert(options.extra_args.end(), extra_args.begin(), extra_args.end());
  extra_servers_.push_back(std::make_unique<ServerProcess>(options));
  std::string error;
  const bool ok = extra_servers_.back()->start(&error);
  EXPECT_TRUE(ok) << error;
  return ok ? extra_servers_.back().get() : nullptr;
}

void ServerTest::connect() {
  auto fresh = std::make_unique<client::SessionClient>(
      client::SessionClient::connect(server_->grpc_target()));
  // note: a reconnect (after a restart) keeps the keys of the sessions created before it
  if (client_) fresh->share_credentials(*client_);
  client_ = std::move(fresh);
  ASSERT_TRUE(client_->wait_connected(milliseconds(10000)))
      << "cannot connect to " << server_->grpc_target();
  operator_ = std::make_unique<client::SessionClient>(
      client::SessionClient::connect(server_->grpc_target()));
  operator_->set_operator_token(kOperatorToken);
}

void ServerTest::TearDown() {
  if (!HasFailure()) return;
  if (server_) {
    std::cerr << "--- sculpt-server log (data dir " << server_->data_dir() << ") ---\n"
              << server_->log_text() << "--- end of log ---\n";
  }
  for (const auto& s : extra_servers_) {
    std::cerr << "--- extra sculpt-server log (data dir " << s->data_dir() << ") ---\n"
              << s->log_text() << "--- end of log ---\n";
  }
}

v1::SessionInfo ServerTest::create_session(const std::string& primitive, const std::string& name) {
  auto r = client_->create_session(name, primitive);
  EXPECT_TRUE(r.ok()) << "CreateSession(" << primitive << "): " << describe(r.status);
  return r.value;
}

v1::SessionInfo ServerTest::get_session(const std::string& id) {
  auto r = client_->get_session(id);
  EXPECT_TRUE(r.ok()) << "GetSession(" << id << "): " << describe(r.status);
  return r.value;
}

}  // namespace sculpt::integration
