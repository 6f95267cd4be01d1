// Export gives the session's mesh as PLY, OBJ and Draco; the PLY parses, has GetSession's
// faces, agrees with a replica, and uploads back into a new session.

#include "integration/support.h"

namespace sculpt::integration {
namespace {

class Export : public ServerTest {};

TEST_F(Export, PlyObjAndDracoOfASculptedSession) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  const std::string id = create_session("icosphere:3").session_id();
  Participant a(*client_, id, "ada", 1);
  ASSERT_TRUE(a.wait_ready());
  ASSERT_TRUE(send_all(a, stroke(test_brush(), arc_dabs(40, 0.3, 0.0, 2.0))));
  const v1::SessionInfo info = get_session(id);
  ASSERT_GT(info.faces(), 1280u);

  const auto ply = client_->export_mesh(id, v1::UploadedMesh::FORMAT_PLY);
  ASSERT_TRUE(ply.ok()) << describe(ply.status);
  EXPECT_EQ(ply.value.seq(), info.seq());
  const PlyInfo parsed = parse_ply(ply.value.data());
  ASSERT_TRUE(parsed.ok) << parsed.error;
  EXPECT_EQ(parsed.faces, info.faces()) << "PLY face count vs GetSession.faces";
  EXPECT_EQ(parsed.non_triangles, 0u);

  // the replica holds the same surface: same faces; welded across chunk borders, the same vertices
  ASSERT_TRUE(a.wait_replica_seq(info.seq()));
  EXPECT_EQ(a.replica().face_count(), info.faces());
  EXPECT_EQ(a.replica().welded_mesh().positions.size() / 3, parsed.vertices)
      << "welded replica points vs exported vertices";

  const auto obj = client_->export_mesh(id, v1::UploadedMesh::FORMAT_OBJ);
  ASSERT_TRUE(obj.ok()) << describe(obj.status);
  EXPECT_EQ(obj_face_count(obj.value.data()), info.faces());
  const auto drc = client_->export_mesh(id, v1::UploadedMesh::FORMAT_DRACO);
  ASSERT_TRUE(drc.ok()) << describe(drc.status);
  EXPECT_EQ(drc.value.data().rfind("DRACO", 0), 0u) << "Draco bytes start with the magic";

  // round trip: the exported PLY is a valid upload with the same faces
  v1::CreateSessionRequest up;
  up.set_name("from export");
  up.mutable_base()->mutable_upload()->set_format(v1::UploadedMesh::FORMAT_PLY);
  up.mutable_base()->mutable_upload()->set_data(ply.value.data());
  const auto created = client_->create_session(up);
  ASSERT_TRUE(created.ok()) << describe(created.status);
  EXPECT_EQ(created.value.faces(), info.faces());
  const auto listed = operator_->list_sessions();
  ASSERT_TRUE(listed.ok());
  EXPECT_EQ(listed.value.sessions_size(), 2);
}

}  // namespace
}  // namespace sculpt::integration
