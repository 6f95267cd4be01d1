#include "engine/mesh/mesh_bytes.h"

#include <cassert>
#include <cstdint>
#include <vector>

#include "engine/mesh/io/mesh_sink.h"
#include "engine/mesh/io/support.h"

namespace sculpt::engine {
namespace {

using io::append_le;
using io::at;
using io::load_le;

constexpr std::string_view kMagic = "SCLPMSH1";
constexpr std::size_t kHeaderBytes = 8 + 4 + 4;
constexpr std::size_t kChecksumBytes = 8;
constexpr std::string_view kWhere = "mesh bytes";

std::uint64_t fnv1a64(std::string_view bytes) {
  std::uint64_t h = 14695981039346656037ull;
  for (const char c : bytes) {
    h ^= static_cast<unsigned char>(c);
    h *= 1099511628211ull;
  }
  return h;
}

}  // namespace

std::string encode_mesh_bytes(const TriMesh& mesh) {
  assert(io::check_compacted(mesh).is_ok());
  // note: deleted elements (a broken precondition) are skipped and the rest renumbered, as
  // export_mesh() does, so the bytes always describe a well-formed mesh
  std::vector<std::uint32_t> remap(mesh.n_vertices());
  std::uint32_t n_vertices = 0, n_faces = 0;
  for (const auto v : mesh.vertices()) remap[static_cast<std::size_t>(v.idx())] = n_vertices++;
  for (const auto f : mesh.faces()) (void)f, ++n_faces;

  std::string out;
  out.reserve(kHeaderBytes + 12 * std::size_t{n_vertices} + 12 * std::size_t{n_faces} +
              kChecksumBytes);
  out.append(kMagic);
  append_le(out, n_vertices);
  append_le(out, n_faces);
  for (const auto v : mesh.vertices()) {
    const Vec3& p = mesh.point(v);
    for (int c = 0; c < 3; ++c) append_le(out, p[c]);
  }
  // note: corners from the face's halfedge, in order: add_face(a, b, c) sets the face's
  // halfedge to c -> a, so decoding reproduces halfedge_handle(f)
  for (const auto f : mesh.faces())
    for (const VertexHandle v : face_vertices(mesh, f))
      append_le(out, remap[static_cast<std::size_t>(v.idx())]);
  append_le(out, fnv1a64(out));
  return out;
}

Status decode_mesh_bytes(std::string_view bytes, TriMesh& out, const MeshLimits& limits) {
  const std::string where(kWhere);
  if (bytes.size() < kHeaderBytes + kChecksumBytes)
    return invalid_argument(where + ": truncated (" + std::to_string(bytes.size()) +
                            " bytes, fewer than the " +
                            std::to_string(kHeaderBytes + kChecksumBytes) + " of an empty mesh)");
  if (bytes.substr(0, kMagic.size()) != kMagic)
    return invalid_argument(where + ": bad magic (not SCLPMSH1 mesh bytes)");
  const auto n_vertices = load_le<std::uint32_t>(bytes.data() + 8);
  const auto n_faces = load_le<std::uint32_t>(bytes.data() + 12);
  if (n_vertices > limits.max_input_vertices)
    return invalid_argument(where + ": declares " + std::to_string(n_vertices) +
                            " vertices, more than the limit " +
                            std::to_string(limits.max_input_vertices));
  if (n_faces > limits.max_input_faces)
    return invalid_argument(where + ": declares " + std::to_string(n_faces) +
                            " faces, more than the limit " +
                            std::to_string(limits.max_input_faces));
  // note: 64-bit arithmetic; counts below 2^32 cannot overflow it
  const std::uint64_t expected =
      kHeaderBytes + std::uint64_t{12} * n_vertices + std::uint64_t{12} * n_faces + kChecksumBytes;
  if (bytes.size() < expected)
    return invalid_argument(where + ": truncated (" + std::to_string(bytes.size()) + " of the " +
                            std::to_string(expected) + " bytes " + std::to_string(n_vertices) +
                            " vertices and " + std::to_string(n_faces) + " faces take)");
  if (bytes.size() > expected)
    return invalid_argument(where + ": " + std::to_string(bytes.size() - expected) +
                            " unexpected bytes after the checksum");
  const std::size_t body = bytes.size() - kChecksumBytes;
  const auto stored = load_le<std::uint64_t>(bytes.data() + body);
  if (const std::uint64_t computed = fnv1a64(bytes.substr(0, body)); computed != stored)
    return invalid_argument(where + ": checksum mismatch (corrupt data)");

  io::MeshSink sink(limits);
  sink.reserve(n_vertices, n_faces);
  const char* p = bytes.data() + kHeaderBytes;
  for (std::uint32_t v = 0; v < n_vertices; ++v, p += 12) {
    const Vec3 point(load_le<float>(p), load_le<float>(p + 4), load_le<float>(p + 8));
    if (Status s = sink.add_vertex(point); !s)
      return at(where + ": vertex " + std::to_string(v), s);
  }
  std::vector<std::int64_t> face(3);
  for (std::uint32_t f = 0; f < n_faces; ++f, p += 12) {
    for (int k = 0; k < 3; ++k) {
      face[k] = load_le<std::uint32_t>(p + 4 * k);
      if (face[k] >= n_vertices)
        return invalid_argument(where + ": face " + std::to_string(f) + ": vertex index " +
                                std::to_string(face[k]) + " out of range (" +
                                std::to_string(n_vertices) + " vertices)");
    }
    if (Status s = sink.add_face(face); !s) return at(where + ": face " + std::to_string(f), s);
  }
  // note: every vertex must be used: removing one would renumber the rest
  if (Status b = sink.build(out, io::MeshSink::Unused::kReject, io::MeshSink::Geometry::kAsStored);
      !b)
    return at(where, b);
  return Status::ok();
}

}  // namespace sculpt::engine
