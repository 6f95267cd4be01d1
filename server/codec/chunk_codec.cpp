#include "codec/chunk_codec.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <exception>
#include <new>
#include <tuple>
#include <utility>

#include "codec/draco_header.h"

namespace sculpt::codec {
namespace {

void set_error(std::string* error, std::string message) {
  if (error) *error = std::move(message);
}

bool all_finite(const std::vector<float>& values) {
  return std::all_of(values.begin(), values.end(), [](float v) { return std::isfinite(v); });
}

// --- the header check ------------------------------------------------------------------

// The guard of draco_header.h against the chunk limits; chunks are written as 2.2 meshes
// without metadata, so anything else is refused before Draco reads it.
bool check_header(std::string_view bytes, std::string* error) {
  internal::DracoFixedHeader h;
  if (!internal::read_fixed_header(bytes, h, error)) return false;
  if (h.major != draco::kDracoMeshBitstreamVersionMajor ||
      h.minor != draco::kDracoMeshBitstreamVersionMinor) {
    set_error(error, "unsupported Draco bitstream version " + std::to_string(h.major) + "." +
                         std::to_string(h.minor) + " (chunks are written as 2.2)");
    return false;
  }
  if (h.type != draco::TRIANGULAR_MESH) {
    set_error(error,
              "Draco buffer is not a triangular mesh (geometry type " + std::to_string(h.type) + ")");
    return false;
  }
  if (h.flags != 0) {
    set_error(error, "Draco buffer has header flags " + std::to_string(h.flags) +
                         " (chunks carry no metadata)");
    return false;
  }
  internal::DracoCounts counts;
  if (!internal::read_connectivity_counts(bytes, h.method, counts, error)) return false;
  if (counts.num_faces > kMaxChunkFaces || counts.num_points > kMaxChunkPoints) {
    set_error(error, "Draco header counts " + std::to_string(counts.num_faces) + " faces and " +
                         std::to_string(counts.num_points) + " points, over the chunk limit of " +
                         std::to_string(kMaxChunkFaces) + " faces, " +
                         std::to_string(kMaxChunkPoints) + " points");
    return false;
  }
  return true;
}

// Copies one float32 x3 attribute out per point; false if it is not one.
bool read_attribute(const draco::Mesh& mesh, draco::GeometryAttribute::Type type, const char* name,
                    std::vector<float>& values, std::string* error) {
  const draco::PointAttribute* attr = mesh.GetNamedAttribute(type);
  if (attr == nullptr) {
    set_error(error, std::string("decoded mesh has no ") + name + " attribute");
    return false;
  }
  if (attr->data_type() != draco::DT_FLOAT32 || attr->num_components() != 3) {
    set_error(error, std::string("decoded ") + name + " attribute is not float32 x3");
    return false;
  }
  const std::size_t n = mesh.num_points();
  if (!attr->is_mapping_identity() && attr->indices_map_size() < n) {
    set_error(error, std::string("decoded ") + name + " attribute maps too few points");
    return false;
  }
  values.resize(3 * n);
  std::array<float, 3> v;
  for (std::size_t i = 0; i < n; ++i) {
    const draco::AttributeValueIndex avi =
        attr->mapped_index(draco::PointIndex(static_cast<std::uint32_t>(i)));
    // note: GetValue with an output array checks the read against the buffer size
    if (avi.value() >= attr->size() || !attr->GetValue<float, 3>(avi, &v)) {
      set_error(error, std::string("decoded ") + name + " attribute index out of range");
      return false;
    }
    if (!std::isfinite(v[0]) || !std::isfinite(v[1]) || !std::isfinite(v[2])) {
      set_error(error, std::string("decoded ") + name + " attribute has a non-finite value");
      return false;
    }
    std::memcpy(&values[3 * i], v.data(), sizeof(v));
  }
  return true;
}

bool decode_unchecked(std::string_view bytes, DecodedChunk& out, std::string* error) {
  const std::unique_ptr<draco::Mesh> mesh = internal::decode_draco_mesh(bytes, error);
  if (mesh == nullptr) return false;
  const std::size_t n_points = mesh->num_points();
  const std::size_t n_faces = mesh->num_faces();
  if (n_faces == 0) {
    set_error(error, "decoded mesh has no triangles");
    return false;
  }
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
  if (chunk.positions.size() % 3 != 0) {
    set_error(error, "positions size " + std::to_string(chunk.positions.size()) +
                         " is not a multiple of 3");
    return false;
  }
  if (chunk.normals.size() != chunk.positions.size()) {
    set_error(error, "normals size " + std::to_string(chunk.normals.size()) +
                         " differs from positions size " + std::to_string(chunk.positions.size()));
    return false;
  }
  if (chunk.indices.size() % 3 != 0) {
    set_error(error,
              "indices size " + std::to_string(chunk.indices.size()) + " is not a multiple of 3");
    return false;
  }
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
  for (std::size_t f = 0; f < n_faces; ++f) {
    const std::uint32_t a = chunk.indices[3 * f], b = chunk.indices[3 * f + 1],
                        c = chunk.indices[3 * f + 2];
    if (a >= n_points || b >= n_points || c >= n_points) {
      set_error(error, "triangle " + std::to_string(f) + " has an index >= vertex count " +
                           std::to_string(n_points));
      return false;
    }
    if (a == b || b == c || a == c) {
      set_error(error, "triangle " + std::to_string(f) + " repeats a vertex index");
      return false;
    }
  }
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

  try {
    // build the Draco mesh: one point per vertex, identity-mapped attributes
    draco::Mesh mesh;
    mesh.set_num_points(static_cast<std::uint32_t>(n_points));
    draco::GeometryAttribute ga;
    ga.Init(draco::GeometryAttribute::POSITION, nullptr, 3, draco::DT_FLOAT32, false,
            3 * sizeof(float), 0);
    const int pos_id = mesh.AddAttribute(ga, true, static_cast<std::uint32_t>(n_points));
    ga.Init(draco::GeometryAttribute::NORMAL, nullptr, 3, draco::DT_FLOAT32, false,
            3 * sizeof(float), 0);
    const int nrm_id = mesh.AddAttribute(ga, true, static_cast<std::uint32_t>(n_points));
    if (pos_id < 0 || nrm_id < 0) {
      set_error(error, "Draco could not add the mesh attributes");
      return false;
    }
    mesh.attribute(pos_id)->buffer()->Write(0, chunk.positions.data(),
                                            chunk.positions.size() * sizeof(float));
    mesh.attribute(nrm_id)->buffer()->Write(0, chunk.normals.data(),
                                            chunk.normals.size() * sizeof(float));
    mesh.SetNumFaces(n_faces);
    for (std::size_t f = 0; f < n_faces; ++f) {
      mesh.SetFace(
          draco::FaceIndex(static_cast<std::uint32_t>(f)),
          {draco::PointIndex(chunk.indices[3 * f]), draco::PointIndex(chunk.indices[3 * f + 1]),
           draco::PointIndex(chunk.indices[3 * f + 2])});
    }

    draco::EncoderBuffer buffer;
    const draco::Status status = impl_->encoder.EncodeMeshToBuffer(mesh, &buffer);
    if (!status.ok()) {
      set_error(error, std::string("Draco encode failed: ") + status.error_msg_string());
      return false;
    }
    if (buffer.size() > kMaxEncodedChunkBytes) {
      set_error(error, "encoded chunk is " + std::to_string(buffer.size()) +
                           " bytes, over the limit of " + std::to_string(kMaxEncodedChunkBytes));
      return false;
    }
    out_bytes.assign(buffer.data(), buffer.size());
    return true;
  } catch (const std::bad_alloc&) {
    set_error(error, "out of memory while encoding a chunk");
    return false;
  } catch (const std::exception& e) {
    set_error(error, std::string("Draco encode threw: ") + e.what());
    return false;
  }
}

bool encode_chunk(const ChunkData& chunk, const QuantizationGrid& grid,
                  const EncodeOptions& options, std::string& out_bytes, std::string* error) {
  ChunkEncoder encoder(grid, options);
  return encoder.encode(chunk, out_bytes, error);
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
  try {
    return decode_unchecked(bytes, out, error);
  } catch (const std::bad_alloc&) {
    set_error(error, "out of memory while decoding a chunk");
    return false;
  } catch (const std::exception& e) {
    // note: e.g. std::length_error from a vector sized by a corrupt count
    set_error(error, std::string("Draco decode threw: ") + e.what());
    return false;
  }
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
