// Meshes as bytes: read_mesh_data (uploads), build_mesh (index arrays from Draco),
// write_mesh_data (exports) and the exact mesh bytes (persistence).
//
// note: OpenMesh wants its IO header before the mesh type header; the writers' bytes are
// compared with OpenMesh's own writers below
#include <gtest/gtest.h>

#include <OpenMesh/Core/IO/MeshIO.hh>
#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "engine/mesh/adaptive_mesh.h"
#include "engine/mesh/invariants.h"
#include "engine/mesh/mesh_io.h"
#include "engine/mesh/primitives.h"
#include "engine/sculptor.h"
#include "support/mesh_builders.h"
#include "support/sculpt_support.h"

namespace sculpt::engine {
namespace {

using test::TempFile;

// --- helpers ------------------------------------------------------------------------------

// Every connectivity array of two meshes is identical: counts, positions (bit patterns),
// each vertex's outgoing halfedge, each halfedge's to-vertex, next, prev and face, each
// face's halfedge. Normals are not compared (mesh bytes do not carry them; AdaptiveMesh
// computes them).
::testing::AssertionResult identical(const TriMesh& a, const TriMesh& b) {
  if (a.n_vertices() != b.n_vertices() || a.n_edges() != b.n_edges() || a.n_faces() != b.n_faces())
    return ::testing::AssertionFailure()
           << "counts differ: V/E/F " << a.n_vertices() << "/" << a.n_edges() << "/" << a.n_faces()
           << " vs " << b.n_vertices() << "/" << b.n_edges() << "/" << b.n_faces();
  for (const auto v : a.all_vertices()) {
    const VertexHandle w(v.idx());
    if (std::memcmp(a.point(v).data(), b.point(w).data(), sizeof(Vec3)) != 0)
      return ::testing::AssertionFailure() << "vertex " << v.idx() << " position differs";
    if (a.halfedge_handle(v) != b.halfedge_handle(w))
      return ::testing::AssertionFailure()
             << "vertex " << v.idx() << " outgoing halfedge " << a.halfedge_handle(v).idx()
             << " vs " << b.halfedge_handle(w).idx();
  }
  for (const auto h : a.all_halfedges()) {
    const HalfedgeHandle g(h.idx());
    if (a.to_vertex_handle(h) != b.to_vertex_handle(g) ||
        a.next_halfedge_handle(h) != b.next_halfedge_handle(g) ||
        a.prev_halfedge_handle(h) != b.prev_halfedge_handle(g) ||
        a.face_handle(h) != b.face_handle(g))
      return ::testing::AssertionFailure() << "halfedge " << h.idx() << " links differ";
  }
  for (const auto f : a.all_faces()) {
    if (a.halfedge_handle(f) != b.halfedge_handle(FaceHandle(f.idx())))
      return ::testing::AssertionFailure() << "face " << f.idx() << " halfedge differs";
  }
  for (const auto v : a.all_vertices())
    if (a.status(v).deleted() != b.status(VertexHandle(v.idx())).deleted())
      return ::testing::AssertionFailure() << "vertex " << v.idx() << " deleted flag differs";
  return ::testing::AssertionSuccess();
}

std::uint64_t fingerprint_of(const TriMesh& mesh) {
  return AdaptiveMesh(TriMesh(mesh)).fingerprint();
}

TriMesh bytes_round_trip(const TriMesh& mesh) {
  TriMesh out;
  const Status s = decode_mesh_bytes(encode_mesh_bytes(mesh), out);
  EXPECT_TRUE(s) << s.message();
  return out;
}

struct Named {
  std::string name;
  TriMesh mesh;
};

// The shelf of awkward meshes (STYLE.md, "Tests"): every icosphere level up to 5 (uniform,
// closed), a cube of big faces, an open plane (boundary halfedges), a torus (genus 1).
std::vector<Named> shelf() {
  std::vector<Named> out;
  for (int level = 0; level <= 5; ++level)
    out.push_back({"icosphere:" + std::to_string(level),
                   make_icosphere(level, 1.3f, Vec3(0.25f, -0.5f, 2.0f))});
  out.push_back({"cube", make_cube(0.7f, Vec3(1.0f, 2.0f, 3.0f))});
  out.push_back({"plane", make_plane(7, 5, 2.0f, 1.5f)});
  out.push_back({"torus", make_torus(24, 12, 2.0f, 0.6f)});
  out.push_back({"tetrahedron", test::make_tetrahedron()});
  return out;
}

// A mesh that dynamic topology has changed: Draw dabs with subdivision, decimation, flips
// and relaxation on an icosphere, then a Crease stroke across the first.
Sculptor sculpted() {
  Sculptor s{AdaptiveMesh(make_icosphere(3))};
  BrushSettings brush = test::standard_brush();
  EXPECT_TRUE(s.begin_stroke(brush));
  for (int i = 40; i < 88; i += 2) EXPECT_TRUE(s.dab(test::standard_dab(i)));
  EXPECT_TRUE(s.end_stroke());
  brush.tool = BrushTool::kCrease;
  brush.radius_world = 0.15f;
  EXPECT_TRUE(s.begin_stroke(brush));
  for (int i = 0; i < 12; ++i) {
    const float a = -0.3f + 0.05f * static_cast<float>(i);
    const Vec3 p = Vec3(0.0f, std::sin(a), std::cos(a));
    EXPECT_TRUE(s.dab(test::point_dab(p, p)));
  }
  EXPECT_TRUE(s.end_stroke());
  return s;
}

// The face corners of `mesh` as index triples from each face's halfedge.
std::vector<std::uint32_t> corner_indices(const TriMesh& mesh) {
  std::vector<std::uint32_t> out;
  for (const auto f : mesh.faces())
    for (const VertexHandle v : face_vertices(mesh, f))
      out.push_back(static_cast<std::uint32_t>(v.idx()));
  return out;
}

std::vector<float> positions_of(const TriMesh& mesh) {
  std::vector<float> out;
  for (const auto v : mesh.vertices())
    for (int c = 0; c < 3; ++c) out.push_back(mesh.point(v)[c]);
  return out;
}

// An independent writer of the mesh bytes layout (the header's table), for crafting inputs
// the encoder never makes: wrong contents under a valid checksum.
std::string craft_mesh_bytes(const std::vector<float>& xyz,
                             const std::vector<std::uint32_t>& corners, std::uint32_t n_vertices,
                             std::uint32_t n_faces) {
  std::string s = "SCLPMSH1";
  const auto put = [&s](const void* p, std::size_t n) { s.append(static_cast<const char*>(p), n); };
  put(&n_vertices, 4);
  put(&n_faces, 4);
  put(xyz.data(), xyz.size() * sizeof(float));
  put(corners.data(), corners.size() * sizeof(std::uint32_t));
  std::uint64_t h = 14695981039346656037ull;
  for (const char c : s) h = (h ^ static_cast<unsigned char>(c)) * 1099511628211ull;
  put(&h, 8);
  return s;
}

std::string craft_mesh_bytes(const std::vector<float>& xyz,
                             const std::vector<std::uint32_t>& corners) {
  return craft_mesh_bytes(xyz, corners, static_cast<std::uint32_t>(xyz.size() / 3),
                          static_cast<std::uint32_t>(corners.size() / 3));
}

// --- exact mesh bytes: the format ---------------------------------------------------------

TEST(MeshBytesExact, GoldenBytesOfOneTriangle) {
  // why: the bytes are persisted; this pins the layout and the checksum (the value was
  // computed independently, in Python, from the header's description)
  const TriMesh tri =
      test::mesh_from_arrays({Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0)}, {{0, 1, 2}});
  const std::string bytes = encode_mesh_bytes(tri);
  std::string expected("SCLPMSH1\x03\x00\x00\x00\x01\x00\x00\x00", 16);
  const char one[4] = {0x00, 0x00, static_cast<char>(0x80), 0x3f};  // 1.0f
  const std::string zero(4, '\0');
  expected += zero + zero + zero;                 // (0, 0, 0)
  expected += std::string(one, 4) + zero + zero;  // (1, 0, 0)
  expected += zero + std::string(one, 4) + zero;  // (0, 1, 0)
  expected += std::string("\x00\x00\x00\x00\x01\x00\x00\x00\x02\x00\x00\x00", 12);
  const std::uint64_t checksum = 0x21456a45c5ad7a45ull;
  expected.append(reinterpret_cast<const char*>(&checksum), 8);
  EXPECT_EQ(bytes, expected);
  EXPECT_EQ(bytes.size(), 16u + 12u * 3 + 12u * 1 + 8u);
}

TEST(MeshBytesExact, FacesAreWrittenFromTheirHalfedge) {
  // why: add_face(a, b, c) points the face's halfedge at c -> a; writing the corners in
  // any other rotation would rotate halfedge_handle(f) on decode
  const TriMesh cube = make_cube();
  const std::string bytes = encode_mesh_bytes(cube);
  const std::vector<std::uint32_t> corners = corner_indices(cube);
  ASSERT_EQ(bytes.size(), 16 + 12 * cube.n_vertices() + 4 * corners.size() + 8);
  std::vector<std::uint32_t> stored(corners.size());
  std::memcpy(stored.data(), bytes.data() + 16 + 12 * cube.n_vertices(), 4 * stored.size());
  EXPECT_EQ(stored, corners);
}

// --- exact mesh bytes: exactness ----------------------------------------------------------

TEST(MeshBytesExact, RoundTripIsExactForEveryPrimitive) {
  for (const Named& shape : shelf()) {
    SCOPED_TRACE(shape.name);
    const TriMesh back = bytes_round_trip(shape.mesh);
    EXPECT_TRUE(identical(shape.mesh, back));
    EXPECT_EQ(fingerprint_of(back), fingerprint_of(shape.mesh));
    EXPECT_EQ(encode_mesh_bytes(back), encode_mesh_bytes(shape.mesh));
    EXPECT_TRUE(check_invariants(back).ok) << check_invariants(back).summary();
  }
}

TEST(MeshBytesExact, GeometryTheReadersRefuseIsRestoredAsStored) {
  // a zero-area face and a coordinate beyond kMaxCoordinate: read_mesh refuses both, but a
  // base an earlier build stored with them must still restore
  const TriMesh mesh = test::mesh_from_arrays(
      {Vec3(0.0f), Vec3(2.0f, 0.0f, 0.0f), Vec3(0.0f, 2.0f, 3e30f), Vec3(1.0f, 0.0f, 0.0f)},
      {{0, 2, 1}, {0, 1, 3}});
  const TriMesh back = bytes_round_trip(mesh);
  EXPECT_TRUE(identical(mesh, back));
}

TEST(MeshBytesExact, RoundTripIsExactForASculptedExport) {
  // why: this is what the server persists: export_mesh() of a mesh dynamic topology has
  // split, collapsed and flipped (and whose live array holds deleted elements)
  Sculptor s = sculpted();
  ASSERT_GT(s.mesh().n_live_faces(), 3000u);
  ASSERT_GT(s.mesh().n_deleted_faces(), 0u) << "the stroke should have collapsed edges";
  const TriMesh exported = s.mesh().export_mesh();
  const TriMesh back = bytes_round_trip(exported);
  EXPECT_TRUE(identical(exported, back));
  EXPECT_EQ(fingerprint_of(back), fingerprint_of(exported));
  // and the export of a session restarted from the bytes is the export it was saved from
  const AdaptiveMesh restarted{TriMesh(back)};
  EXPECT_TRUE(identical(restarted.export_mesh(), exported));
  EXPECT_EQ(restarted.fingerprint(), AdaptiveMesh(TriMesh(exported)).fingerprint());
}

TEST(MeshBytesExact, ARestartedSessionSculptsBitIdentically) {
  // why: the point of exactness; a session that continued from its export and one
  // restarted from the mesh bytes must stay identical through further strokes
  const TriMesh exported = sculpted().mesh().export_mesh();
  Sculptor live{AdaptiveMesh(TriMesh(exported))};
  TriMesh decoded;
  ASSERT_TRUE(decode_mesh_bytes(encode_mesh_bytes(exported), decoded));
  Sculptor restarted{AdaptiveMesh(std::move(decoded))};
  ASSERT_EQ(live.mesh().fingerprint(), restarted.mesh().fingerprint());
  test::run_standard_stroke(live);
  test::run_standard_stroke(restarted);
  EXPECT_EQ(live.mesh().fingerprint(), restarted.mesh().fingerprint());
  EXPECT_GT(live.mesh().n_live_faces(), exported.n_faces());
}

TEST(MeshBytesExact, AnInPlaceCompactedMeshDecodesToTheCanonicalForm) {
  // why: garbage_collection() numbers edges by their history, which the format does not
  // carry; the documented guarantee for such a mesh is the canonical (add_face) form,
  // reached in one round trip and then fixed
  Sculptor s = sculpted();
  s.mesh().compact();
  const TriMesh& compacted = s.mesh().mesh();
  const std::string bytes = encode_mesh_bytes(compacted);
  TriMesh once;
  ASSERT_TRUE(decode_mesh_bytes(bytes, once));
  // what is kept: vertices (order, bits) and faces (order, corners from the halfedge)
  EXPECT_EQ(positions_of(once), positions_of(compacted));
  EXPECT_EQ(corner_indices(once), corner_indices(compacted));
  EXPECT_EQ(once.n_edges(), compacted.n_edges());
  // labelled regression: the edge numbering is not kept (if this starts to hold, the
  // header's guarantee can be strengthened)
  EXPECT_FALSE(identical(once, compacted));
  // idempotent: the canonical form is a fixed point, bytes and arrays
  EXPECT_EQ(encode_mesh_bytes(once), bytes);
  const TriMesh twice = bytes_round_trip(once);
  EXPECT_TRUE(identical(twice, once));
  EXPECT_EQ(fingerprint_of(twice), fingerprint_of(once));
  EXPECT_TRUE(check_invariants(once).ok);
}

// --- exact mesh bytes: untrusted bytes ----------------------------------------------------

TEST(MeshBytesExact, EveryTruncatedPrefixIsRejected) {
  // why: a write cut short by a crash leaves a prefix in the store; every one must be
  // refused with out unchanged (runs under ASan + UBSan in CI)
  for (const TriMesh& mesh : {make_cube(), make_icosphere(1)}) {
    const std::string bytes = encode_mesh_bytes(mesh);
    const TriMesh sentinel = test::make_tetrahedron();
    for (std::size_t n = 0; n < bytes.size(); ++n) {
      const std::string prefix = bytes.substr(0, n);  // its own allocation: ASan sees overreads
      TriMesh out = sentinel;
      const Status s = decode_mesh_bytes(prefix, out);
      ASSERT_FALSE(s) << "prefix of " << n << "/" << bytes.size() << " bytes decoded";
      EXPECT_EQ(s.code(), ErrorCode::kInvalidArgument);
      // every prefix is shorter than the header, or than what its (intact) counts need
      EXPECT_NE(s.message().find("truncated"), std::string::npos) << n << ": " << s.message();
      EXPECT_EQ(s.message().rfind("mesh bytes: ", 0), 0u) << s.message();
      EXPECT_TRUE(identical(out, sentinel));
    }
    TriMesh whole;
    EXPECT_TRUE(decode_mesh_bytes(bytes, whole));
  }
}

TEST(MeshBytesExact, EveryFlippedBitIsRejected) {
  // why: the checksum covers every byte before it, and the checksum's own bits are
  // checked against it; a flip in the counts is caught by the length first
  const std::string bytes = encode_mesh_bytes(make_cube());
  const TriMesh sentinel = test::make_tetrahedron();
  for (std::size_t i = 0; i < bytes.size(); ++i) {
    for (int bit = 0; bit < 8; ++bit) {
      std::string m = bytes;
      m[i] = static_cast<char>(m[i] ^ (1 << bit));
      TriMesh out = sentinel;
      const Status s = decode_mesh_bytes(m, out);
      ASSERT_FALSE(s) << "byte " << i << " bit " << bit;
      EXPECT_EQ(s.code(), ErrorCode::kInvalidArgument);
      if (i < 8) {
        EXPECT_NE(s.message().find("magic"), std::string::npos) << s.message();
      } else if (i >= 16) {
        EXPECT_NE(s.message().find("checksum"), std::string::npos) << s.message();
      }
      EXPECT_TRUE(identical(out, sentinel));
    }
  }
}

TEST(MeshBytesExact, TrailingBytesAndBadMagicAreRejected) {
  const std::string bytes = encode_mesh_bytes(make_cube());
  TriMesh out;
  Status s = decode_mesh_bytes(bytes + '\0', out);
  EXPECT_EQ(s.code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(s.message().find("after the checksum"), std::string::npos) << s.message();
  std::string other = bytes;
  other[7] = '2';  // "SCLPMSH2": a future version is not silently read
  s = decode_mesh_bytes(other, out);
  EXPECT_EQ(s.code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(s.message().find("magic"), std::string::npos) << s.message();
  EXPECT_EQ(out.n_vertices(), 0u);
}

TEST(MeshBytesExact, HugeCountsAreRejectedBeforeAnythingIsAllocated) {
  // why: 24 hostile bytes must not make the decoder reserve gigabytes
  const std::uint32_t huge = 0xffffffffu;
  const std::string cases[] = {
      craft_mesh_bytes({}, {}, huge, 1),
      craft_mesh_bytes({}, {}, 3, huge),
      craft_mesh_bytes({}, {}, huge, huge),
  };
  for (const std::string& bytes : cases) {
    TriMesh out;
    const Status s = decode_mesh_bytes(bytes, out);
    EXPECT_EQ(s.code(), ErrorCode::kInvalidArgument);
    EXPECT_NE(s.message().find("more than the limit"), std::string::npos) << s.message();
  }
  // counts within the limits but far beyond the data: truncated, not allocated
  TriMesh out;
  const Status s = decode_mesh_bytes(craft_mesh_bytes({}, {}, 50'000'000, 1), out);
  EXPECT_EQ(s.code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(s.message().find("truncated"), std::string::npos) << s.message();
  // the caller's limits apply, on both counts
  const std::string cube = encode_mesh_bytes(make_cube());
  MeshLimits limits;
  limits.max_input_faces = 11;
  EXPECT_EQ(decode_mesh_bytes(cube, out, limits).code(), ErrorCode::kInvalidArgument);
  limits = {};
  limits.max_input_vertices = 7;
  EXPECT_EQ(decode_mesh_bytes(cube, out, limits).code(), ErrorCode::kInvalidArgument);
  limits.max_input_vertices = 8;
  limits.max_input_faces = 12;
  EXPECT_TRUE(decode_mesh_bytes(cube, out, limits));
}

TEST(MeshBytesExact, BadContentUnderAValidChecksumIsRejected) {
  // why: the checksum catches corruption, not a buggy or hostile writer; the contents are
  // validated as a mesh file's are
  const std::vector<float> tet = positions_of(test::make_tetrahedron());
  const std::vector<std::uint32_t> tet_faces = corner_indices(test::make_tetrahedron());
  std::vector<float> with_nan = tet;
  with_nan[4] = std::numeric_limits<float>::quiet_NaN();
  std::vector<float> with_inf = tet;
  with_inf[0] = -std::numeric_limits<float>::infinity();
  std::vector<float> with_unused = tet;
  with_unused.insert(with_unused.end(), {5.0f, 5.0f, 5.0f});
  std::vector<std::uint32_t> out_of_range = tet_faces;
  out_of_range[5] = 4;
  std::vector<std::uint32_t> repeated = tet_faces;
  repeated[1] = repeated[0];
  std::vector<std::uint32_t> flipped = tet_faces;
  std::swap(flipped[0], flipped[1]);  // one face against its neighbours
  std::vector<std::uint32_t> doubled = tet_faces;
  doubled.insert(doubled.end(), tet_faces.begin(), tet_faces.begin() + 3);
  // three triangles on edge (0, 1): a fin
  const std::vector<float> fin = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1};
  const std::vector<std::uint32_t> fin_faces = {0, 1, 2, 1, 0, 3, 0, 1, 4};
  // two triangles meeting at one vertex (a bowtie): add_face accepts it
  const std::vector<float> bowtie = {0, 0, 0, 1, 0, 0, 1, 1, 0, -1, 0, 0, -1, -1, 0};
  const std::vector<std::uint32_t> bowtie_faces = {0, 1, 2, 0, 3, 4};
  struct Case {
    const char* why;
    std::string bytes;
    const char* message;
  };
  const Case cases[] = {
      {"NaN coordinate", craft_mesh_bytes(with_nan, tet_faces), "vertex 1: non-finite coordinate"},
      {"infinite coordinate", craft_mesh_bytes(with_inf, tet_faces), "non-finite"},
      {"index out of range", craft_mesh_bytes(tet, out_of_range),
       "face 1: vertex index 4 out of range"},
      {"repeated index", craft_mesh_bytes(tet, repeated), "face 0: face with a repeated vertex"},
      {"no faces", craft_mesh_bytes(tet, {}), "no faces"},
      {"unused vertex", craft_mesh_bytes(with_unused, tet_faces), "vertex 4 is used by no face"},
      {"inconsistent orientation", craft_mesh_bytes(tet, flipped), "non-manifold"},
      {"duplicate face", craft_mesh_bytes(tet, doubled), "non-manifold or inconsistently oriented"},
      {"non-manifold edge", craft_mesh_bytes(fin, fin_faces), "non-manifold"},
      {"non-manifold vertex", craft_mesh_bytes(bowtie, bowtie_faces), "non-manifold input"},
  };
  const TriMesh sentinel = make_cube();
  for (const Case& c : cases) {
    TriMesh out = sentinel;
    const Status s = decode_mesh_bytes(c.bytes, out);
    EXPECT_EQ(s.code(), ErrorCode::kInvalidArgument) << c.why;
    EXPECT_NE(s.message().find(c.message), std::string::npos) << c.why << ": " << s.message();
    EXPECT_EQ(s.message().rfind("mesh bytes: ", 0), 0u) << s.message();
    EXPECT_TRUE(identical(out, sentinel)) << c.why;
  }
  // and the crafted form of the valid tetrahedron is exactly what the encoder writes
  EXPECT_EQ(craft_mesh_bytes(tet, tet_faces), encode_mesh_bytes(test::make_tetrahedron()));
}

// --- read_mesh_data -------------------------------------------------------------------------

class MeshBytesReadFormats : public ::testing::TestWithParam<const char*> {};

MeshFormat format_for(const std::string& ext) {
  return ext == ".obj" ? MeshFormat::kObj : ext == ".ply" ? MeshFormat::kPly : MeshFormat::kOff;
}

TEST_P(MeshBytesReadFormats, BytesReadAsTheSameFileDoes) {
  const std::string ext = GetParam();
  for (const Named& shape : shelf()) {
    SCOPED_TRACE(shape.name + ext);
    TempFile file("bytes", ext);
    ASSERT_TRUE(write_mesh(file.path(), shape.mesh));
    TriMesh from_file, from_bytes;
    ASSERT_TRUE(read_mesh(file.path(), from_file));
    const Status s =
        read_mesh_data(test::read_file(file.path()), format_for(ext), "upload", from_bytes);
    ASSERT_TRUE(s) << s.message();
    EXPECT_TRUE(identical(from_bytes, from_file));
    // 9 significant digits: text formats are exact too, and faces keep their halfedge
    EXPECT_TRUE(identical(from_bytes, shape.mesh));
  }
}

TEST_P(MeshBytesReadFormats, WrittenBytesRoundTripArbitraryFloatsExactly) {
  // why: the text writers must print enough digits for every float, however small, large
  // or subnormal; the positions here are random bit patterns (within the readers' coordinate
  // limit, kMaxCoordinate: beyond it a mesh is refused)
  const std::string ext = GetParam();
  TriMesh mesh = make_icosphere(2);
  std::mt19937 rng(20240521);
  for (const auto v : mesh.vertices()) {
    Vec3 p;
    for (int c = 0; c < 3; ++c) {
      do {
        p[c] = std::bit_cast<float>(static_cast<std::uint32_t>(rng()));
      } while (!std::isfinite(p[c]) || std::abs(p[c]) > kMaxCoordinate);
    }
    mesh.set_point(v, p);
  }
  mesh.set_point(VertexHandle(0), Vec3(-0.0f, std::numeric_limits<float>::denorm_min(),
                                       std::nextafter(kMaxCoordinate, 0.0f)));
  std::string bytes;
  ASSERT_TRUE(write_mesh_data(mesh, format_for(ext), bytes));
  TriMesh back;
  const Status s = read_mesh_data(bytes, format_for(ext), "export", back);
  ASSERT_TRUE(s) << s.message();
  EXPECT_TRUE(identical(back, mesh));
}

INSTANTIATE_TEST_SUITE_P(Formats, MeshBytesReadFormats, ::testing::Values(".obj", ".ply", ".off"));

TEST(MeshBytesRead, MessagesStartWithTheName) {
  TriMesh out = make_cube();
  const TriMesh sentinel = out;
  const auto expect_rejected = [&](std::string_view bytes, MeshFormat format, const char* message) {
    const Status s = read_mesh_data(bytes, format, "upload", out);
    EXPECT_EQ(s.code(), ErrorCode::kInvalidArgument) << bytes;
    EXPECT_EQ(s.message().rfind(std::string("upload") + message, 0), 0u) << s.message();
    EXPECT_TRUE(identical(out, sentinel));
  };
  expect_rejected("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n", MeshFormat::kObj, ":4: ");
  expect_rejected("v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n", MeshFormat::kObj, ":3: ");
  expect_rejected("OFF\n3 1 0\n0 0 0\n1 0 0\n", MeshFormat::kOff, ":");
  expect_rejected("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n", MeshFormat::kPly,
                  ": truncated PLY header");
  // a fin: three triangles on one edge
  expect_rejected("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nf 1 2 3\nf 2 1 4\nf 1 2 5\n",
                  MeshFormat::kObj, ": non-manifold or inconsistently oriented input: face 2");
  expect_rejected("", MeshFormat::kObj, ": no faces");
  expect_rejected("v 0 0 0\n", MeshFormat::kOff, ":1: ");
  // an enum value outside the three formats
  const Status s = read_mesh_data("v 0 0 0\n", static_cast<MeshFormat>(7), "upload", out);
  EXPECT_EQ(s.code(), ErrorCode::kInvalidArgument);
  EXPECT_TRUE(identical(out, sentinel));
}

TEST(MeshBytesRead, ByteLimitAppliesToTheInputSize) {
  std::string bytes;
  ASSERT_TRUE(write_mesh_data(make_cube(), MeshFormat::kObj, bytes));
  MeshLimits limits;
  limits.max_file_bytes = bytes.size() - 1;
  TriMesh out;
  const Status s = read_mesh_data(bytes, MeshFormat::kObj, "upload", out, limits);
  EXPECT_EQ(s.code(), ErrorCode::kResourceExhausted);
  EXPECT_EQ(s.message().rfind("upload: ", 0), 0u) << s.message();
  EXPECT_EQ(out.n_vertices(), 0u);
  limits.max_file_bytes = bytes.size();
  EXPECT_TRUE(read_mesh_data(bytes, MeshFormat::kObj, "upload", out, limits));
  // the face and vertex limits too, with the readers' codes
  limits = {};
  limits.max_input_faces = 11;
  EXPECT_EQ(read_mesh_data(bytes, MeshFormat::kObj, "upload", out, limits).code(),
            ErrorCode::kResourceExhausted);
}

// --- write_mesh_data ------------------------------------------------------------------------

// What OpenMesh 9's writers make of `mesh` the way write_mesh used to call them: on a
// stream, binary for PLY, precision 9. note: not OpenMesh::IO::write_mesh(filename): its OBJ
// path switches to std::fixed (9 decimals, so 1e-7 loses digits)
std::string openmesh_bytes(const TriMesh& mesh, const std::string& ext) {
  std::ostringstream out(std::ios::binary);
  OpenMesh::IO::Options options;
  if (ext == ".ply") options += OpenMesh::IO::Options::Binary;
  OpenMesh::IO::ExporterT<TriMesh> exporter(mesh);
  EXPECT_TRUE(OpenMesh::IO::IOManager().write(out, ext, exporter, options, 9));
  return out.str();
}

// Equal strings; on failure the first differing byte and the text around it (gtest's own
// diff of two megabyte strings takes minutes).
::testing::AssertionResult same_bytes(const std::string& a, const std::string& b) {
  if (a == b) return ::testing::AssertionSuccess();
  std::size_t i = 0;
  while (i < a.size() && i < b.size() && a[i] == b[i]) ++i;
  const std::size_t from = i < 40 ? 0 : i - 40;
  return ::testing::AssertionFailure()
         << "sizes " << a.size() << " and " << b.size() << ", first difference at byte " << i
         << ":\n  " << a.substr(from, 80) << "\nvs\n  " << b.substr(from, 80);
}

TEST(MeshBytesWrite, BytesEqualOpenMeshsWritersAndWriteMesh) {
  // why: exported files must stay what users (and the existing file tests) have seen;
  // write_mesh now writes these bytes, so they are checked against OpenMesh directly
  std::vector<Named> shapes = shelf();
  shapes.push_back({"sculpted", sculpted().mesh().export_mesh()});
  for (const Named& shape : shapes) {
    for (const std::string ext : {".obj", ".ply", ".off"}) {
      SCOPED_TRACE(shape.name + ext);
      std::string bytes;
      ASSERT_TRUE(write_mesh_data(shape.mesh, format_for(ext), bytes));
      EXPECT_TRUE(same_bytes(bytes, openmesh_bytes(shape.mesh, ext)));
      TempFile file("ours", ext);
      ASSERT_TRUE(write_mesh(file.path(), shape.mesh));
      EXPECT_TRUE(same_bytes(test::read_file(file.path()), bytes));
    }
  }
}

TEST(MeshBytesWrite, MeshWithDeletedElementsIsAFailedPrecondition) {
  Sculptor s = sculpted();
  ASSERT_GT(s.mesh().n_deleted_faces(), 0u);
  std::string bytes = "unchanged";
  const Status st = write_mesh_data(s.mesh().mesh(), MeshFormat::kPly, bytes);
  EXPECT_EQ(st.code(), ErrorCode::kFailedPrecondition);
  EXPECT_NE(st.message().find("compact it first"), std::string::npos);
  EXPECT_EQ(bytes, "unchanged");
  EXPECT_EQ(write_mesh_data(make_cube(), static_cast<MeshFormat>(7), bytes).code(),
            ErrorCode::kInvalidArgument);
  EXPECT_EQ(bytes, "unchanged");
}

// --- build_mesh -----------------------------------------------------------------------------

TEST(MeshBytesBuild, ArraysBuildTheSameMeshAsTheReaders) {
  for (const Named& shape : shelf()) {
    SCOPED_TRACE(shape.name);
    TriMesh out;
    const Status s = build_mesh(positions_of(shape.mesh), corner_indices(shape.mesh), "draco", out);
    ASSERT_TRUE(s) << s.message();
    EXPECT_TRUE(identical(out, shape.mesh));
  }
}

TEST(MeshBytesBuild, UnusedVerticesAreRemovedKeepingOrder) {
  // vertices 0 and 3 are unused: the triangle (1, 2, 4) becomes (0, 1, 2)
  const std::vector<float> xyz = {9, 9, 9, 0, 0, 0, 1, 0, 0, 8, 8, 8, 0, 1, 0};
  TriMesh out;
  ASSERT_TRUE(build_mesh(xyz, std::vector<std::uint32_t>{1, 2, 4}, "draco", out));
  ASSERT_EQ(out.n_vertices(), 3u);
  EXPECT_EQ(out.point(VertexHandle(0)), Vec3(0, 0, 0));
  EXPECT_EQ(out.point(VertexHandle(1)), Vec3(1, 0, 0));
  EXPECT_EQ(out.point(VertexHandle(2)), Vec3(0, 1, 0));
  EXPECT_EQ(corner_indices(out), (std::vector<std::uint32_t>{0, 1, 2}));
}

TEST(MeshBytesBuild, InvalidArraysAreRejectedWithOutUnchanged) {
  const std::vector<float> tet = positions_of(test::make_tetrahedron());
  const std::vector<std::uint32_t> faces = corner_indices(test::make_tetrahedron());
  std::vector<float> with_nan = tet;
  with_nan[7] = std::numeric_limits<float>::quiet_NaN();
  std::vector<std::uint32_t> out_of_range = faces;
  out_of_range[11] = 17;
  std::vector<std::uint32_t> huge_index = faces;
  huge_index[0] = 0xffffffffu;
  std::vector<std::uint32_t> repeated = faces;
  repeated[4] = repeated[5];
  std::vector<std::uint32_t> flipped = faces;
  std::swap(flipped[3], flipped[4]);
  const std::vector<float> bowtie = {0, 0, 0, 1, 0, 0, 1, 1, 0, -1, 0, 0, -1, -1, 0};
  struct Case {
    const char* why;
    std::vector<float> xyz;
    std::vector<std::uint32_t> indices;
    ErrorCode code;
    const char* message;
  };
  const Case cases[] = {
      {"positions not xyz",
       {0, 0, 0, 1},
       {0, 1, 2},
       ErrorCode::kInvalidArgument,
       "draco: 4 position values"},
      {"indices not triples", tet, {0, 1}, ErrorCode::kInvalidArgument, "draco: 2 indices"},
      {"no faces", tet, {}, ErrorCode::kInvalidArgument, "draco: no faces"},
      {"NaN", with_nan, faces, ErrorCode::kInvalidArgument,
       "draco: vertex 2: non-finite coordinate"},
      {"index out of range", tet, out_of_range, ErrorCode::kInvalidArgument,
       "draco: face 3: vertex index 17 out of range (4 vertices)"},
      {"index beyond int32", tet, huge_index, ErrorCode::kInvalidArgument,
       "draco: face 0: vertex index"},
      {"repeated index", tet, repeated, ErrorCode::kInvalidArgument,
       "draco: face 1: face with a repeated vertex"},
      {"inconsistent orientation", tet, flipped, ErrorCode::kInvalidArgument,
       "draco: non-manifold"},
      {"non-manifold vertex",
       bowtie,
       {0, 1, 2, 0, 3, 4},
       ErrorCode::kInvalidArgument,
       "draco: non-manifold input"},
  };
  const TriMesh sentinel = make_cube();
  for (const Case& c : cases) {
    TriMesh out = sentinel;
    const Status s = build_mesh(c.xyz, c.indices, "draco", out);
    EXPECT_EQ(s.code(), c.code) << c.why;
    EXPECT_EQ(s.message().rfind(c.message, 0), 0u) << c.why << ": " << s.message();
    EXPECT_TRUE(identical(out, sentinel)) << c.why;
  }
}

TEST(MeshBytesBuild, LimitsAreResourceExhaustedBeforeBuilding) {
  const TriMesh cube = make_cube();
  MeshLimits limits;
  limits.max_input_faces = 11;
  TriMesh out;
  Status s = build_mesh(positions_of(cube), corner_indices(cube), "draco", out, limits);
  EXPECT_EQ(s.code(), ErrorCode::kResourceExhausted);
  EXPECT_NE(s.message().find("12 faces, more than the limit 11"), std::string::npos) << s.message();
  limits = {};
  limits.max_input_vertices = 7;
  s = build_mesh(positions_of(cube), corner_indices(cube), "draco", out, limits);
  EXPECT_EQ(s.code(), ErrorCode::kResourceExhausted);
  EXPECT_EQ(out.n_vertices(), 0u);
}

}  // namespace
}  // namespace sculpt::engine
