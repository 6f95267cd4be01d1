// Whole meshes <-> Draco bytes (uploads and exports), and the uploads the engine then builds.
#include "codec/mesh_codec.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "codec/chunk_codec.h"
#include "engine/mesh/invariants.h"
#include "engine/mesh/mesh_io.h"
#include "engine/mesh/primitives.h"

// note: the tests build Draco buffers the codec never writes (point clouds, unquantized or
// integer positions, texture seams); Draco stays out of every codec header
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wunused-parameter"
#pragma GCC diagnostic ignored "-Wsign-compare"
#include <draco/compression/encode.h>
#include <draco/core/encoder_buffer.h>
#include <draco/mesh/mesh.h>
#include <draco/point_cloud/point_cloud.h>
#pragma GCC diagnostic pop

namespace sculpt::codec {
namespace {

using engine::TriMesh;
using engine::Vec3;

// --- helpers ------------------------------------------------------------------------------

struct Arrays {
  std::vector<float> xyz;
  std::vector<std::uint32_t> indices;
};

Arrays arrays_of(const TriMesh& mesh) {
  Arrays a;
  for (const auto v : mesh.vertices())
    for (int c = 0; c < 3; ++c) a.xyz.push_back(mesh.point(v)[c]);
  for (const auto f : mesh.faces())
    for (const auto v : engine::face_vertices(mesh, f))
      a.indices.push_back(static_cast<std::uint32_t>(v.idx()));
  return a;
}

std::string encode_or_die(const Arrays& a, int bits) {
  std::string bytes, error;
  EXPECT_TRUE(encode_mesh(a.xyz, a.indices, bits, bytes, &error)) << error;
  return bytes;
}

Arrays decode_or_die(const std::string& bytes, std::size_t max_faces = 1u << 24) {
  Arrays a;
  std::string error;
  EXPECT_TRUE(decode_mesh(bytes, a.xyz, a.indices, max_faces, &error)) << error;
  return a;
}

// For each decoded vertex, the nearest input vertex (brute force; the meshes here are small
// and their vertices far apart compared with the quantization step).
std::vector<std::uint32_t> match_vertices(const Arrays& decoded, const Arrays& input,
                                          double* worst_axis_error = nullptr) {
  std::vector<std::uint32_t> match(decoded.xyz.size() / 3);
  double worst = 0.0;
  for (std::size_t i = 0; i < match.size(); ++i) {
    double best = INFINITY;
    for (std::size_t k = 0; k < input.xyz.size() / 3; ++k) {
      double d2 = 0.0;
      for (int c = 0; c < 3; ++c) {
        const double d = double{decoded.xyz[3 * i + c]} - input.xyz[3 * k + c];
        d2 += d * d;
      }
      if (d2 < best) {
        best = d2;
        match[i] = static_cast<std::uint32_t>(k);
      }
    }
    for (int c = 0; c < 3; ++c)
      worst =
          std::max(worst, std::fabs(double{decoded.xyz[3 * i + c]} - input.xyz[3 * match[i] + c]));
  }
  if (worst_axis_error) *worst_axis_error = worst;
  return match;
}

// A triangle as its smallest rotation: the same oriented triangle compares equal.
std::array<std::uint32_t, 3> canonical(std::uint32_t a, std::uint32_t b, std::uint32_t c) {
  return std::min({std::array{a, b, c}, std::array{b, c, a}, std::array{c, a, b}});
}

std::multiset<std::array<std::uint32_t, 3>> triangles(
    const Arrays& a, const std::vector<std::uint32_t>* remap = nullptr) {
  std::multiset<std::array<std::uint32_t, 3>> out;
  for (std::size_t f = 0; f + 2 < a.indices.size(); f += 3) {
    std::uint32_t v[3];
    for (int k = 0; k < 3; ++k) v[k] = remap ? (*remap)[a.indices[f + k]] : a.indices[f + k];
    out.insert(canonical(v[0], v[1], v[2]));
  }
  return out;
}

// The largest extent of the bounding box / (2^bits - 1): Draco's quantization step.
double step_of(const Arrays& a, int bits) {
  float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
  for (std::size_t i = 0; i < a.xyz.size(); ++i) {
    lo[i % 3] = std::min(lo[i % 3], a.xyz[i]);
    hi[i % 3] = std::max(hi[i % 3], a.xyz[i]);
  }
  const double range = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]});
  return range / (std::ldexp(1.0, bits) - 1.0);
}

