// The unary commands: create, list, info, export.

#include <google/protobuf/util/json_util.h>

#include <cerrno>
#include <cstring>
#include <ctime>
#include <fstream>
#include <iostream>
#include <sstream>

#include "cli/common.h"

namespace sculpt::cli {

namespace v1 = sculpt::v1;

namespace {

constexpr const char* kCreateUsage =
    "usage: sculpt-client [--server HOST:PORT] create NAME (--primitive SPEC | --mesh FILE)\n"
    "  --primitive SPEC  icosphere:N, cube, plane or torus, optionally @x,y,z\n"
    "  --mesh FILE       upload a mesh: .obj, .ply or .drc (Draco), by extension\n"
    "Prints the new session's id on stdout (and a description on stderr).\n";
constexpr const char* kListUsage =
    "usage: sculpt-client [--server HOST:PORT] list [--json]\n"
    "One line per live session: id, seq, faces, participants, name.\n"
    "  --json  the ListSessionsResponse in the proto3 JSON mapping\n";
constexpr const char* kInfoUsage =
    "usage: sculpt-client [--server HOST:PORT] info ID [--json]\n"
    "The session's name, creation time, seq, faces, participants, mesh fingerprint (as\n"
    "`sculpt-server replay` prints it) and replica checksum, one `key value` per line.\n"
    "  --json  the SessionInfo in the proto3 JSON mapping\n";
constexpr const char* kExportUsage =
    "usage: sculpt-client [--server HOST:PORT] export ID --format ply|obj|draco --out FILE\n"
    "Writes the session's current mesh (as the server holds it) to FILE.\n";

std::string utc_time(std::int64_t ms) {
  const std::time_t t = static_cast<std::time_t>(ms / 1000);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

std::string to_json(const google::protobuf::Message& m) {
  std::string json;
  google::protobuf::util::JsonPrintOptions o;
  o.always_print_primitive_fields = true;
  const auto st = google::protobuf::util::MessageToJsonString(m, &json, o);
  return st.ok() ? json : "{}";
}

bool read_file(const std::string& path, std::string& out, std::string* error) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    *error = path + ": cannot open: " + std::strerror(errno);
    return false;
  }
  std::ostringstream b;
  b << in.rdbuf();
  if (in.bad()) {
    *error = path + ": read error";
    return false;
  }
  out = b.str();
  return true;
}

std::string lower_extension(const std::string& path) {
  const std::size_t dot = path.rfind('.');
  const std::size_t slash = path.rfind('/');
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return {};
  std::string ext = path.substr(dot + 1);
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext;
}

}  // namespace

int cmd_create(const GlobalOptions& g, Args args) {
  std::string error;
  if (!args.parse({"--primitive", "--mesh"}, {"--help"}, &error))
    return usage_error(error, kCreateUsage);
  if (args.has("--help")) {
    std::cout << kCreateUsage;
    return kExitOk;
  }
  if (args.positionals().size() != 1) return usage_error("create wants one NAME", kCreateUsage);
  const auto primitive = args.value("--primitive");
  const auto mesh = args.value("--mesh");
  if (primitive.has_value() == mesh.has_value())
    return usage_error("give exactly one of --primitive and --mesh", kCreateUsage);
  v1::CreateSessionRequest request;
  request.set_name(args.positionals()[0]);
  if (primitive) {
    request.mutable_base()->set_primitive(*primitive);
  } else {
    const std::string ext = lower_extension(*mesh);
    v1::UploadedMesh::Format format = v1::UploadedMesh::FORMAT_UNSPECIFIED;
    if (ext == "obj") format = v1::UploadedMesh::FORMAT_OBJ;
    if (ext == "ply") format = v1::UploadedMesh::FORMAT_PLY;
    if (ext == "drc") format = v1::UploadedMesh::FORMAT_DRACO;
    if (format == v1::UploadedMesh::FORMAT_UNSPECIFIED)
      return fail(kExitBadInput, *mesh + ": unknown mesh format (want .obj, .ply or .drc)");
    v1::UploadedMesh* upload = request.mutable_base()->mutable_upload();
    upload->set_format(format);
    if (!read_file(*mesh, *upload->mutable_data(), &error)) return fail(kExitBadInput, error);
  }
  client::SessionClient c = client::SessionClient::connect(g.server, g.channel);
  const auto r = c.create_session(request, g.timeout);
  if (!r.ok()) return report_status(g, "CreateSession", r.status, c.channel().get());
  std::cout << r.value.session_id() << "\n";
  std::cerr << "created session " << r.value.session_id() << " \"" << r.value.name()
            << "\": " << r.value.faces() << " faces\n";
  return kExitOk;
}

