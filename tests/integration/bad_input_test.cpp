// Bad input gets a clear status and changes nothing (docs/server.md, "Errors"): table-driven
// over stroke events, streams and requests.

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <limits>

#include "integration/support.h"

namespace sculpt::integration {
namespace {

class BadInput : public ServerTest {
 protected:
  // the limits the request table relies on
  static std::vector<std::string> limit_args() {
    auto args = default_args();
    args.insert(args.end(), {"--max-upload-bytes", "65536", "--max-faces", "200000"});
    return args;
  }
};

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
constexpr float kInf = std::numeric_limits<float>::infinity();

v1::StrokeEvent begin_with(const std::function<void(v1::BrushSettings&)>& change) {
  v1::BrushSettings b = test_brush();
  change(b);
  return client::make_begin(b);
}

v1::StrokeEvent good_dab() {
  const v1::Vec3 p = sphere_point(0.0, 0.0);
  return client::make_dab(p, p);
}

// A closed tetrahedron as OBJ text.
std::string tetrahedron_obj() {
  return "v 1 1 1\nv -1 -1 1\nv -1 1 -1\nv 1 -1 -1\n"
         "f 1 2 3\nf 1 4 2\nf 1 3 4\nf 2 4 3\n";
}

// A tetrahedron OBJ file on this machine (the server could read it if it took paths).
std::string tetrahedron_file() {
  static const std::string path = [] {
    const std::string p = "/tmp/sculpt-it-tetra-" + std::to_string(getpid()) + ".obj";
    std::ofstream(p) << tetrahedron_obj();
    return p;
  }();
  return path;
}

// --- events -------------------------------------------------------------------------------

struct EventCase {
  const char* name;
  std::vector<v1::StrokeEvent> setup;  // acked before the bad event
  v1::StrokeEvent bad;
  grpc::StatusCode code;
};

std::vector<EventCase> event_cases() {
  const v1::StrokeEvent begin = client::make_begin(test_brush());
  v1::StrokeEvent nan_position = good_dab();
  nan_position.mutable_dab()->mutable_point()->mutable_position()->set_y(kNaN);
  v1::StrokeEvent inf_normal = good_dab();
  inf_normal.mutable_dab()->mutable_point()->mutable_normal()->set_x(kInf);
  v1::StrokeEvent zero_normal = good_dab();
  *zero_normal.mutable_dab()->mutable_point()->mutable_normal() = client::vec3(0, 0, 0);
  v1::StrokeEvent nan_pressure = good_dab();
  nan_pressure.mutable_dab()->set_pressure(kNaN);
  v1::StrokeEvent no_point = good_dab();
  no_point.mutable_dab()->clear_point();
  const v1::StrokeEvent empty_event;  // no oneof set
  using G = grpc::StatusCode;
  return {
      {"nan_position", {begin}, nan_position, G::INVALID_ARGUMENT},
      {"infinite_normal", {begin}, inf_normal, G::INVALID_ARGUMENT},
      {"zero_normal", {begin}, zero_normal, G::INVALID_ARGUMENT},
      {"nan_pressure", {begin}, nan_pressure, G::INVALID_ARGUMENT},
      {"dab_without_point_or_ray", {begin}, no_point, G::INVALID_ARGUMENT},
      {"empty_event", {}, empty_event, G::INVALID_ARGUMENT},
      {"infinite_radius", {}, begin_with([](auto& b) { b.set_radius(kInf); }), G::INVALID_ARGUMENT},
      {"nan_radius", {}, begin_with([](auto& b) { b.set_radius(kNaN); }), G::INVALID_ARGUMENT},
      {"radius_0", {}, begin_with([](auto& b) { b.set_radius(0); }), G::INVALID_ARGUMENT},
      {"radius_negative", {}, begin_with([](auto& b) { b.set_radius(-1); }), G::INVALID_ARGUMENT},
      {"radius_1e9", {}, begin_with([](auto& b) { b.set_radius(1e9f); }), G::INVALID_ARGUMENT},
      {"unknown_tool_99",
       {},
       begin_with([](auto& b) { b.set_tool(static_cast<v1::BrushTool>(99)); }),
       G::INVALID_ARGUMENT},
      {"unspecified_tool",
       {},
       begin_with([](auto& b) { b.set_tool(v1::BRUSH_TOOL_UNSPECIFIED); }),
       G::INVALID_ARGUMENT},
      {"unknown_detail_mode_99",
       {},
       begin_with([](auto& b) { b.set_detail_mode(static_cast<v1::DetailMode>(99)); }),
       G::INVALID_ARGUMENT},
      {"detail_size_0", {}, begin_with([](auto& b) { b.set_detail_size(0); }), G::INVALID_ARGUMENT},
      {"nan_strength", {}, begin_with([](auto& b) { b.set_strength(kNaN); }), G::INVALID_ARGUMENT},
      {"dab_before_begin", {}, good_dab(), G::FAILED_PRECONDITION},
      {"end_without_begin", {}, client::make_end(), G::FAILED_PRECONDITION},
      {"double_begin", {begin}, begin, G::FAILED_PRECONDITION},
      {"undo_with_nothing", {}, client::make_undo(), G::FAILED_PRECONDITION},
      {"redo_with_nothing", {}, client::make_redo(), G::FAILED_PRECONDITION},
      {"undo_inside_stroke", {begin, good_dab()}, client::make_undo(), G::FAILED_PRECONDITION},
  };
}

TEST_F(BadInput, RefusedEventsGetTheirCodeAndChangeNothing) {
  ASSERT_NO_FATAL_FAILURE(start_server(limit_args()));
  for (const EventCase& c : event_cases()) {
    SCOPED_TRACE(c.name);
    // note: a fresh session per case, so "nothing to undo" and "no open stroke" hold
    const std::string id = create_session("icosphere:2", c.name).session_id();
    Participant p(*client_, id, "tester", 1);
    ASSERT_TRUE(p.wait_ready());
    ASSERT_TRUE(send_all(p, c.setup));
    ASSERT_TRUE(p.errors.empty()) << "setup refused: " << p.errors.begin()->second.message();
    const v1::SessionInfo before = get_session(id);
    const std::uint64_t cs = p.send(c.bad);
    ASSERT_NE(cs, 0u);
    ASSERT_TRUE(p.wait_answered(cs)) << "no answer to the bad event";
    EXPECT_EQ(p.acks.count(cs), 0u) << "the bad event was acked with seq " << p.acks[cs];
    const auto e = p.errors.find(cs);
    ASSERT_NE(e, p.errors.end());
    EXPECT_EQ(e->second.code(), static_cast<int>(c.code))
        << "EventError " << e->second.code() << " \"" << e->second.message() << "\", expected "
        << client::status_code_name(c.code);
    EXPECT_EQ(e->second.client_seq(), cs);
    EXPECT_FALSE(e->second.message().empty());
    const v1::SessionInfo after = get_session(id);
    EXPECT_EQ(after.seq(), before.seq()) << "a refused event advanced seq";
    EXPECT_EQ(hex64(after.mesh_fingerprint()), hex64(before.mesh_fingerprint()));
    // the stream survives a refused event: a good one is still acked
    // (every setup that begins a stroke leaves it open)
    bool open = false;
    for (const auto& s : c.setup) open = open || s.has_begin();
    const std::uint64_t ok = p.send(open ? good_dab() : client::make_begin(test_brush()));
    ASSERT_TRUE(p.wait_answered(ok));
    EXPECT_EQ(p.acks.count(ok), 1u) << "a good event after the refused one: "
                                    << (p.errors.count(ok) ? p.errors[ok].message() : "");
  }
}

TEST_F(BadInput, RateLimitRefusesAFloodWithResourceExhausted) {
  ASSERT_NO_FATAL_FAILURE(start_server({"--max-events-per-second", "20"}));
  const std::string id = create_session("icosphere:2").session_id();
  Participant p(*client_, id, "flood", 1);
  ASSERT_TRUE(p.wait_ready());
  const auto t0 = Clock::now();
  p.send(client::make_begin(test_brush()));
  for (const v1::StrokeEvent& d : arc_dabs(100, 0.0, 0.0, 3.0)) ASSERT_NE(p.send(d), 0u);
  const double send_s = std::chrono::duration<double>(Clock::now() - t0).count();
  ASSERT_TRUE(p.wait_all_answered());
  std::size_t exhausted = 0;
  for (const auto& [cs, e] : p.errors) {
    if (e.code() == static_cast<int>(grpc::StatusCode::RESOURCE_EXHAUSTED)) {
      ++exhausted;
    } else {
      ADD_FAILURE() << "event " << cs << ": code " << e.code() << " " << e.message();
    }
  }
  std::cerr << "[ info ] flood of 101 events in " << send_s << " s: " << p.acks.size() << " acked, "
            << exhausted << " RESOURCE_EXHAUSTED\n";
  EXPECT_GT(exhausted, 0u);
  EXPECT_EQ(p.acks.size() + p.errors.size(), 101u) << "every event is answered";
  // burst of 20 plus 20 per second of sending, with slack for timing
  EXPECT_LE(static_cast<double>(p.acks.size()), 20 + 20 * send_s + 5);
  EXPECT_GE(p.acks.size(), 20u) << "the burst must get through";
  EXPECT_EQ(get_session(id).seq(), p.acks.size()) << "refused events must not advance seq";
  // the bucket refills
  std::this_thread::sleep_for(milliseconds(1500));
  const std::uint64_t later = p.send(good_dab());
  ASSERT_TRUE(p.wait_answered(later));
  EXPECT_EQ(p.acks.count(later), 1u) << "after a pause the rate limit admits events again";
}

// --- streams ------------------------------------------------------------------------------

TEST_F(BadInput, BadStreamsEndWithTheirCode) {
  ASSERT_NO_FATAL_FAILURE(start_server(limit_args()));
  const std::string id = create_session("icosphere:2").session_id();
  const auto expect_ends = [&](client::detail::StreamBase& s, grpc::StatusCode code,
                               const char* what) {
    ASSERT_TRUE(s.wait_ended(kWait)) << what << ": the stream did not end";
    // drain: a refused stream must not have been given a snapshot
    while (auto m = s.next(milliseconds(0))) {
      EXPECT_FALSE(m->has_snapshot() || m->has_joined()) << what << ": got a " << m->DebugString();
    }
    EXPECT_EQ(s.status()->error_code(), code) << what << ": " << describe(*s.status());
  };
  {
    auto s = client_->open_join(test_stream_options());
    s->send_event(client::make_begin(test_brush()), 1);
    expect_ends(*s, grpc::StatusCode::INVALID_ARGUMENT, "event before Hello");
  }
  {
    auto s = client_->open_join(test_stream_options());
    s->send_cursor(client::vec3(0, 0, 1));
    expect_ends(*s, grpc::StatusCode::INVALID_ARGUMENT, "cursor before Hello");
  }
  {
    auto s = client_->open_join(test_stream_options());
    s->send(v1::ClientMessage());
    expect_ends(*s, grpc::StatusCode::INVALID_ARGUMENT, "empty first message");
  }
  for (const auto& [name, what] : {std::pair{std::string(), "empty display name"},
                                   std::pair{std::string(65, 'x'), "65-byte display name"}}) {
    v1::Hello hello;
    hello.set_session_id(id);
    hello.set_display_name(name);
    auto s = client_->join(hello, test_stream_options());
    expect_ends(*s, grpc::StatusCode::INVALID_ARGUMENT, what);
  }
  {
    v1::Hello hello;
    hello.set_session_id("no-such-session");
    hello.set_display_name("x");
    auto s = client_->join(hello, test_stream_options());
    expect_ends(*s, grpc::StatusCode::NOT_FOUND, "Join of an unknown session");
  }
  {
    v1::WatchRequest wr;
    wr.set_session_id("no-such-session");
    auto s = client_->watch(wr, test_stream_options());
    expect_ends(*s, grpc::StatusCode::NOT_FOUND, "Watch of an unknown session");
  }
  // a 64-byte name is fine (the boundary)
  {
    Participant p(*client_, id, std::string(64, 'y'), 1);
    EXPECT_TRUE(p.wait_ready()) << "a 64-byte display name must be accepted";
  }
  // nothing of the above is a participant
  EXPECT_TRUE(Participant(*client_, id, "probe", 1).wait_ready());
  const auto info = client_->get_session(id);
  EXPECT_EQ(info.value.seq(), 0u);
  auto unknown = client_->get_session("no-such-session");
  EXPECT_EQ(unknown.status.error_code(), grpc::StatusCode::NOT_FOUND) << describe(unknown.status);
  auto unknown_export = client_->export_mesh("no-such-session", v1::UploadedMesh::FORMAT_PLY);
  EXPECT_EQ(unknown_export.status.error_code(), grpc::StatusCode::NOT_FOUND)
      << describe(unknown_export.status);
  for (const auto format :
       {v1::UploadedMesh::FORMAT_UNSPECIFIED, static_cast<v1::UploadedMesh::Format>(99)}) {
    auto r = client_->export_mesh(id, format);
    EXPECT_EQ(r.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT)
        << "Export format " << static_cast<int>(format) << ": " << describe(r.status);
  }
}

// --- requests -----------------------------------------------------------------------------

struct CreateCase {
  const char* name;
  v1::CreateSessionRequest request;
  grpc::StatusCode code;
};

v1::CreateSessionRequest primitive_request(const std::string& name, const std::string& spec) {
  v1::CreateSessionRequest r;
  r.set_name(name);
  r.mutable_base()->set_primitive(spec);
  return r;
}

v1::CreateSessionRequest upload_request(v1::UploadedMesh::Format format, const std::string& data) {
  v1::CreateSessionRequest r;
  r.set_name("upload");
  r.mutable_base()->mutable_upload()->set_format(format);
  r.mutable_base()->mutable_upload()->set_data(data);
  return r;
}

std::vector<CreateCase> create_cases() {
  using G = grpc::StatusCode;
  using F = v1::UploadedMesh;
  std::string big_obj = tetrahedron_obj();
  while (big_obj.size() <= 70000) big_obj += "# padding to exceed --max-upload-bytes 65536\n";
  v1::CreateSessionRequest no_base;
  no_base.set_name("no base");
  return {
      {"empty_name", primitive_request("", "icosphere:2"), G::INVALID_ARGUMENT},
      {"name_257_bytes", primitive_request(std::string(257, 'n'), "icosphere:2"),
       G::INVALID_ARGUMENT},
      {"no_base", no_base, G::INVALID_ARGUMENT},
      {"empty_primitive", primitive_request("p", ""), G::INVALID_ARGUMENT},
      {"unknown_primitive", primitive_request("p", "dodecahedron"), G::INVALID_ARGUMENT},
      {"icosphere_99", primitive_request("p", "icosphere:99"), G::INVALID_ARGUMENT},
      {"icosphere_bad_offset", primitive_request("p", "icosphere:2@1,2"), G::INVALID_ARGUMENT},
      // note: a mesh file the server could read; a spec from the network is never a path
      {"primitive_is_a_path", primitive_request("p", tetrahedron_file()), G::INVALID_ARGUMENT},
      {"base_above_max_faces", primitive_request("p", "icosphere:7"), G::RESOURCE_EXHAUSTED},
      {"malformed_obj", upload_request(F::FORMAT_OBJ, "this is not an obj\nf 1 2 3\n"),
       G::INVALID_ARGUMENT},
      {"obj_index_out_of_range", upload_request(F::FORMAT_OBJ, "v 0 0 0\nv 1 0 0\nf 1 2 3\n"),
       G::INVALID_ARGUMENT},
      {"empty_obj", upload_request(F::FORMAT_OBJ, ""), G::INVALID_ARGUMENT},
      {"truncated_ply",
       upload_request(F::FORMAT_PLY,
                      "ply\nformat ascii 1.0\nelement vertex 3\n"
                      "property float x\nend_header\n0\n"),
       G::INVALID_ARGUMENT},
      {"garbage_draco", upload_request(F::FORMAT_DRACO, std::string(100, '\x7f')),
       G::INVALID_ARGUMENT},
      {"upload_above_max_upload_bytes", upload_request(F::FORMAT_OBJ, big_obj),
       G::RESOURCE_EXHAUSTED},
      {"unspecified_format", upload_request(F::FORMAT_UNSPECIFIED, tetrahedron_obj()),
       G::INVALID_ARGUMENT},
      {"unknown_format_77", upload_request(static_cast<F::Format>(77), tetrahedron_obj()),
       G::INVALID_ARGUMENT},
  };
}

TEST_F(BadInput, RefusedCreateSessionCreatesNothing) {
  ASSERT_NO_FATAL_FAILURE(start_server(limit_args()));
  create_session("icosphere:1", "existing");
  const auto listed_before = operator_->list_sessions();
  ASSERT_TRUE(listed_before.ok()) << describe(listed_before.status);
  ASSERT_EQ(listed_before.value.sessions_size(), 1);
  for (const CreateCase& c : create_cases()) {
    SCOPED_TRACE(c.name);
    const auto r = client_->create_session(c.request);
    EXPECT_EQ(r.status.error_code(), c.code)
        << describe(r.status) << ", expected " << client::status_code_name(c.code);
    if (r.status.error_code() != grpc::StatusCode::OK) {
      EXPECT_FALSE(r.status.error_message().empty()) << "the status must say what was wrong";
    }
    const auto listed = operator_->list_sessions();
    ASSERT_TRUE(listed.ok());
    EXPECT_EQ(listed.value.sessions_size(), 1) << "a refused CreateSession created a session";
    if (listed.value.sessions_size() != 1) {
      // note: keep the remaining cases independent of this one
      for (const auto& s : listed.value.sessions()) std::cerr << s.DebugString();
    }
  }
  // the boundaries are accepted: a 256-byte name, an uploaded tetrahedron
  const auto long_name =
      client_->create_session(primitive_request(std::string(256, 'n'), "icosphere:1"));
  EXPECT_TRUE(long_name.ok()) << "a 256-byte name: " << describe(long_name.status);
  const auto tetra =
      client_->create_session(upload_request(v1::UploadedMesh::FORMAT_OBJ, tetrahedron_obj()));
  ASSERT_TRUE(tetra.ok()) << "a tetrahedron OBJ: " << describe(tetra.status);
  EXPECT_EQ(tetra.value.faces(), 4u);
  EXPECT_EQ(tetra.value.seq(), 0u);
  std::remove(tetrahedron_file().c_str());
}

}  // namespace
}  // namespace sculpt::integration