// Decoded arrays are well formed: sizes, indices in range, three distinct indices, finite.
void expect_consistent(const Arrays& a) {
  ASSERT_EQ(a.xyz.size() % 3, 0u);
  ASSERT_EQ(a.indices.size() % 3, 0u);
  ASSERT_FALSE(a.indices.empty());
  const std::size_t n = a.xyz.size() / 3;
  for (std::size_t f = 0; f < a.indices.size(); f += 3) {
    for (int k = 0; k < 3; ++k) ASSERT_LT(a.indices[f + k], n);
    ASSERT_NE(a.indices[f], a.indices[f + 1]);
    ASSERT_NE(a.indices[f + 1], a.indices[f + 2]);
    ASSERT_NE(a.indices[f], a.indices[f + 2]);
  }
  for (const float x : a.xyz) ASSERT_TRUE(std::isfinite(x));
}

const Arrays& sentinel() {
  static const Arrays s{{1.0f, 2.0f, 3.0f}, {7, 7, 7}};
  return s;
}

void expect_sentinel(const Arrays& a) {
  EXPECT_EQ(a.xyz, sentinel().xyz);
  EXPECT_EQ(a.indices, sentinel().indices);
}

// A Draco mesh built by hand: POSITION of `type` x `components` (values as floats, cast),
// optionally a TEX_COORD per corner (one point per corner, so every vertex is a seam).
std::string draco_bytes(const Arrays& a, draco::DataType type, int components, int speed,
                        int quantization_bits, bool per_corner_texcoords) {
  const std::size_t n_vertices = a.xyz.size() / 3, n_faces = a.indices.size() / 3;
  const std::size_t n_points = per_corner_texcoords ? 3 * n_faces : n_vertices;
  draco::Mesh mesh;
  mesh.set_num_points(static_cast<std::uint32_t>(n_points));
  draco::GeometryAttribute ga;
  const std::size_t size = draco::DataTypeLength(type);
  ga.Init(draco::GeometryAttribute::POSITION, nullptr, static_cast<std::uint8_t>(components), type,
          false, static_cast<std::int64_t>(size * components), 0);
  const int pos =
      mesh.AddAttribute(ga, !per_corner_texcoords, static_cast<std::uint32_t>(n_vertices));
  std::vector<unsigned char> value(size * components);
  for (std::size_t v = 0; v < n_vertices; ++v) {
    for (int c = 0; c < components; ++c) {
      const float x = a.xyz[3 * v + c];
      if (type == draco::DT_FLOAT32) {
        std::memcpy(&value[size * c], &x, size);
      } else {
        const auto i = static_cast<std::int32_t>(x * 100.0f);
        std::memcpy(&value[size * c], &i, size);
      }
    }
    mesh.attribute(pos)->SetAttributeValue(
        draco::AttributeValueIndex(static_cast<std::uint32_t>(v)), value.data());
  }
  if (per_corner_texcoords) {
    draco::PointAttribute* p = mesh.attribute(pos);
    p->SetExplicitMapping(n_points);
    for (std::size_t corner = 0; corner < n_points; ++corner)
      p->SetPointMapEntry(draco::PointIndex(static_cast<std::uint32_t>(corner)),
                          draco::AttributeValueIndex(a.indices[corner]));
    ga.Init(draco::GeometryAttribute::TEX_COORD, nullptr, 2, draco::DT_FLOAT32, false,
            2 * sizeof(float), 0);
    const int uv = mesh.AddAttribute(ga, true, static_cast<std::uint32_t>(n_points));
    for (std::size_t corner = 0; corner < n_points; ++corner) {
      const float t[2] = {static_cast<float>(corner % 3) * 0.5f,
                          static_cast<float>(corner / 3) / static_cast<float>(n_faces)};
      mesh.attribute(uv)->SetAttributeValue(
          draco::AttributeValueIndex(static_cast<std::uint32_t>(corner)), t);
    }
  }
  mesh.SetNumFaces(n_faces);
  for (std::size_t f = 0; f < n_faces; ++f) {
    draco::Mesh::Face face;
    for (int k = 0; k < 3; ++k)
      face[k] = draco::PointIndex(per_corner_texcoords ? static_cast<std::uint32_t>(3 * f + k)
                                                       : a.indices[3 * f + k]);
    mesh.SetFace(draco::FaceIndex(static_cast<std::uint32_t>(f)), face);
  }
  draco::Encoder encoder;
  encoder.SetSpeedOptions(speed, speed);
  if (quantization_bits > 0)
    encoder.SetAttributeQuantization(draco::GeometryAttribute::POSITION, quantization_bits);
  draco::EncoderBuffer buffer;
  const draco::Status status = encoder.EncodeMeshToBuffer(mesh, &buffer);
  EXPECT_TRUE(status.ok()) << status.error_msg_string();
  return std::string(buffer.data(), buffer.size());
}

