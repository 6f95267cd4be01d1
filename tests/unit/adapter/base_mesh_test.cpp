// Base mesh specs (adapter/base_mesh.h): primitive counts, placement, several components in
// one mesh, mesh files, and a clear error naming the spec for each bad one.

#include "adapter/base_mesh.h"

#include <gtest/gtest.h>

#include <string>

#include "engine/mesh/geometry.h"
#include "engine/mesh/invariants.h"
#include "engine/mesh/mesh_io.h"
#include "engine/mesh/primitives.h"
#include "support/temp_dir.h"

namespace sculpt::adapter {
namespace {

using engine::TriMesh;
using engine::Vec3;

engine::Aabb bounds(const TriMesh& m) {
  engine::Aabb box;
  for (const auto v : m.vertices()) box.expand(m.point(v));
  return box;
}

TriMesh build(const std::vector<std::string>& specs) {
  TriMesh m;
  const engine::Status s = build_base_mesh(specs, m);
  EXPECT_TRUE(s.is_ok()) << s.message();
  return m;
}

void expect_bad_spec(const std::string& spec, engine::ErrorCode code, const std::string& fragment) {
  TriMesh m = engine::make_cube();
  const std::size_t faces = m.n_faces();
  const engine::Status s = append_base(spec, m);
  ASSERT_FALSE(s.is_ok()) << spec;
  EXPECT_EQ(s.code(), code) << spec << ": " << s.message();
  EXPECT_NE(s.message().find(spec), std::string::npos) << "names the spec: " << s.message();
  EXPECT_NE(s.message().find(fragment), std::string::npos) << s.message();
  EXPECT_EQ(m.n_faces(), faces) << "a rejected spec changes nothing";
}

TEST(BaseMesh, IcosphereLevels) {
  // labelled regression beside the closed-sphere property: 20 * 4^N faces
  EXPECT_EQ(build({"icosphere:0"}).n_faces(), 20u);
  const TriMesh m = build({"icosphere:3"});
  EXPECT_EQ(m.n_faces(), 1280u);
  EXPECT_EQ(m.n_vertices(), 642u);
  engine::InvariantOptions opts;
  opts.expected_euler = 2;
  opts.expect_closed = true;
  const auto report = engine::check_invariants(m, opts);
  EXPECT_TRUE(report.ok) << report.summary();
  // property: every vertex on the unit sphere at the origin
  for (const auto v : m.vertices()) EXPECT_NEAR(m.point(v).norm(), 1.0f, 1e-6f);
}

TEST(BaseMesh, PrimitivesMatchTheEngineShelf) {
  EXPECT_EQ(build({"cube"}).n_faces(), 12u);
  EXPECT_EQ(build({"plane"}).n_faces(), 2u * 32u * 32u);
  EXPECT_EQ(build({"torus"}).n_faces(), 2u * 64u * 24u);
  const auto plane = bounds(build({"plane"}));
  EXPECT_NEAR(plane.extent()[0], 2.0f, 1e-6f);
  EXPECT_NEAR(plane.extent()[1], 2.0f, 1e-6f);
  EXPECT_EQ(plane.extent()[2], 0.0f);
  const auto torus = bounds(build({"torus"}));
  EXPECT_NEAR(torus.max[0], 1.35f, 1e-5f);
  EXPECT_NEAR(torus.max[2], 0.35f, 1e-5f);
  // and the euler characteristics of their topologies
  EXPECT_EQ(engine::check_invariants(build({"plane"})).euler_characteristic, 1);
  EXPECT_EQ(engine::check_invariants(build({"torus"})).euler_characteristic, 0);
}

TEST(BaseMesh, PlacedComponentIsCentredAtThePoint) {
  for (const std::string spec :
       {"icosphere:2@3,-1.5,0.25", "cube@3,-1.5,0.25", "plane@3,-1.5,0.25", "torus@+3,-1.5,.25"}) {
    const auto box = bounds(build({spec}));
    const Vec3 c = box.center();
    EXPECT_NEAR(c[0], 3.0f, 1e-5f) << spec;
    EXPECT_NEAR(c[1], -1.5f, 1e-5f) << spec;
    EXPECT_NEAR(c[2], 0.25f, 1e-5f) << spec;
  }
  const auto box = bounds(build({"icosphere:2@3,-1.5,0.25"}));
  EXPECT_NEAR(box.extent()[0], 2.0f, 1e-5f);  // radius 1 after placement
}

TEST(BaseMesh, SeveralSpecsAreDisjointComponents) {
  const TriMesh m = build({"icosphere:3", "icosphere:2@3,0,0", "torus@0,4,0"});
  EXPECT_EQ(m.n_faces(), 1280u + 320u + 3072u);
  EXPECT_EQ(m.n_vertices(), 642u + 162u + 1536u);
  const auto report = engine::check_invariants(m);
  EXPECT_TRUE(report.ok) << report.summary();
  EXPECT_EQ(report.euler_characteristic, 2 + 2 + 0);  // chi adds over components
  EXPECT_EQ(report.boundary_edges, 0u);
  // components follow in the order given: the first 642 vertices are the first sphere
  for (int i = 0; i < 642; ++i) {
    EXPECT_NEAR(m.point(engine::VertexHandle(i)).norm(), 1.0f, 1e-6f);
  }
  for (int i = 642; i < 642 + 162; ++i) {
    EXPECT_NEAR((m.point(engine::VertexHandle(i)) - Vec3(3, 0, 0)).norm(), 1.0f, 1e-6f);
  }
}

TEST(BaseMesh, SameSpecsGiveBitIdenticalArrays) {
  const TriMesh a = build({"icosphere:2", "cube@2,0,0"});
  const TriMesh b = build({"icosphere:2", "cube@2,0,0"});
  ASSERT_EQ(a.n_vertices(), b.n_vertices());
  for (const auto v : a.vertices()) EXPECT_EQ(a.point(v), b.point(v));
  ASSERT_EQ(a.n_faces(), b.n_faces());
  for (const auto f : a.faces()) {
    auto ia = a.cfv_begin(f);
    auto ib = b.cfv_begin(engine::FaceHandle(f.idx()));
    for (int k = 0; k < 3; ++k, ++ia, ++ib) EXPECT_EQ(ia->idx(), ib->idx());
  }
}

TEST(BaseMesh, ReadsMeshFiles) {
  const test::TempDir dir("base-mesh-test");
  for (const char* ext : {"obj", "ply", "off"}) {
    const std::string path = dir.file(std::string("ico.") + ext);
    ASSERT_TRUE(engine::write_mesh(path, engine::make_icosphere(2)).is_ok()) << path;
    const TriMesh m = build({path, "cube@4,0,0"});
    EXPECT_EQ(m.n_faces(), 320u + 12u) << path;
  }
}

TEST(BaseMesh, RejectsBadSpecs) {
  using engine::ErrorCode;
  expect_bad_spec("icosphere:10", ErrorCode::kInvalidArgument, "0..9");
  expect_bad_spec("icosphere:-1", ErrorCode::kInvalidArgument, "0..9");
  expect_bad_spec("icosphere:x", ErrorCode::kInvalidArgument, "0..9");
  expect_bad_spec("icosphere:", ErrorCode::kInvalidArgument, "0..9");
  expect_bad_spec("icosphere:3x", ErrorCode::kInvalidArgument, "0..9");
  expect_bad_spec("icosphere", ErrorCode::kInvalidArgument, "needs a level");
  expect_bad_spec("icosphere@1,2,3", ErrorCode::kInvalidArgument, "needs a level");
  expect_bad_spec("icosphere:3@1,2", ErrorCode::kInvalidArgument, "malformed position");
  expect_bad_spec("icosphere:3@1,2,3,4", ErrorCode::kInvalidArgument, "malformed position");
  expect_bad_spec("cube@", ErrorCode::kInvalidArgument, "malformed position");
  expect_bad_spec("cube@a,b,c", ErrorCode::kInvalidArgument, "malformed position");
  expect_bad_spec("cube@1,,3", ErrorCode::kInvalidArgument, "malformed position");
  expect_bad_spec("cube@1,2,nan", ErrorCode::kInvalidArgument, "malformed position");
  expect_bad_spec("cube@1,2,inf", ErrorCode::kInvalidArgument, "malformed position");
  expect_bad_spec("cube@1e39,0,0", ErrorCode::kInvalidArgument, "malformed position");
  expect_bad_spec("plane:4", ErrorCode::kInvalidArgument, "takes no ':' argument");
  // finite, but out where the mesh's extent overflows (engine/mesh/mesh_limits.h)
  expect_bad_spec("icosphere:1@3e38,0,0", ErrorCode::kInvalidArgument, "mesh extent");
  expect_bad_spec("torus@0,0,-2e9", ErrorCode::kInvalidArgument, "along z");
  expect_bad_spec("/nonexistent/mesh.obj", ErrorCode::kNotFound, "/nonexistent/mesh.obj");
  expect_bad_spec("sphere:3", ErrorCode::kInvalidArgument, "no such primitive");
  expect_bad_spec("Cube", ErrorCode::kInvalidArgument, "no such primitive");

  TriMesh m;
  EXPECT_EQ(build_base_mesh({}, m).code(), ErrorCode::kInvalidArgument);
  EXPECT_EQ(build_base_mesh({""}, m).code(), ErrorCode::kInvalidArgument);
  // the first bad spec of several is reported and the output is untouched
  m = engine::make_cube();
  const engine::Status s = build_base_mesh({"icosphere:1", "torus@1,2"}, m);
  EXPECT_NE(s.message().find("torus@1,2"), std::string::npos) << s.message();
  EXPECT_EQ(m.n_faces(), 12u);
}

TEST(BaseMesh, ALongSpecIsQuotedToAHundredBytes) {
  // a spec comes from the network: its error quotes at most engine::kMaxQuotedBytes of it
  const std::string junk(10 * 1024, '9');
  for (const std::string& spec :
       {"icosphere:" + junk, "cube@" + junk, "tor" + junk, "icosphere:1@1,2," + junk}) {
    TriMesh m;
    const engine::Status s = build_primitive_mesh(spec, 1'000'000, m);
    EXPECT_EQ(s.code(), engine::ErrorCode::kInvalidArgument) << s.message();
    EXPECT_LT(s.message().size(), 2 * engine::kMaxQuotedBytes + 150) << s.message();
    std::string expected(1, '\'');
    expected.append(spec, 0, engine::kMaxQuotedBytes);
    expected.append("...' (").append(std::to_string(spec.size())).append(" bytes)");
    EXPECT_NE(s.message().find(expected), std::string::npos) << s.message();
  }
}

}  // namespace
}  // namespace sculpt::adapter
