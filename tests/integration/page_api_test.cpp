// What the page needs of the server beyond Join (docs/server.md, "The HTTP API"; docs/web.md):
// GET /api/export (the mesh files behind the page's download buttons, with the access rules of
// the gRPC Export), GET /api/limits (what the base menu may offer), and the presence the people
// list draws (a cursor's brush, the tool of an open stroke, a rename, the viewers).

#include <cstring>

#include "integration/support.h"
#include "integration/ws_participant.h"

namespace sculpt::integration {
namespace {

class PageApi : public ServerTest {};

// the JSON text of a .glb (its first chunk)
std::string glb_json(const std::string& glb) {
  if (glb.size() < 20 || glb.compare(0, 4, "glTF") != 0) return {};
  std::uint32_t len = 0;
  std::memcpy(&len, glb.data() + 12, 4);
  return glb.substr(20, len);
}

bool has_header(const std::string& headers, const std::string& line) {
  return headers.find(line) != std::string::npos;
}

TEST_F(PageApi, ExportOverHttpFollowsTheAccessRules) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  const v1::SessionInfo created = create_session("icosphere:3");
  const std::string id = created.session_id();
  Participant a(*client_, id, "ada", 1);
  ASSERT_TRUE(a.wait_ready());
  ASSERT_TRUE(send_all(a, stroke(test_brush(), arc_dabs(30, 0.3, 0.0, 1.5))));
  const v1::SessionInfo info = get_session(id);
  ASSERT_GT(info.faces(), 1280u) << "the stroke refined the sphere";
  const int port = server_->http_port();
  const std::string path = "/api/export?session=" + id + "&format=";

  // either key opens it; the files count the session's faces
  const HttpResponse glb =
      http_request(port, "GET", path + "glb", "", {"x-sculpt-key: " + created.viewer_key()});
  ASSERT_EQ(glb.status, 200) << glb.body;
  EXPECT_TRUE(has_header(glb.headers, "model/gltf-binary")) << glb.headers;
  EXPECT_TRUE(has_header(glb.headers, "x-sculpt-seq: " + std::to_string(info.seq())))
      << glb.headers;
  const std::string json = glb_json(glb.body);
  ASSERT_FALSE(json.empty()) << "not a .glb";
  EXPECT_NE(json.find("\"count\":" + std::to_string(3 * info.faces()) + ",\"type\":\"SCALAR\""),
            std::string::npos)
      << "the index accessor counts 3 per face of the session: " << json;
  const HttpResponse obj =
      http_request(port, "GET", path + "obj", "", {"x-sculpt-key: " + created.editor_key()});
  ASSERT_EQ(obj.status, 200) << obj.body;
  EXPECT_EQ(obj_face_count(obj.body), info.faces());
  const HttpResponse ply =
      http_request(port, "GET", path + "ply", "", {"x-sculpt-key: " + created.viewer_key()});
  ASSERT_EQ(ply.status, 200) << ply.body;
  EXPECT_EQ(parse_ply(ply.body).faces, info.faces());
  const HttpResponse drc =
      http_request(port, "GET", path + "drc", "", {"x-sculpt-key: " + created.viewer_key()});
  ASSERT_EQ(drc.status, 200) << drc.body;
  EXPECT_EQ(drc.body.rfind("DRACO", 0), 0u);

  // refusals are the JSON API's, in words
  const HttpResponse no_key = http_get(port, path + "glb");
  EXPECT_EQ(no_key.status, 401) << no_key.body;
  EXPECT_NE(no_key.body.find("UNAUTHENTICATED"), std::string::npos) << no_key.body;
  const HttpResponse wrong =
      http_request(port, "GET", path + "glb", "", {"x-sculpt-key: not-the-key"});
  EXPECT_EQ(wrong.status, 403) << wrong.body;
  const HttpResponse unknown = http_request(port, "GET", "/api/export?session=nope&format=glb", "",
                                            {"x-sculpt-key: " + created.viewer_key()});
  EXPECT_EQ(unknown.status, 404) << unknown.body;
  const HttpResponse format =
      http_request(port, "GET", path + "stl", "", {"x-sculpt-key: " + created.viewer_key()});
  EXPECT_EQ(format.status, 400) << format.body;
  EXPECT_NE(format.body.find("obj, ply, drc or glb"), std::string::npos) << format.body;
  EXPECT_EQ(http_get(port, "/api/export?format=glb").status, 400);
  // the operator's token opens every session
  EXPECT_EQ(http_request(port, "GET", path + "obj", "",
                         {std::string("Authorization: Bearer ") + kOperatorToken})
                .status,
            200);