// --- round trips --------------------------------------------------------------------------

TEST(MeshCodecRoundTrip, TrianglesSurviveAndPositionsStayWithinHalfAStep) {
  const TriMesh shapes[] = {engine::make_icosphere(3, 1.5f, Vec3(0.3f, -2.0f, 5.0f)),
                            engine::make_torus(24, 12, 2.0f, 0.6f),
                            engine::make_plane(9, 6, 2.0f, 1.5f), engine::make_cube(0.25f)};
  for (const TriMesh& shape : shapes) {
    const Arrays input = arrays_of(shape);
    for (const int bits : {10, 14, 20}) {
      SCOPED_TRACE(std::to_string(shape.n_faces()) + " faces, " + std::to_string(bits) + " bits");
      const Arrays decoded = decode_or_die(encode_or_die(input, bits));
      expect_consistent(decoded);
      ASSERT_EQ(decoded.xyz.size(), input.xyz.size());
      ASSERT_EQ(decoded.indices.size(), input.indices.size());
      double worst = 0.0;
      const std::vector<std::uint32_t> match = match_vertices(decoded, input, &worst);
      EXPECT_EQ(std::set<std::uint32_t>(match.begin(), match.end()).size(), match.size())
          << "two decoded vertices matched one input vertex";
      EXPECT_EQ(triangles(decoded, &match), triangles(input)) << "orientation and triangles kept";
      EXPECT_LE(worst, 0.5 * step_of(input, bits) * 1.001 + 1e-6);
    }
  }
}

TEST(MeshCodecRoundTrip, AnExportedUploadBuildsAValidEngineMesh) {
  // why: the server exports with encode_mesh and must accept its own exports as uploads
  const TriMesh sphere = engine::make_icosphere(4);
  const Arrays decoded = decode_or_die(encode_or_die(arrays_of(sphere), 14));
  TriMesh mesh;
  const engine::Status s = engine::build_mesh(decoded.xyz, decoded.indices, "upload", mesh);
  ASSERT_TRUE(s) << s.message();
  EXPECT_EQ(mesh.n_faces(), sphere.n_faces());
  EXPECT_EQ(mesh.n_vertices(), sphere.n_vertices());
  engine::InvariantOptions options;
  options.expected_euler = 2;
  const engine::InvariantReport report = engine::check_invariants(mesh, options);
  EXPECT_TRUE(report.ok) << report.summary();
}