int cmd_list(const GlobalOptions& g, Args args) {
  std::string error;
  if (!args.parse({}, {"--help", "--json"}, &error)) return usage_error(error, kListUsage);
  if (args.has("--help")) {
    std::cout << kListUsage;
    return kExitOk;
  }
  if (!args.positionals().empty()) return usage_error("list takes no arguments", kListUsage);
  client::SessionClient c = client::SessionClient::connect(g.server, g.channel);
  const auto r = c.list_sessions(g.timeout);
  if (!r.ok()) return report_status(g, "ListSessions", r.status, c.channel().get());
  if (args.has("--json")) {
    std::cout << to_json(r.value) << "\n";
    return kExitOk;
  }
  std::printf("%-24s %10s %10s %6s  %s\n", "ID", "SEQ", "FACES", "USERS", "NAME");
  for (const v1::SessionInfo& s : r.value.sessions()) {
    std::printf("%-24s %10llu %10u %6u  %s\n", s.session_id().c_str(),
                static_cast<unsigned long long>(s.seq()), s.faces(), s.participants(),
                s.name().c_str());
  }
  return kExitOk;
}

int cmd_info(const GlobalOptions& g, Args args) {
  std::string error;
  if (!args.parse({}, {"--help", "--json"}, &error)) return usage_error(error, kInfoUsage);
  if (args.has("--help")) {
    std::cout << kInfoUsage;
    return kExitOk;
  }
  if (args.positionals().size() != 1) return usage_error("info wants one session ID", kInfoUsage);
  const std::string& id = args.positionals()[0];
  client::SessionClient c = client::SessionClient::connect(g.server, g.channel);
  const auto r = c.get_session(id, g.timeout);
  if (!r.ok()) return report_status(g, "GetSession " + id, r.status, c.channel().get());
  if (args.has("--json")) {
    std::cout << to_json(r.value) << "\n";
    return kExitOk;
  }
  const v1::SessionInfo& s = r.value;
  std::cout << "id            " << s.session_id() << "\n"
            << "name          " << s.name() << "\n"
            << "created       " << utc_time(s.created_at_ms()) << "\n"
            << "seq           " << s.seq() << "\n"
            << "faces         " << s.faces() << "\n"
            << "participants  " << s.participants() << "\n"
            << "fingerprint   " << hex64(s.mesh_fingerprint()) << "\n"
            << "checksum      " << hex64(s.mirror_checksum()) << "\n";
  return kExitOk;
}

int cmd_export(const GlobalOptions& g, Args args) {
  std::string error;
  if (!args.parse({"--format", "--out"}, {"--help"}, &error))
    return usage_error(error, kExportUsage);
  if (args.has("--help")) {
    std::cout << kExportUsage;
    return kExitOk;
  }
  if (args.positionals().size() != 1)
    return usage_error("export wants one session ID", kExportUsage);
  const auto format_name = args.value("--format");
  const auto out = args.value("--out");
  if (!format_name || !out || out->empty())
    return usage_error("export needs --format and --out", kExportUsage);
  v1::UploadedMesh::Format format = v1::UploadedMesh::FORMAT_UNSPECIFIED;
  if (*format_name == "ply") format = v1::UploadedMesh::FORMAT_PLY;
  if (*format_name == "obj") format = v1::UploadedMesh::FORMAT_OBJ;
  if (*format_name == "draco" || *format_name == "drc") format = v1::UploadedMesh::FORMAT_DRACO;
  if (format == v1::UploadedMesh::FORMAT_UNSPECIFIED)
    return usage_error("--format wants ply, obj or draco, got \"" + *format_name + "\"",
                       kExportUsage);
  const std::string& id = args.positionals()[0];
  client::SessionClient c = client::SessionClient::connect(g.server, g.channel);
  const auto r = c.export_mesh(id, format, g.timeout);
  if (!r.ok()) return report_status(g, "Export " + id, r.status, c.channel().get());
  // note: written to a temporary name first, so a failed write never leaves half a file
  const std::string tmp = *out + ".part";
  {
    std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
    if (!f) return fail(kExitBadInput, *out + ": cannot write: " + std::strerror(errno));
    f.write(r.value.data().data(), static_cast<std::streamsize>(r.value.data().size()));
    f.close();
    if (!f) {
      std::remove(tmp.c_str());
      return fail(kExitRuntime, *out + ": write error");
    }
  }
  if (std::rename(tmp.c_str(), out->c_str()) != 0) {
    const std::string why = std::strerror(errno);
    std::remove(tmp.c_str());
    return fail(kExitRuntime, *out + ": cannot rename " + tmp + ": " + why);
  }
  std::cerr << "wrote " << *out << ": " << r.value.data().size() << " bytes, the mesh at seq "
            << r.value.seq() << "\n";
  return kExitOk;
}

}  // namespace sculpt::cli