  // a .glb is not an upload the server reads: the refusal says what to send instead
  v1::CreateSessionRequest up;
  up.set_name("glb");
  up.mutable_base()->mutable_upload()->set_format(v1::UploadedMesh::FORMAT_GLB);
  up.mutable_base()->mutable_upload()->set_data(glb.body);
  const auto refused = client_->create_session(up);
  EXPECT_EQ(refused.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(refused.status.error_message().find("convert it to PLY or OBJ"), std::string::npos)
      << describe(refused.status);
}

TEST_F(PageApi, LimitsFollowTheFlags) {
  std::vector<std::string> args = default_args();
  args.insert(args.end(), {"--max-faces", "100000", "--max-upload-bytes", "1000000"});
  ASSERT_NO_FATAL_FAILURE(start_server(args));
  const HttpResponse r = http_get(server_->http_port(), "/api/limits");
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_NE(r.body.find("\"max_session_faces\":100000"), std::string::npos) << r.body;
  EXPECT_NE(r.body.find("\"max_upload_bytes\":\"1000000\""), std::string::npos) << r.body;
  // 20 * 4^6 = 81,920 faces fit under 100,000; 20 * 4^7 = 327,680 do not
  EXPECT_NE(r.body.find("\"max_icosphere_level\":6"), std::string::npos) << r.body;
  EXPECT_NE(r.body.find("\"primitives\":[\"icosphere\",\"cube\",\"plane\",\"torus\"]"),
            std::string::npos)
      << r.body;
  EXPECT_NE(r.body.find("FORMAT_GLB"), std::string::npos) << r.body;
  // and the level it names can be created, the next one cannot
  EXPECT_TRUE(client_->create_session("six", "icosphere:6").ok());
  EXPECT_EQ(client_->create_session("seven", "icosphere:7").status.error_code(),
            grpc::StatusCode::RESOURCE_EXHAUSTED);
}

TEST_F(PageApi, PresenceCarriesBrushStrokeRenameAndViewers) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  const v1::SessionInfo created = create_session("icosphere:3");
  const std::string id = created.session_id();
  const int port = server_->http_port();
  WsParticipant a(port, id, "ada", 0, {}, created.editor_key());
  WsParticipant b(port, id, "bob", 0, {}, created.editor_key());
  ASSERT_TRUE(a.connected() && b.connected()) << a.error() << b.error();
  ASSERT_TRUE(a.pump_until([&] { return a.joined.has_value(); }, kWait));
  const std::uint32_t a_id = a.joined->participant_id();
  const auto a_in_b = [&]() -> const v1::Participant* {
    if (!b.presence) return nullptr;
    for (const v1::Participant& p : b.presence->participants())
      if (p.participant_id() == a_id) return &p;
    return nullptr;
  };

  // a cursor with its brush; then a rename
  v1::ClientMessage cursor;
  cursor.mutable_cursor()->mutable_position()->set_z(1.0f);
  cursor.mutable_cursor()->set_radius(0.25f);
  cursor.mutable_cursor()->set_tool(v1::BRUSH_TOOL_CLAY);
  ASSERT_TRUE(a.send_message(cursor));
  v1::ClientMessage rename;
  rename.mutable_rename()->set_display_name("ada lovelace");
  ASSERT_TRUE(a.send_message(rename));
  ASSERT_TRUE(b.pump_until(
      [&] {
        const v1::Participant* p = a_in_b();
        return p && p->display_name() == "ada lovelace" && p->brush_radius() == 0.25f;
      },
      kWait))
      << "b never saw a's rename and brush";
  EXPECT_EQ(a_in_b()->brush_tool(), v1::BRUSH_TOOL_CLAY);
  EXPECT_EQ(a_in_b()->stroking_tool(), v1::BRUSH_TOOL_UNSPECIFIED) << "not stroking yet";