TEST(MeshCodecRoundTrip, EncodingIsDeterministic) {
  const Arrays input = arrays_of(engine::make_torus(16, 8, 2.0f, 0.5f));
  EXPECT_EQ(encode_or_die(input, 12), encode_or_die(input, 12));
}

// FNV-1a over the bytes: a short stand-in for a whole encoded buffer in an assertion.
std::uint64_t fnv1a(const std::string& bytes) {
  std::uint64_t h = 14695981039346656037ull;
  for (const char c : bytes) h = (h ^ static_cast<unsigned char>(c)) * 1099511628211ull;
  return h;
}

TEST(MeshCodec, EncodedBytesArePinned) {
  // why: the exported bytes are a wire format, and the codec's internals may be refactored;
  // a change that alters one byte must show up here (and be deliberate). An inline
  // octahedron with uneven coordinates (no engine primitive, no libm). Labelled regression
  // (Draco 1.5.5): re-pin only with a wire-format change.
  const Arrays octahedron{{1.0f, 0.1f, -0.2f, -0.9f, 0.0f, 0.3f, 0.05f, 1.1f, 0.0f, 0.0f, -1.2f,
                           0.1f, 0.2f, 0.0f, 0.8f, -0.1f, 0.15f, -1.0f},
                          {0, 2, 4, 2, 1, 4, 1, 3, 4, 3, 0, 4, 2, 0, 5, 1, 2, 5, 3, 1, 5, 0, 3, 5}};
  struct Pin {
    int bits;
    std::size_t size;
    std::uint64_t fnv;
  };
  const Pin pins[] = {{10, 93, 0xce9ca7037e733b5full}, {14, 102, 0x8e11cdd45f5809fbull}};
  for (const Pin& pin : pins) {
    const std::string bytes = encode_or_die(octahedron, pin.bits);
    EXPECT_EQ(bytes.size(), pin.size) << pin.bits << " bits";
    EXPECT_EQ(fnv1a(bytes), pin.fnv) << pin.bits << " bits" << std::hex << ": 0x" << fnv1a(bytes);
  }
}

// --- decode: what uploads may be ------------------------------------------------------------

TEST(MeshCodecDecode, UnquantizedPositionsDecodeBitExactly) {
  // why: "any quantization" includes none; random bit patterns defeat any rounding
  Arrays input = arrays_of(engine::make_icosphere(2));
  std::mt19937 rng(7);
  for (float& x : input.xyz) {
    do {
      x = std::bit_cast<float>(static_cast<std::uint32_t>(rng()));
    } while (!std::isfinite(x));
  }
  for (const int speed : {0, 5, 10}) {
    SCOPED_TRACE(speed);
    const Arrays decoded = decode_or_die(draco_bytes(input, draco::DT_FLOAT32, 3, speed, 0, false));
    ASSERT_EQ(decoded.xyz.size(), input.xyz.size());
    // exact: each decoded vertex is bit-identical to the input vertex it matches
    std::set<std::array<std::uint32_t, 3>> in_bits, out_bits;
    for (std::size_t i = 0; i < input.xyz.size(); i += 3) {
      in_bits.insert({std::bit_cast<std::uint32_t>(input.xyz[i]),
                      std::bit_cast<std::uint32_t>(input.xyz[i + 1]),
                      std::bit_cast<std::uint32_t>(input.xyz[i + 2])});
      out_bits.insert({std::bit_cast<std::uint32_t>(decoded.xyz[i]),
                       std::bit_cast<std::uint32_t>(decoded.xyz[i + 1]),
                       std::bit_cast<std::uint32_t>(decoded.xyz[i + 2])});
    }
    EXPECT_EQ(in_bits, out_bits);
  }
}

