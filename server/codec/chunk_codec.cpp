#include "codec/chunk_codec.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <tuple>
#include <utility>

#include "codec/draco_support.h"

namespace sculpt::codec {
namespace {

using internal::set_error;

bool all_finite(const std::vector<float>& values) {
  return std::all_of(values.begin(), values.end(), [](float v) { return std::isfinite(v); });
}

// --- the header check ------------------------------------------------------------------

// The guard of draco_support.h against the chunk limits; chunks are written as 2.2 meshes
// without metadata, so anything else is refused before Draco reads it.
bool check_header(std::string_view bytes, std::string* error) {
  internal::DracoFixedHeader h;
  return internal::read_fixed_header(bytes, h, error) &&
         internal::check_mesh_version(h, "chunks are written as 2.2", error) &&
         internal::check_triangular_mesh(h, error) &&
         internal::check_no_flags(h, "chunks carry no metadata", error) &&
         internal::check_connectivity_counts(
             bytes, h.method, {kMaxChunkFaces, kMaxChunkPoints, "the chunk limit"}, error);
}

// Copies one float32 x3 attribute out per point; false if it is not one.
bool read_attribute(const draco::Mesh& mesh, draco::GeometryAttribute::Type type, const char* name,
                    std::vector<float>& values, std::string* error) {
  const draco::PointAttribute* attr = internal::float3_attribute(mesh, type, name, error);
  if (attr == nullptr) return false;
  const std::size_t n = mesh.num_points();
  values.resize(3 * n);
  std::array<float, 3> v;
  for (std::size_t i = 0; i < n; ++i) {
    const draco::AttributeValueIndex avi =
        attr->mapped_index(draco::PointIndex(static_cast<std::uint32_t>(i)));
    if (!internal::read_float3(*attr, avi, name, v, error)) return false;
    std::memcpy(&values[3 * i], v.data(), sizeof(v));
  }
  return true;
}

bool decode_unchecked(std::string_view bytes, DecodedChunk& out, std::string* error) {
  const std::unique_ptr<draco::Mesh> mesh = internal::decode_draco_mesh(bytes, error);
  if (mesh == nullptr) return false;
  const std::size_t n_points = mesh->num_points();
  const std::size_t n_faces = mesh->num_faces();
  if (n_points > kMaxChunkPoints || n_faces > kMaxChunkFaces) {
    set_error(error, "decoded mesh has " + std::to_string(n_faces) + " faces and " +
                         std::to_string(n_points) + " points, over the chunk limit");
    return false;
  }

  DecodedChunk result;
  if (!read_attribute(*mesh, draco::GeometryAttribute::POSITION, "POSITION", result.positions,
                      error) ||
      !read_attribute(*mesh, draco::GeometryAttribute::NORMAL, "NORMAL", result.normals, error)) {
    return false;
  }
  result.indices.resize(3 * n_faces);
  for (std::size_t f = 0; f < n_faces; ++f) {
    const draco::Mesh::Face& face = mesh->face(draco::FaceIndex(static_cast<std::uint32_t>(f)));
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t index = face[k].value();
      if (index >= n_points) {
        set_error(error, "decoded triangle " + std::to_string(f) + " has index " +
                             std::to_string(index) + " >= point count " + std::to_string(n_points));
        return false;
      }
      result.indices[3 * f + k] = index;
    }
  }
  out = std::move(result);
  return true;
}

// --- checksums ---------------------------------------------------------------------------

constexpr std::uint64_t kFnvOffset = 14695981039346656037ull;
constexpr std::uint64_t kFnvPrime = 1099511628211ull;

// splitmix64's finalizer: a bijection on 64 bits with full avalanche
std::uint64_t mix64(std::uint64_t z) {
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

constexpr int kWordsPerCorner = 6;  // position xyz, normal xyz (float bit patterns)
using Corner = std::array<std::uint32_t, kWordsPerCorner>;

Corner corner_words(const DecodedChunk& chunk, std::uint32_t vertex) {
  Corner c;
  std::memcpy(c.data(), &chunk.positions[3 * std::size_t{vertex}], 3 * sizeof(float));
  std::memcpy(c.data() + 3, &chunk.normals[3 * std::size_t{vertex}], 3 * sizeof(float));
  return c;
}

// FNV-1a over 64-bit words (each word a pair of float bit patterns, so the value, not the
// byte order, is hashed), then avalanched
std::uint64_t triangle_hash(const Corner& a, const Corner& b, const Corner& c) {
  std::uint64_t h = kFnvOffset;
  for (const Corner* corner : {&a, &b, &c}) {
    for (int k = 0; k < kWordsPerCorner; k += 2) {
      const std::uint64_t word = (*corner)[k] | (std::uint64_t{(*corner)[k + 1]} << 32);
      h = (h ^ word) * kFnvPrime;
    }
  }
  return mix64(h);
}

}  // namespace

// --- ChunkEncoder ---------------------------------------------------------------------------

struct ChunkEncoder::Impl {
  draco::Encoder encoder;
};

ChunkEncoder::ChunkEncoder(const QuantizationGrid& grid, const EncodeOptions& options)
    : grid_(grid), options_(options), impl_(std::make_unique<Impl>()) {
  // note: configured once; an invalid grid or speed is reported by encode(), not here
  if (!is_valid(grid_) || options_.speed < 0 || options_.speed > 10) return;
  draco::Encoder& enc = impl_->encoder;
  enc.SetSpeedOptions(options_.speed, options_.speed);
  // note: explicit quantization on the session grid, never Draco's per-chunk bounding box:
  // this is what makes shared chunk-boundary vertices decode bit-identically
  enc.SetAttributeExplicitQuantization(draco::GeometryAttribute::POSITION, grid_.position_bits, 3,
                                       grid_.origin, grid_.range);
  enc.SetAttributeQuantization(draco::GeometryAttribute::NORMAL, grid_.normal_bits);
}

ChunkEncoder::~ChunkEncoder() = default;
ChunkEncoder::ChunkEncoder(ChunkEncoder&&) noexcept = default;
ChunkEncoder& ChunkEncoder::operator=(ChunkEncoder&&) noexcept = default;

bool ChunkEncoder::encode(const ChunkData& chunk, std::string& out_bytes, std::string* error) {
  // validate everything up front: a rejected chunk leaves out_bytes as it was
  if (!impl_) {
    set_error(error, "encoder was moved from");
    return false;
  }
  if (!is_valid(grid_)) {
    set_error(error,
              "invalid quantization grid (non-finite origin, range <= 0 or bits out of range)");
    return false;
  }
  if (options_.speed < 0 || options_.speed > 10) {
    set_error(error, "encode speed " + std::to_string(options_.speed) + " outside [0, 10]");
    return false;
  }
  if (!internal::check_multiple_of_3(chunk.positions.size(), "positions", error)) return false;
  if (chunk.normals.size() != chunk.positions.size()) {
    set_error(error, "normals size " + std::to_string(chunk.normals.size()) +
                         " differs from positions size " + std::to_string(chunk.positions.size()));
    return false;
  }
  if (!internal::check_multiple_of_3(chunk.indices.size(), "indices", error)) return false;
  const std::size_t n_points = chunk.positions.size() / 3;
  const std::size_t n_faces = chunk.indices.size() / 3;
  if (n_faces == 0 || n_points == 0) {
    set_error(error, "chunk has no triangles");
    return false;
  }
  if (n_points > kMaxChunkPoints || n_faces > kMaxChunkFaces) {
    set_error(error, "chunk has " + std::to_string(n_faces) + " faces and " +
                         std::to_string(n_points) + " points, over the chunk limit");
    return false;
  }
  if (!internal::check_triangles(chunk.indices, n_points, error)) return false;
  if (!all_finite(chunk.positions) || !all_finite(chunk.normals)) {
    set_error(error, "chunk has a non-finite position or normal");
    return false;
  }
  for (std::size_t i = 0; i < n_points; ++i) {
    const float* p = &chunk.positions[3 * i];
    if (!contains(grid_, p[0], p[1], p[2])) {
      set_error(error, "vertex " + std::to_string(i) + " lies outside the quantization grid");
      return false;
    }
  }

  return internal::contain_draco_exceptions(internal::DracoCall::kEncode, "chunk", error, [&] {
    draco::EncoderBuffer buffer;
    if (!internal::encode_draco_mesh(impl_->encoder,
                                     {chunk.positions, chunk.normals, chunk.indices},
                                     "Draco could not add the mesh attributes", buffer, error)) {
      return false;
    }
    if (buffer.size() > kMaxEncodedChunkBytes) {
      set_error(error, "encoded chunk is " + std::to_string(buffer.size()) +
                           " bytes, over the limit of " + std::to_string(kMaxEncodedChunkBytes));
      return false;
    }
    out_bytes.assign(buffer.data(), buffer.size());
    return true;
  });
}

bool encode_chunk(const ChunkData& chunk, const QuantizationGrid& grid,
                  const EncodeOptions& options, std::string& out_bytes, std::string* error) {
  ChunkEncoder encoder(grid, options);
  return encoder.encode(chunk, out_bytes, error);
}

// --- quantized geometry hash ----------------------------------------------------------

std::uint64_t quantized_geometry_hash(const ChunkData& chunk, const QuantizationGrid& grid) {
  // note: the same steps as Draco's AttributeQuantizationTransform (explicit origin and
  // range) and AttributeOctahedronTransform, which ChunkEncoder configures
  draco::Quantizer quantizer;
  quantizer.Init(grid.range,
                 static_cast<std::int32_t>((std::uint32_t{1} << grid.position_bits) - 1));
  draco::OctahedronToolBox octahedron;
  (void)octahedron.SetQuantizationBits(grid.normal_bits);
  std::uint64_t h = kFnvOffset;
  const auto add = [&h](std::uint64_t word) { h = (h ^ word) * kFnvPrime; };
  const std::size_t n_points = std::min(chunk.positions.size(), chunk.normals.size()) / 3;
  add(n_points);
  for (std::size_t i = 0; i < n_points; ++i) {
    const float* p = &chunk.positions[3 * i];
    std::uint64_t q[3];
    for (int k = 0; k < 3; ++k)
      q[k] = static_cast<std::uint32_t>(quantizer.QuantizeFloat(p[k] - grid.origin[k]));
    std::int32_t s = 0, t = 0;
    octahedron.FloatVectorToQuantizedOctahedralCoords(&chunk.normals[3 * i], &s, &t);
    add(q[0] | (q[1] << 32));
    add(q[2] | (std::uint64_t{static_cast<std::uint32_t>(s)} << 32));
    add(static_cast<std::uint32_t>(t));
  }
  add(chunk.indices.size());
  for (std::size_t i = 0; i + 1 < chunk.indices.size(); i += 2)
    add(chunk.indices[i] | (std::uint64_t{chunk.indices[i + 1]} << 32));
  if (chunk.indices.size() % 2 == 1) add(chunk.indices.back());
  return mix64(h);
}

// --- decode -----------------------------------------------------------------------------

bool decode_chunk(std::string_view bytes, DecodedChunk& out, std::string* error) {
  if (bytes.empty()) {
    set_error(error, "empty chunk buffer");
    return false;
  }
  if (bytes.size() > kMaxEncodedChunkBytes) {
    set_error(error, "chunk buffer of " + std::to_string(bytes.size()) +
                         " bytes is over the limit of " + std::to_string(kMaxEncodedChunkBytes));
    return false;
  }
  if (!check_header(bytes, error)) return false;
  return internal::contain_draco_exceptions(internal::DracoCall::kDecode, "chunk", error,
                                            [&] { return decode_unchecked(bytes, out, error); });
}

// --- checksums ---------------------------------------------------------------------------

std::uint64_t geometry_checksum(const DecodedChunk& chunk) {
  const std::size_t n_points = std::min(chunk.positions.size(), chunk.normals.size()) / 3;
  std::uint64_t sum = 0, count = 0;
  for (std::size_t f = 0; f + 2 < chunk.indices.size(); f += 3) {
    const std::uint32_t a = chunk.indices[f], b = chunk.indices[f + 1], c = chunk.indices[f + 2];
    if (a >= n_points || b >= n_points || c >= n_points) continue;
    const Corner ca = corner_words(chunk, a), cb = corner_words(chunk, b),
                 cc = corner_words(chunk, c);
    // rotate to the smallest of the three rotations (orientation kept); note: the smallest
    // rotation, not "smallest corner first", so that a triangle with two equal corners still
    // has one canonical form
    const auto less = [](const Corner& x0, const Corner& x1, const Corner& x2, const Corner& y0,
                         const Corner& y1,
                         const Corner& y2) { return std::tie(x0, x1, x2) < std::tie(y0, y1, y2); };
    const Corner *r0 = &ca, *r1 = &cb, *r2 = &cc;
    if (less(cb, cc, ca, *r0, *r1, *r2)) r0 = &cb, r1 = &cc, r2 = &ca;
    if (less(cc, ca, cb, *r0, *r1, *r2)) r0 = &cc, r1 = &ca, r2 = &cb;
    // note: a sum is independent of triangle order and, unlike xor, does not cancel a
    // triangle that appears twice
    sum += triangle_hash(*r0, *r1, *r2);
    ++count;
  }
  return mix64(mix64(sum) ^ (count * kFnvPrime));
}

std::uint64_t replica_checksum(const std::map<std::uint32_t, std::uint64_t>& checksum_by_chunk) {
  // note: std::map iterates by increasing chunk id, so the order is fixed
  std::uint64_t h = kFnvOffset;
  for (const auto& [chunk_id, checksum] : checksum_by_chunk) {
    h = (h ^ chunk_id) * kFnvPrime;
    h = (h ^ checksum) * kFnvPrime;
  }
  return mix64(h ^ (checksum_by_chunk.size() * kFnvPrime));
}

std::uint64_t replica_checksum(const std::map<std::uint32_t, DecodedChunk>& chunks) {
  std::map<std::uint32_t, std::uint64_t> checksums;
  for (const auto& [chunk_id, chunk] : chunks)
    checksums.emplace_hint(checksums.end(), chunk_id, geometry_checksum(chunk));
  return replica_checksum(checksums);
}

}  // namespace sculpt::codec