  // an open stroke shows its tool; its end clears it
  v1::BrushSettings brush = test_brush();
  brush.set_tool(v1::BRUSH_TOOL_INFLATE);
  v1::StrokeEvent begin;
  *begin.mutable_begin()->mutable_brush() = brush;
  begin.mutable_begin()->set_stroke_id(1);
  ASSERT_TRUE(a.send(begin, 1));
  ASSERT_TRUE(b.pump_until(
      [&] { return a_in_b() && a_in_b()->stroking_tool() == v1::BRUSH_TOOL_INFLATE; }, kWait));
  v1::StrokeEvent end;
  end.mutable_end();
  ASSERT_TRUE(a.send(end, 2));
  ASSERT_TRUE(b.pump_until(
      [&] { return a_in_b() && a_in_b()->stroking_tool() == v1::BRUSH_TOOL_UNSPECIFIED; }, kWait));

  // a viewer is counted, not listed; leaving uncounts it
  {
    WsParticipant v(port, id, "vera", 0, {}, created.viewer_key());
    ASSERT_TRUE(v.connected()) << v.error();
    ASSERT_TRUE(b.pump_until([&] { return b.presence && b.presence->viewers() == 1; }, kWait));
    EXPECT_EQ(b.presence->participants_size(), 2);
  }
  ASSERT_TRUE(b.pump_until([&] { return b.presence && b.presence->viewers() == 0; }, kWait));

  // bad renames and cursors are refused and change nothing
  rename.mutable_rename()->set_display_name("");
  rename.set_client_seq(10);
  ASSERT_TRUE(a.send_message(rename));
  cursor.mutable_cursor()->set_radius(-1.0f);
  cursor.set_client_seq(11);
  ASSERT_TRUE(a.send_message(cursor));
  ASSERT_TRUE(a.pump_until([&] { return a.errors.count(10) && a.errors.count(11); }, kWait));
  EXPECT_NE(a.errors[10].message().find("display name must be 1..64 bytes"), std::string::npos)
      << a.errors[10].message();
  EXPECT_NE(a.errors[11].message().find("cursor radius"), std::string::npos)
      << a.errors[11].message();
  EXPECT_EQ(a_in_b()->display_name(), "ada lovelace");
}

TEST_F(PageApi, AWebSocketThatAsksForKeepalivesGetsThemWhileIdle) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  const v1::SessionInfo created = create_session("icosphere:2");
  const int port = server_->http_port();
  // note: the page's stall detection rests on this: silence means the server stopped
  WsParticipant asks(port, created.session_id(), "ada", 0, {}, created.editor_key(), 300);
  WsParticipant quiet(port, created.session_id(), "bob", 0, {}, created.editor_key());
  ASSERT_TRUE(asks.connected() && quiet.connected()) << asks.error() << quiet.error();
  ASSERT_TRUE(asks.pump_until([&] { return asks.keepalives >= 4; }, kWait))
      << "keepalives: " << asks.keepalives;
  (void)quiet.pump_until([] { return false; }, milliseconds(100));  // what came meanwhile
  EXPECT_EQ(quiet.keepalives, 0) << "no keepalive_ms: only --keepalive-seconds (20 s)";
  // a request below the floor is raised to 250 ms, not honoured as 1 ms
  WsParticipant eager(port, created.session_id(), "cy", 0, {}, created.editor_key(), 1);
  ASSERT_TRUE(eager.connected()) << eager.error();
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_TRUE(eager.pump_until([&] { return eager.keepalives >= 3; }, kWait));
  EXPECT_GE(std::chrono::steady_clock::now() - t0, milliseconds(500))
      << "three keepalives came faster than the 250 ms floor allows";
}

}  // namespace
}  // namespace sculpt::integration