TEST(MeshCodecDecode, ChunkBuffersDecodeWithTheirNormalsIgnored) {
  // why: another attribute (here NORMAL, from the chunk codec) and the sequential method
  // (speed 10) must not matter; the explicit grid quantization is "any quantization"
  const TriMesh plane = engine::make_plane(6, 6, 1.0f, 1.0f);
  const Arrays input = arrays_of(plane);
  ChunkData chunk;
  chunk.positions = input.xyz;
  chunk.indices = input.indices;
  for (std::size_t i = 0; i < input.xyz.size() / 3; ++i)
    chunk.normals.insert(chunk.normals.end(), {0, 0, 1});
  const float lo[3] = {-0.5f, -0.5f, 0.0f}, hi[3] = {0.5f, 0.5f, 0.0f};
  const QuantizationGrid grid = grid_for_bounds(lo, hi);
  for (const int speed : {0, 7, 10}) {
    SCOPED_TRACE(speed);
    std::string bytes, error;
    EncodeOptions options;
    options.speed = speed;
    ASSERT_TRUE(encode_chunk(chunk, grid, options, bytes, &error)) << error;
    const Arrays decoded = decode_or_die(bytes);
    ASSERT_EQ(decoded.xyz.size(), input.xyz.size());
    const std::vector<std::uint32_t> match = match_vertices(decoded, input);
    EXPECT_EQ(triangles(decoded, &match), triangles(input));
  }
}

TEST(MeshCodecDecode, TextureSeamsAreWeldedBackIntoOneVertex) {
  // why: Draco makes one point per (position, uv) pair; every corner here has its own uv,
  // so each cube vertex arrives as 4-6 points, and the upload must still be a closed cube
  const TriMesh cube = engine::make_cube();
  const Arrays input = arrays_of(cube);
  for (const int speed : {5, 10}) {
    SCOPED_TRACE(speed);
    const Arrays decoded = decode_or_die(draco_bytes(input, draco::DT_FLOAT32, 3, speed, 14, true));
    EXPECT_EQ(decoded.xyz.size(), input.xyz.size()) << "8 welded vertices";
    EXPECT_EQ(decoded.indices.size(), input.indices.size());
    TriMesh mesh;
    const engine::Status s = engine::build_mesh(decoded.xyz, decoded.indices, "upload", mesh);
    ASSERT_TRUE(s) << s.message();
    engine::InvariantOptions options;
    options.expected_euler = 2;
    EXPECT_TRUE(engine::check_invariants(mesh, options).ok);
  }
}

TEST(MeshCodecDecode, NonManifoldUploadsStayNonManifoldAndBuildMeshRejectsThem) {
  // why: edgebreaker splits a non-manifold vertex into one point per fan (and breaks a
  // non-manifold edge apart); without welding such an upload would slip through as a
  // manifold mesh with coincident vertices
  struct Case {
    const char* why;
    Arrays arrays;
    std::size_t welded_vertices;
  };
  const Case cases[] = {
      {"bowtie: two triangles meeting at one vertex",
       {{0, 0, 0, 1, 0, 0, 1, 1, 0, -1, 0, 0, -1, -1, 0}, {0, 1, 2, 0, 3, 4}},
       5},
      {"fin: three triangles on one edge",
       {{0, 0, 0, 1, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1}, {0, 1, 2, 1, 0, 3, 0, 1, 4}},
       5},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.why);
    const Arrays decoded = decode_or_die(encode_or_die(c.arrays, 14));
    EXPECT_EQ(decoded.xyz.size() / 3, c.welded_vertices);
    EXPECT_EQ(decoded.indices.size(), c.arrays.indices.size());
    TriMesh mesh = engine::make_cube();
    const engine::Status s = engine::build_mesh(decoded.xyz, decoded.indices, "upload", mesh);
    EXPECT_EQ(s.code(), engine::ErrorCode::kInvalidArgument);
    EXPECT_NE(s.message().find("non-manifold"), std::string::npos) << s.message();
    EXPECT_EQ(mesh.n_faces(), 12u) << "out unchanged";
  }
}

