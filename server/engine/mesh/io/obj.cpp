#include "engine/mesh/io/obj.h"

#include <cstdint>
#include <vector>

#include "engine/mesh/io/support.h"

namespace sculpt::engine::io {

Status read_obj(std::string_view text, const std::string& path, MeshSink& sink) {
  TextCursor in(text);
  std::vector<std::int64_t> face;
  auto where = [&] { return path + ":" + std::to_string(in.line()); };
  while (!in.at_end()) {
    if (in.at_line_end(true)) {
      in.next_line();
      continue;
    }
    const std::string_view keyword = in.token_on_line();
    if (keyword == "v") {
      Vec3 p;
      for (int c = 0; c < 3; ++c) {
        const std::string_view t = in.token_on_line();
        if (t.empty()) return at(where(), invalid_argument("vertex with fewer than 3 coordinates"));
        if (!parse_float(t, p[c]))
          return at(where(), invalid_argument("malformed number '" + std::string(t) + "'"));
      }
      if (Status s = sink.add_vertex(p); !s) return at(where(), s);
    } else if (keyword == "f") {
      face.clear();
      while (!in.at_line_end(true)) {
        const std::string_view t = in.token_on_line();
        // note: "v", "v/vt", "v//vn", "v/vt/vn": only the position index matters
        const std::string_view position = t.substr(0, t.find('/'));
        std::int64_t i = 0;
        if (!parse_int(position, i) || i == 0)
          return at(where(),
                    invalid_argument("malformed vertex reference '" + std::string(t) + "'"));
        // 1-based, or negative: relative to the vertices read so far
        face.push_back(i > 0 ? i - 1 : static_cast<std::int64_t>(sink.n_vertices()) + i);
      }
      if (Status s = sink.add_face(face); !s) return at(where(), s);
    }
    // every other statement (vt, vn, vp, g, o, s, l, p, usemtl, mtllib, ...) is ignored
    in.next_line();
  }
  return Status::ok();
}

void write_obj(const TriMesh& mesh, std::string& out) {
  out += "# ";
  append_uint(out, mesh.n_vertices());
  out += " vertices, ";
  append_uint(out, mesh.n_faces());
  out += " faces\n";
  for (const auto v : mesh.vertices()) {
    const Vec3& p = mesh.point(v);
    out += 'v';
    for (int c = 0; c < 3; ++c) {
      out += ' ';
      append_float(out, p[c]);
    }
    out += '\n';
  }
  for (const auto f : mesh.faces()) {
    out += 'f';
    for (const VertexHandle v : face_vertices(mesh, f)) {
      out += ' ';
      append_uint(out, static_cast<std::uint64_t>(v.idx()) + 1);
    }
    out += '\n';
  }
}

}  // namespace sculpt::engine::io
