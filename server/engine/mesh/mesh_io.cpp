#include "engine/mesh/mesh_io.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <system_error>
#include <utility>
#include <vector>

#include "engine/mesh/io/mesh_sink.h"
#include "engine/mesh/io/obj.h"
#include "engine/mesh/io/off.h"
#include "engine/mesh/io/ply.h"
#include "engine/mesh/io/support.h"

// One file per format under io/ (as geometry libraries lay out their readers); this file
// chooses the format, loads files and builds meshes from index arrays. The exact mesh
// bytes are in mesh_bytes.cpp.

namespace sculpt::engine {
namespace {

using io::at;
using io::MeshSink;

namespace fs = std::filesystem;

std::string lowercase_extension(const std::string& path) {
  std::string ext = fs::path(path).extension().string();
  if (!ext.empty()) ext.erase(0, 1);
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext;
}

// the format of a file, by its extension
Status format_of(const std::string& path, MeshFormat& format) {
  const std::string ext = lowercase_extension(path);
  if (ext == "obj")
    format = MeshFormat::kObj;
  else if (ext == "ply")
    format = MeshFormat::kPly;
  else if (ext == "off")
    format = MeshFormat::kOff;
  else
    return invalid_argument(path + ": unsupported mesh format '." + ext + "' (obj, ply, off)");
  return Status::ok();
}

Status load_file(const std::string& path, const MeshLimits& limits, std::string& bytes) {
  std::error_code ec;
  const fs::file_status st = fs::status(path, ec);
  if (ec || !fs::exists(st))
    return not_found("cannot open " + path + ": " +
                     (ec ? ec.message() : std::string("No such file or directory")));
  if (fs::is_directory(st)) return not_found("cannot open " + path + ": is a directory");
  std::ifstream in(path, std::ios::binary);
  if (!in) return not_found("cannot open " + path + ": " + std::strerror(errno));
  in.seekg(0, std::ios::end);
  const std::streamoff size = in.tellg();
  if (size < 0) return invalid_argument("cannot read " + path);
  if (static_cast<std::uint64_t>(size) > limits.max_file_bytes)
    return resource_exhausted(path + ": file of " + std::to_string(size) +
                              " bytes, more than the limit " +
                              std::to_string(limits.max_file_bytes));
  in.seekg(0, std::ios::beg);
  bytes.resize(static_cast<std::size_t>(size));
  if (size > 0 && !in.read(bytes.data(), size)) return invalid_argument("cannot read " + path);
  return Status::ok();
}

}  // namespace

Status read_mesh(const std::string& path, TriMesh& out, const MeshLimits& limits) {
  std::string bytes;
  if (Status s = load_file(path, limits, bytes); !s) return s;
  MeshFormat format;
  if (Status s = format_of(path, format); !s) return s;
  return read_mesh_data(bytes, format, path, out, limits);
}

Status read_mesh_data(std::string_view bytes, MeshFormat format, const std::string& name,
                      TriMesh& out, const MeshLimits& limits) {
  if (bytes.size() > limits.max_file_bytes)
    return resource_exhausted(name + ": " + std::to_string(bytes.size()) +
                              " bytes, more than the limit " +
                              std::to_string(limits.max_file_bytes));
  MeshSink sink(limits);
  Status s;
  switch (format) {
    case MeshFormat::kObj:
      s = io::read_obj(bytes, name, sink);
      break;
    case MeshFormat::kOff:
      s = io::read_off(bytes, name, limits, sink);
      break;
    case MeshFormat::kPly:
      s = io::read_ply(bytes, name, limits, sink);
      break;
    default:
      return invalid_argument(name + ": unknown mesh format " +
                              std::to_string(static_cast<int>(format)));
  }
  if (!s) return s;
  // note: a face limit hit is detected while reading; the build only reports topology
  if (Status b = sink.build(out); !b) return at(name, b);
  return Status::ok();
}

Status build_mesh(std::span<const float> positions_xyz, std::span<const std::uint32_t> indices,
                  const std::string& name, TriMesh& out, const MeshLimits& limits) {
  if (positions_xyz.size() % 3 != 0)
    return invalid_argument(name + ": " + std::to_string(positions_xyz.size()) +
                            " position values, not a multiple of 3");
  if (indices.size() % 3 != 0)
    return invalid_argument(name + ": " + std::to_string(indices.size()) +
                            " indices, not a multiple of 3");
  const std::size_t n_vertices = positions_xyz.size() / 3, n_faces = indices.size() / 3;
  if (n_vertices > limits.max_input_vertices)
    return resource_exhausted(name + ": " + std::to_string(n_vertices) +
                              " vertices, more than the limit " +
                              std::to_string(limits.max_input_vertices));
  if (n_faces > limits.max_input_faces)
    return resource_exhausted(name + ": " + std::to_string(n_faces) +
                              " faces, more than the limit " +
                              std::to_string(limits.max_input_faces));
  MeshSink sink(limits);
  sink.reserve(n_vertices, n_faces);
  for (std::size_t v = 0; v < n_vertices; ++v) {
    const Vec3 p(positions_xyz[3 * v], positions_xyz[3 * v + 1], positions_xyz[3 * v + 2]);
    if (Status s = sink.add_vertex(p); !s) return at(name + ": vertex " + std::to_string(v), s);
  }
  std::vector<std::int64_t> face(3);
  for (std::size_t f = 0; f < n_faces; ++f) {
    for (int k = 0; k < 3; ++k) face[k] = indices[3 * f + k];
    if (Status s = sink.add_face(face); !s) return at(name + ": face " + std::to_string(f), s);
  }
  // note: indices >= the vertex count are reported by the build ("face F: vertex index ...")
  if (Status b = sink.build(out); !b) return at(name, b);
  return Status::ok();
}

Status check_extent(std::span<const Vec3> points) {
  for (int k = 0; k < 3; ++k) {
    float lo = std::numeric_limits<float>::infinity(), hi = -lo;
    for (const Vec3& p : points) {
      lo = std::min(lo, p[k]);
      hi = std::max(hi, p[k]);
    }
    if (points.empty() || (lo >= -kMaxCoordinate && hi <= kMaxCoordinate)) continue;
    // note: in double, where the extent of finite floats is finite too
    char text[160];
    std::snprintf(text, sizeof(text),
                  "mesh extent %g along %c (%g .. %g) is beyond the limit: every coordinate "
                  "must lie within +-%g",
                  static_cast<double>(hi) - static_cast<double>(lo), "xyz"[k],
                  static_cast<double>(lo), static_cast<double>(hi),
                  static_cast<double>(kMaxCoordinate));
    return invalid_argument(text);
  }
  return Status::ok();
}

Status write_mesh(const std::string& path, const TriMesh& mesh) {
  MeshFormat format;
  if (Status s = format_of(path, format); !s) return s;
  std::string bytes;
  if (Status s = write_mesh_data(mesh, format, bytes); !s) return at(path, s);

  std::ofstream file(path, std::ios::binary | std::ios::trunc);
  if (!file) return not_found("cannot open " + path + " for writing: " + std::strerror(errno));
  file.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  file.close();
  if (!file) {
    std::error_code ec;
    fs::remove(path, ec);
    return invalid_argument("cannot write " + path);
  }
  return Status::ok();
}

Status write_mesh_data(const TriMesh& mesh, MeshFormat format, std::string& out) {
  if (Status s = io::check_compacted(mesh); !s) return s;
  std::string bytes;
  switch (format) {
    case MeshFormat::kObj:
      io::write_obj(mesh, bytes);
      break;
    case MeshFormat::kPly:
      io::write_ply(mesh, bytes);
      break;
    case MeshFormat::kOff:
      io::write_off(mesh, bytes);
      break;
    default:
      return invalid_argument("unknown mesh format " + std::to_string(static_cast<int>(format)));
  }
  out = std::move(bytes);
  return Status::ok();
}

}  // namespace sculpt::engine