TEST(MeshCodecDecode, TrianglesCollapsedByQuantizationAreDropped) {
  // why: two vertices closer than a step decode to one position; the two triangles on
  // their edge collapse (as an edge collapse would remove them) and the rest stays valid
  const TriMesh plane = engine::make_plane(4, 4, 1.0f, 1.0f);
  Arrays input = arrays_of(plane);
  // vertex 6 (interior, row 1) moves next to its neighbour 7, well within a 10-bit step;
  // note: off along y, not x: x = 0 sits exactly on a rounding boundary of the 10-bit grid
  const std::uint32_t moved = 6, target = 7;
  for (int c = 0; c < 3; ++c) input.xyz[3 * moved + c] = input.xyz[3 * target + c];
  input.xyz[3 * moved + 1] += 1e-6f;
  std::size_t on_edge = 0;
  for (std::size_t f = 0; f < input.indices.size(); f += 3) {
    const std::set<std::uint32_t> t(input.indices.begin() + f, input.indices.begin() + f + 3);
    on_edge += t.count(moved) && t.count(target);
  }
  ASSERT_EQ(on_edge, 2u) << "vertices 6 and 7 share an interior edge";
  const Arrays decoded = decode_or_die(encode_or_die(input, 10));
  expect_consistent(decoded);
  EXPECT_EQ(decoded.indices.size(), input.indices.size() - 6);
  EXPECT_EQ(decoded.xyz.size(), input.xyz.size() - 3);
  TriMesh mesh;
  const engine::Status s = engine::build_mesh(decoded.xyz, decoded.indices, "upload", mesh);
  ASSERT_TRUE(s) << s.message();
  // every triangle collapsing: nothing left to upload
  Arrays point = {{0.5f, 0.5f, 0.5f, 0.5f, 0.5f, 0.5f, 0.5f, 0.5f, 0.5f}, {0, 1, 2}};
  Arrays out = sentinel();
  std::string error;
  EXPECT_FALSE(decode_mesh(encode_or_die(point, 10), out.xyz, out.indices, 100, &error));
  EXPECT_NE(error.find("no triangles"), std::string::npos) << error;
  expect_sentinel(out);
}

// --- decode: untrusted bytes ----------------------------------------------------------------

TEST(MeshCodecDecode, RefusesWhatIsNotATriangularMeshWithFloatPositions) {
  const Arrays tet = {{0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1}, {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3}};
  const std::string good = encode_or_die(tet, 12);
  const auto with_byte = [&](std::size_t at, char value) {
    std::string s = good;
    s[at] = value;
    return s;
  };
  // a point cloud, as Draco writes one
  std::string point_cloud;
  {
    draco::PointCloud pc;
    pc.set_num_points(4);
    draco::GeometryAttribute ga;
    ga.Init(draco::GeometryAttribute::POSITION, nullptr, 3, draco::DT_FLOAT32, false,
            3 * sizeof(float), 0);
    const int pos = pc.AddAttribute(ga, true, 4);
    for (std::uint32_t i = 0; i < 4; ++i)
      pc.attribute(pos)->SetAttributeValue(draco::AttributeValueIndex(i), &tet.xyz[3 * i]);
    draco::Encoder encoder;
    draco::EncoderBuffer buffer;
    ASSERT_TRUE(encoder.EncodePointCloudToBuffer(pc, &buffer).ok());
    point_cloud.assign(buffer.data(), buffer.size());
  }
  struct Case {
    const char* why;
    std::string bytes;
    const char* message;
  };
  const Case cases[] = {
      {"empty", "", "empty"},
      {"too short", "DRACO", "not a Draco buffer"},
      {"bad magic", with_byte(0, 'X'), "not a Draco buffer"},
      {"bitstream 1.2", with_byte(5, '\x01'), "bitstream version 1.2"},
      {"bitstream 2.3", with_byte(6, '\x03'), "bitstream version 2.3"},
      {"point cloud (header)", with_byte(7, '\x00'), "point cloud"},
      {"point cloud (Draco's)", point_cloud, "point cloud"},
      {"unknown geometry type", with_byte(7, '\x05'), "not a triangular mesh"},
      {"unknown method", with_byte(8, '\x02'), "encoding method"},
      {"metadata flag", with_byte(10, '\x80'), "metadata"},
      {"integer positions", draco_bytes(tet, draco::DT_INT32, 3, 10, 0, false), "float32 x3"},
      {"2-component positions", draco_bytes(tet, draco::DT_FLOAT32, 2, 10, 0, false), "float32 x3"},
      {"cut after the header", good.substr(0, 12), "truncated Draco connectivity header"},
  };
  for (const Case& c : cases) {
    Arrays out = sentinel();
    std::string error;
    EXPECT_FALSE(decode_mesh(c.bytes, out.xyz, out.indices, 100, &error)) << c.why;
    EXPECT_NE(error.find(c.message), std::string::npos) << c.why << ": " << error;
    expect_sentinel(out);
  }
  // a null error pointer is allowed
  Arrays out;
  EXPECT_FALSE(decode_mesh("DRACO", out.xyz, out.indices, 100, nullptr));
}

