#include "engine/mesh/io/off.h"

#include <algorithm>
#include <cstdint>
#include <vector>

#include "engine/mesh/io/support.h"

namespace sculpt::engine::io {

Status read_off(std::string_view text, const std::string& path, const MeshLimits& limits,
                MeshSink& sink) {
  TextCursor in(text);
  auto where = [&] { return path + ":" + std::to_string(in.line()); };
  if (!in.skip_empty_lines(true)) return at(path, invalid_argument("empty file"));
  const std::string_view magic = in.token_on_line();
  if (magic.size() < 3 || magic.substr(magic.size() - 3) != "OFF")
    return at(where(), invalid_argument("not an OFF file (no OFF header)"));
  const std::string_view prefix = magic.substr(0, magic.size() - 3);
  if (prefix != "" && prefix != "C" && prefix != "N" && prefix != "CN" && prefix != "NC")
    return at(where(), invalid_argument("unsupported OFF variant '" + std::string(magic) + "'"));

  // counts: on the header line, or on the next non-comment line
  std::string_view t = in.token_on_line();
  if (t == "BINARY") return at(where(), invalid_argument("binary OFF is not supported"));
  if (t.empty()) {
    in.next_line();
    if (!in.skip_empty_lines(true))
      return at(where(), invalid_argument("truncated: no vertex and face counts"));
    t = in.token_on_line();
  }
  std::int64_t n_vertices = 0, n_faces = 0;
  if (!parse_int(t, n_vertices) || !parse_int(in.token_on_line(), n_faces) || n_vertices < 0 ||
      n_faces < 0)
    return at(where(), invalid_argument("malformed vertex and face counts"));
  // the edge count, when present, is ignored
  if (!in.at_line_end(true)) {
    std::int64_t n_edges = 0;
    if (!parse_int(in.token_on_line(), n_edges) || !in.at_line_end(true))
      return at(where(), invalid_argument("malformed counts line"));
  }
  if (static_cast<std::uint64_t>(n_vertices) > limits.max_input_vertices)
    return at(path, resource_exhausted("declares " + std::to_string(n_vertices) +
                                       " vertices, more than the limit " +
                                       std::to_string(limits.max_input_vertices)));
  if (static_cast<std::uint64_t>(n_faces) > limits.max_input_faces)
    return at(path, resource_exhausted("declares " + std::to_string(n_faces) +
                                       " faces, more than the limit " +
                                       std::to_string(limits.max_input_faces)));
  // note: never reserve more than the file can hold (a vertex line takes at least 6 bytes,
  // a face line 8), whatever the header claims
  sink.reserve(std::min<std::size_t>(n_vertices, text.size() / 6),
               std::min<std::size_t>(n_faces, text.size() / 8));
  in.next_line();

  for (std::int64_t v = 0; v < n_vertices; ++v) {
    if (!in.skip_empty_lines(true))
      return at(where(), invalid_argument("truncated: " + std::to_string(v) + " of " +
                                          std::to_string(n_vertices) + " vertices"));
    Vec3 p;
    for (int c = 0; c < 3; ++c) {
      const std::string_view x = in.token_on_line();
      if (x.empty()) return at(where(), invalid_argument("vertex with fewer than 3 coordinates"));
      if (!parse_float(x, p[c]))
        return at(where(), invalid_argument("malformed number '" + std::string(x) + "'"));
    }
    if (Status s = sink.add_vertex(p); !s) return at(where(), s);
    in.next_line();  // colours, normals: ignored
  }
  std::vector<std::int64_t> face;
  for (std::int64_t f = 0; f < n_faces; ++f) {
    if (!in.skip_empty_lines(true))
      return at(where(), invalid_argument("truncated: " + std::to_string(f) + " of " +
                                          std::to_string(n_faces) + " faces"));
    std::int64_t n = 0;
    const std::string_view count = in.token_on_line();
    if (!parse_int(count, n))
      return at(where(), invalid_argument("malformed face size '" + std::string(count) + "'"));
    if (n < 3 || n > static_cast<std::int64_t>(kMaxPolygonVertices))
      return at(where(), invalid_argument("face with " + std::to_string(n) + " vertices"));
    face.resize(static_cast<std::size_t>(n));
    for (std::int64_t& i : face) {
      const std::string_view x = in.token_on_line();
      if (x.empty())
        return at(where(), invalid_argument("face with fewer indices than its size (truncated?)"));
      if (!parse_int(x, i))
        return at(where(), invalid_argument("malformed vertex index '" + std::string(x) + "'"));
    }
    if (Status s = sink.add_face(face); !s) return at(where(), s);
    in.next_line();  // a face colour: ignored
  }
  if (in.skip_empty_lines(true))
    return at(where(), invalid_argument("unexpected data after the last face"));
  return Status::ok();
}

void write_off(const TriMesh& mesh, std::string& out) {
  out += "OFF\n";
  append_uint(out, mesh.n_vertices());
  out += ' ';
  append_uint(out, mesh.n_faces());
  out += " 0\n";
  for (const auto v : mesh.vertices()) {
    const Vec3& p = mesh.point(v);
    for (int c = 0; c < 3; ++c) {
      if (c > 0) out += ' ';
      append_float(out, p[c]);
    }
    out += '\n';
  }
  for (const auto f : mesh.faces()) {
    out += '3';
    for (const VertexHandle v : face_vertices(mesh, f)) {
      out += ' ';
      append_uint(out, static_cast<std::uint64_t>(v.idx()));
    }
    out += '\n';
  }
}

}  // namespace sculpt::engine::io