TEST(MeshCodecDecode, HeaderCountsOverTheLimitAreRefusedBeforeDecoding) {
  // why: Draco sizes its tables from these counts; a 20-byte upload must not make the
  // decoder allocate gigabytes, whatever max_faces the caller allows
  const std::string seq_header("DRACO\x02\x02\x01\x00\x00\x00", 11);
  const std::string eb_header("DRACO\x02\x02\x01\x01\x00\x00", 11);
  const std::string huge("\xff\xff\xff\xff\x0f", 5);  // varint 2^32 - 1
  const std::string cases[] = {
      seq_header + "\x01" + huge,                                 // 1 face, 4G points
      seq_header + huge + "\x03",                                 // 4G faces
      eb_header + std::string("\x00", 1) + "\x03" + huge,         // 3 vertices, 4G faces
      eb_header + std::string("\x00", 1) + huge + "\x01",         // 4G vertices
      eb_header + std::string("\x00\x03\x01\x00\x01", 5) + huge,  // 4G split symbols
  };
  for (const std::string& bytes : cases) {
    Arrays out = sentinel();
    std::string error;
    EXPECT_FALSE(
        decode_mesh(bytes + std::string(32, '\0'), out.xyz, out.indices, 1'000'000, &error));
    EXPECT_NE(error.find("limit"), std::string::npos) << error;
    expect_sentinel(out);
  }
  // the caller's limit: a real 1280-face sphere against 1279 and 1280
  const std::string sphere = encode_or_die(arrays_of(engine::make_icosphere(3)), 14);
  Arrays out = sentinel();
  std::string error;
  EXPECT_FALSE(decode_mesh(sphere, out.xyz, out.indices, 1279, &error));
  EXPECT_NE(error.find("limit"), std::string::npos) << error;
  expect_sentinel(out);
  EXPECT_TRUE(decode_mesh(sphere, out.xyz, out.indices, 1280, &error)) << error;
  EXPECT_EQ(out.indices.size(), 3u * 1280);
}

TEST(MeshCodecDecode, EveryTruncatedPrefixFailsCleanly) {
  // why: an upload cut short must be refused, never crash (runs under ASan + UBSan in CI)
  const Arrays input = arrays_of(engine::make_icosphere(2));
  const std::string buffers[] = {encode_or_die(input, 14),
                                 draco_bytes(input, draco::DT_FLOAT32, 3, 10, 0, false),
                                 draco_bytes(input, draco::DT_FLOAT32, 3, 0, 11, true)};
  for (const std::string& bytes : buffers) {
    int accepted = 0;
    for (std::size_t n = 0; n < bytes.size(); ++n) {
      const std::string prefix = bytes.substr(0, n);  // its own allocation: ASan sees overreads
      Arrays out = sentinel();
      std::string error;
      if (decode_mesh(prefix, out.xyz, out.indices, 1u << 20, &error)) {
        ++accepted;
        ADD_FAILURE() << "prefix of " << n << "/" << bytes.size() << " bytes decoded";
      } else {
        EXPECT_FALSE(error.empty());
        expect_sentinel(out);
      }
    }
    EXPECT_EQ(accepted, 0);
  }
}

TEST(MeshCodecDecode, MutatedBuffersFailOrDecodeConsistently) {
  // why: bit flips reach deep into Draco; a flip may still give a valid (different) mesh,
  // which must then be well formed
  const std::string bytes = encode_or_die(arrays_of(engine::make_icosphere(2)), 14);
  std::mt19937 rng(99);
  int accepted = 0;
  for (int round = 0; round < 1500; ++round) {
    std::string m = bytes;
    const int flips = 1 + round % 3;
    for (int k = 0; k < flips; ++k) {
      const std::size_t at = rng() % m.size();
      m[at] = static_cast<char>(m[at] ^ (1 << (rng() % 8)));
    }
    Arrays out = sentinel();
    std::string error;
    if (decode_mesh(m, out.xyz, out.indices, 1u << 20, &error)) {
      ++accepted;
      expect_consistent(out);
    } else {
      EXPECT_FALSE(error.empty());
      expect_sentinel(out);
    }
  }
  std::printf("[ info ] %d of 1500 mutated buffers still decoded\n", accepted);
}

// --- encode rejects -------------------------------------------------------------------------

TEST(MeshCodecEncode, RejectsMalformedInputAndLeavesOutputUnchanged) {
  const Arrays good = arrays_of(engine::make_cube());
  Arrays nan = good;
  nan.xyz[4] = std::numeric_limits<float>::quiet_NaN();
  Arrays inf = good;
  inf.xyz[0] = std::numeric_limits<float>::infinity();
  Arrays out_of_range = good;
  out_of_range.indices[5] = 8;
  Arrays repeated = good;
  repeated.indices[2] = repeated.indices[0];
  Arrays ragged_xyz = good;
  ragged_xyz.xyz.pop_back();
  Arrays ragged_indices = good;
  ragged_indices.indices.pop_back();
  struct Case {
    const char* why;
    Arrays arrays;
    int bits;
    const char* message;
  };
  const Case cases[] = {
      {"0 bits", good, 0, "position bits 0"},
      {"31 bits", good, 31, "position bits 31"},
      {"NaN", nan, 14, "vertex 1 has a non-finite position"},
      {"infinity", inf, 14, "vertex 0 has a non-finite position"},
      {"index out of range", out_of_range, 14, "triangle 1 has an index"},
      {"repeated index", repeated, 14, "triangle 0 repeats a vertex index"},
      {"positions not xyz", ragged_xyz, 14, "not a multiple of 3"},
      {"indices not triples", ragged_indices, 14, "not a multiple of 3"},
      {"no triangles", {good.xyz, {}}, 14, "no triangles"},
  };
  for (const Case& c : cases) {
    std::string bytes = "unchanged", error;
    EXPECT_FALSE(encode_mesh(c.arrays.xyz, c.arrays.indices, c.bits, bytes, &error)) << c.why;
    EXPECT_NE(error.find(c.message), std::string::npos) << c.why << ": " << error;
    EXPECT_EQ(bytes, "unchanged") << c.why;
  }
  std::string bytes;
  EXPECT_FALSE(encode_mesh(nan.xyz, nan.indices, 14, bytes, nullptr));
  for (const int bits : {1, 30})
    EXPECT_TRUE(encode_mesh(good.xyz, good.indices, bits, bytes, nullptr)) << bits;
}

}  // namespace
}  // namespace sculpt::codec
