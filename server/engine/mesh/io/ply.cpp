#include "engine/mesh/io/ply.h"

#include <algorithm>
#include <bit>
#include <cctype>
#include <cstdint>
#include <cstring>
#include <limits>
#include <utility>
#include <vector>

#include "engine/mesh/io/support.h"

namespace sculpt::engine::io {
namespace {

enum class PlyType { kInt8, kUint8, kInt16, kUint16, kInt32, kUint32, kFloat32, kFloat64 };

bool ply_type(std::string_view name, PlyType& type) {
  static constexpr std::pair<std::string_view, PlyType> kNames[] = {
      {"char", PlyType::kInt8},      {"int8", PlyType::kInt8},       {"uchar", PlyType::kUint8},
      {"uint8", PlyType::kUint8},    {"short", PlyType::kInt16},     {"int16", PlyType::kInt16},
      {"ushort", PlyType::kUint16},  {"uint16", PlyType::kUint16},   {"int", PlyType::kInt32},
      {"int32", PlyType::kInt32},    {"uint", PlyType::kUint32},     {"uint32", PlyType::kUint32},
      {"float", PlyType::kFloat32},  {"float32", PlyType::kFloat32}, {"double", PlyType::kFloat64},
      {"float64", PlyType::kFloat64}};
  for (const auto& [n, t] : kNames) {
    if (n == name) {
      type = t;
      return true;
    }
  }
  return false;
}

bool is_integer(PlyType t) { return t != PlyType::kFloat32 && t != PlyType::kFloat64; }

std::size_t ply_size(PlyType t) {
  switch (t) {
    case PlyType::kInt8:
    case PlyType::kUint8:
      return 1;
    case PlyType::kInt16:
    case PlyType::kUint16:
      return 2;
    case PlyType::kInt32:
    case PlyType::kUint32:
    case PlyType::kFloat32:
      return 4;
    case PlyType::kFloat64:
      return 8;
  }
  return 1;
}

struct PlyProperty {
  std::string name;
  bool is_list = false;
  PlyType count_type = PlyType::kUint8;  // lists only
  PlyType value_type = PlyType::kFloat32;
};

struct PlyElement {
  std::string name;
  std::uint64_t count = 0;
  std::vector<PlyProperty> properties;
};

enum class PlyFormat { kAscii, kBinaryLittleEndian, kBinaryBigEndian };

struct PlyHeader {
  PlyFormat format = PlyFormat::kAscii;
  std::vector<PlyElement> elements;
  std::size_t data_offset = 0;  // first byte after the end_header line
  std::size_t data_line = 1;    // line number of that byte (ascii messages)
  int vertex_element = -1, face_element = -1;
  int coord_property[3] = {-1, -1, -1};  // x, y, z in the vertex element
  int index_property = -1;               // the index list in the face element
};

std::vector<std::string_view> split_words(std::string_view line) {
  std::vector<std::string_view> words;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && std::isspace(static_cast<unsigned char>(line[i]))) ++i;
    const std::size_t start = i;
    while (i < line.size() && !std::isspace(static_cast<unsigned char>(line[i]))) ++i;
    if (i > start) words.push_back(line.substr(start, i - start));
  }
  return words;
}

Status parse_ply_header(std::string_view text, const std::string& path, PlyHeader& h) {
  // note: the header must end within the first MiB; nothing legitimate is longer
  const std::string_view head = text.substr(0, std::size_t{1} << 20);
  std::size_t pos = 0, line_no = 0;
  bool ended = false;
  while (!ended) {
    const std::size_t eol = head.find('\n', pos);
    if (eol == std::string_view::npos)
      return at(path, invalid_argument("truncated PLY header (no end_header line)"));
    const std::string_view line = head.substr(pos, eol - pos);
    pos = eol + 1;
    ++line_no;
    const std::string where = path + ":" + std::to_string(line_no);
    const std::vector<std::string_view> w = split_words(line);
    if (line_no == 1) {
      if (w.size() != 1 || w[0] != "ply") return at(where, invalid_argument("not a PLY file"));
      continue;
    }
    if (w.empty()) continue;
    if (w[0] == "comment" || w[0] == "obj_info") continue;
    if (w[0] == "format") {
      if (w.size() != 3 || (w[2] != "1.0" && w[2] != "1"))
        return at(where, invalid_argument("malformed format line"));
      if (w[1] == "ascii")
        h.format = PlyFormat::kAscii;
      else if (w[1] == "binary_little_endian")
        h.format = PlyFormat::kBinaryLittleEndian;
      else if (w[1] == "binary_big_endian")
        h.format = PlyFormat::kBinaryBigEndian;
      else
        return at(where, invalid_argument("unknown PLY format '" + std::string(w[1]) + "'"));
    } else if (w[0] == "element") {
      std::int64_t count = 0;
      if (w.size() != 3 || !parse_int(w[2], count) || count < 0 ||
          count > std::int64_t{std::numeric_limits<std::uint32_t>::max()})
        return at(where, invalid_argument("malformed element line"));
      for (const PlyElement& e : h.elements)
        if (e.name == w[1])
          return at(where, invalid_argument("element '" + std::string(w[1]) + "' twice"));
      h.elements.push_back({std::string(w[1]), static_cast<std::uint64_t>(count), {}});
    } else if (w[0] == "property") {
      if (h.elements.empty()) return at(where, invalid_argument("property before any element"));
      PlyProperty p;
      bool ok = false;
      if (w.size() == 5 && w[1] == "list") {
        p.is_list = true;
        ok = ply_type(w[2], p.count_type) && is_integer(p.count_type) &&
             ply_type(w[3], p.value_type);
        p.name = std::string(w[4]);
      } else if (w.size() == 3) {
        ok = ply_type(w[1], p.value_type);
        p.name = std::string(w[2]);
      }
      if (!ok) return at(where, invalid_argument("malformed property line"));
      h.elements.back().properties.push_back(std::move(p));
    } else if (w[0] == "end_header" && w.size() == 1) {
      ended = true;
    } else {
      return at(where, invalid_argument("unknown PLY header line '" + std::string(w[0]) + "'"));
    }
  }
  h.data_offset = pos;
  h.data_line = line_no + 1;

  // find the positions and the face indices
  for (std::size_t e = 0; e < h.elements.size(); ++e) {
    const PlyElement& el = h.elements[e];
    for (std::size_t k = 0; k < el.properties.size(); ++k) {
      const PlyProperty& p = el.properties[k];
      if (el.name == "vertex" && !p.is_list && p.name.size() == 1 && p.name[0] >= 'x' &&
          p.name[0] <= 'z')
        h.coord_property[p.name[0] - 'x'] = static_cast<int>(k);
      if (el.name == "face" && p.is_list &&
          (p.name == "vertex_indices" || p.name == "vertex_index")) {
        if (!is_integer(p.value_type))
          return at(path, invalid_argument("face " + p.name + " are not integers"));
        h.index_property = static_cast<int>(k);
      }
    }
    if (el.name == "vertex") h.vertex_element = static_cast<int>(e);
    if (el.name == "face") h.face_element = static_cast<int>(e);
  }
  if (h.vertex_element < 0 || h.coord_property[0] < 0 || h.coord_property[1] < 0 ||
      h.coord_property[2] < 0)
    return at(path, invalid_argument("no vertex element with x, y, z"));
  if (h.face_element < 0 || h.index_property < 0)
    return at(path, invalid_argument("no face element with vertex_indices"));
  return Status::ok();
}

// Binary PLY values, either byte order. Every read checks the remaining length.
class PlyBinarySource {
 public:
  PlyBinarySource(std::string_view data, bool big_endian)
      : p_(data.data()), end_(data.data() + data.size()), big_endian_(big_endian) {}

  bool read_int(PlyType t, std::int64_t& out) {
    switch (t) {
      case PlyType::kInt8:
        return read_as<std::int8_t>(out);
      case PlyType::kUint8:
        return read_as<std::uint8_t>(out);
      case PlyType::kInt16:
        return read_as<std::int16_t>(out);
      case PlyType::kUint16:
        return read_as<std::uint16_t>(out);
      case PlyType::kInt32:
        return read_as<std::int32_t>(out);
      case PlyType::kUint32:
        return read_as<std::uint32_t>(out);
      case PlyType::kFloat32:
      case PlyType::kFloat64:
        break;
    }
    return false;
  }

  bool read_float(PlyType t, float& out) {
    if (t == PlyType::kFloat32) return read_raw(out);
    if (t == PlyType::kFloat64) {
      double d = 0.0;
      return read_raw(d) && to_float(d, out);
    }
    std::int64_t i = 0;
    if (!read_int(t, i)) return false;
    out = static_cast<float>(i);
    return true;
  }

  bool skip(PlyType t) {
    const std::size_t n = ply_size(t);
    if (static_cast<std::size_t>(end_ - p_) < n) return false;
    p_ += n;
    return true;
  }

  bool at_end() const { return p_ == end_; }
  std::string where() const { return ""; }

 private:
  template <class T>
  bool read_as(std::int64_t& out) {
    T v;
    if (!read_raw(v)) return false;
    out = v;
    return true;
  }

  template <class T>
  bool read_raw(T& out) {
    if (static_cast<std::size_t>(end_ - p_) < sizeof(T)) return false;
    unsigned char bytes[sizeof(T)];
    std::memcpy(bytes, p_, sizeof(T));
    p_ += sizeof(T);
    // note: the host is little-endian (x86-64, arm64); big-endian files are swapped
    static_assert(std::endian::native == std::endian::little);
    if (big_endian_) std::reverse(bytes, bytes + sizeof(T));
    std::memcpy(&out, bytes, sizeof(T));
    return true;
  }

  const char* p_;
  const char* end_;
  bool big_endian_;
};

// ASCII PLY values: whitespace-separated tokens, lines do not matter.
class PlyAsciiSource {
 public:
  PlyAsciiSource(std::string_view data, std::size_t first_line)
      : in_(data), first_line_(first_line) {}

  bool read_int(PlyType t, std::int64_t& out) {
    return is_integer(t) && parse_int(in_.token(), out) && fits(t, out);
  }

  bool read_float(PlyType t, float& out) {
    const std::string_view tok = in_.token();
    if (t == PlyType::kFloat32) return parse_float(tok, out);
    if (t == PlyType::kFloat64) {
      double d = 0.0;
      return parse_double(tok, d) && to_float(d, out);
    }
    std::int64_t i = 0;
    if (!parse_int(tok, i) || !fits(t, i)) return false;
    out = static_cast<float>(i);
    return true;
  }

  bool skip(PlyType t) {
    const std::string_view tok = in_.token();
    if (is_integer(t)) {
      std::int64_t i = 0;
      return parse_int(tok, i);
    }
    double d = 0.0;
    return parse_double(tok, d);
  }

  bool at_end() { return in_.token().empty(); }
  // note: appended, not `":" + std::to_string(...)`, which GCC 12 flags with a false
  // -Wrestrict once inlined here (GCC bug 105329)
  std::string where() const {
    std::string s = ":";
    s += std::to_string(first_line_ + in_.line() - 1);
    return s;
  }

 private:
  static bool fits(PlyType t, std::int64_t v) {
    switch (t) {
      case PlyType::kInt8:
        return v >= -128 && v <= 127;
      case PlyType::kUint8:
        return v >= 0 && v <= 255;
      case PlyType::kInt16:
        return v >= -32768 && v <= 32767;
      case PlyType::kUint16:
        return v >= 0 && v <= 65535;
      case PlyType::kInt32:
        return v >= std::numeric_limits<std::int32_t>::min() &&
               v <= std::numeric_limits<std::int32_t>::max();
      case PlyType::kUint32:
        return v >= 0 && v <= std::numeric_limits<std::uint32_t>::max();
      case PlyType::kFloat32:
      case PlyType::kFloat64:
        break;
    }
    return true;
  }

  TextCursor in_;
  std::size_t first_line_;
};

template <class Source>
Status read_ply_body(Source& in, const PlyHeader& h, const std::string& path, MeshSink& sink) {
  std::vector<std::int64_t> face;
  for (std::size_t e = 0; e < h.elements.size(); ++e) {
    const PlyElement& el = h.elements[e];
    const bool is_vertex = static_cast<int>(e) == h.vertex_element;
    const bool is_face = static_cast<int>(e) == h.face_element;
    for (std::uint64_t i = 0; i < el.count; ++i) {
      // note: messages are built only on failure; this loop runs once per element
      auto where = [&] { return path + in.where() + ": " + el.name + " " + std::to_string(i); };
      auto truncated = [&] {
        return invalid_argument("malformed or truncated data (" + std::to_string(i) + " of " +
                                std::to_string(el.count) + " " + el.name + " elements read)");
      };
      Vec3 p(0.0f);
      for (std::size_t k = 0; k < el.properties.size(); ++k) {
        const PlyProperty& prop = el.properties[k];
        const int kk = static_cast<int>(k);
        if (prop.is_list) {
          std::int64_t n = 0;
          if (!in.read_int(prop.count_type, n) || n < 0) return at(where(), truncated());
          if (is_face && kk == h.index_property) {
            if (n > static_cast<std::int64_t>(kMaxPolygonVertices))
              return at(where(), invalid_argument("face with " + std::to_string(n) + " vertices"));
            face.resize(static_cast<std::size_t>(n));
            for (std::int64_t& v : face)
              if (!in.read_int(prop.value_type, v)) return at(where(), truncated());
          } else {
            for (std::int64_t j = 0; j < n; ++j)
              if (!in.skip(prop.value_type)) return at(where(), truncated());
          }
        } else if (is_vertex && (kk == h.coord_property[0] || kk == h.coord_property[1] ||
                                 kk == h.coord_property[2])) {
          const int c = kk == h.coord_property[0] ? 0 : kk == h.coord_property[1] ? 1 : 2;
          if (!in.read_float(prop.value_type, p[c])) return at(where(), truncated());
        } else if (!in.skip(prop.value_type)) {
          return at(where(), truncated());
        }
      }
      if (is_vertex)
        if (Status s = sink.add_vertex(p); !s) return at(where(), s);
      if (is_face)
        if (Status s = sink.add_face(face); !s) return at(where(), s);
    }
  }
  if (!in.at_end()) return at(path, invalid_argument("unexpected data after the last element"));
  return Status::ok();
}

}  // namespace

Status read_ply(std::string_view text, const std::string& path, const MeshLimits& limits,
                MeshSink& sink) {
  PlyHeader h;
  if (Status s = parse_ply_header(text, path, h); !s) return s;
  const PlyElement& vertices = h.elements[h.vertex_element];
  const PlyElement& faces = h.elements[h.face_element];
  if (vertices.count > limits.max_input_vertices)
    return at(path, resource_exhausted("declares " + std::to_string(vertices.count) +
                                       " vertices, more than the limit " +
                                       std::to_string(limits.max_input_vertices)));
  if (faces.count > limits.max_input_faces)
    return at(path, resource_exhausted("declares " + std::to_string(faces.count) +
                                       " faces, more than the limit " +
                                       std::to_string(limits.max_input_faces)));
  const std::string_view data = text.substr(h.data_offset);
  // note: never reserve more than the data can hold, whatever the header claims (every
  // element takes at least 2 bytes in ascii and 1 in binary)
  sink.reserve(std::min<std::size_t>(vertices.count, data.size() / 2),
               std::min<std::size_t>(faces.count, data.size() / 2));
  if (h.format == PlyFormat::kAscii) {
    PlyAsciiSource in(data, h.data_line);
    return read_ply_body(in, h, path, sink);
  }
  PlyBinarySource in(data, h.format == PlyFormat::kBinaryBigEndian);
  return read_ply_body(in, h, path, sink);
}

void write_ply(const TriMesh& mesh, std::string& out) {
  out += "ply\nformat binary_little_endian 1.0\nelement vertex ";
  append_uint(out, mesh.n_vertices());
  out += "\nproperty float x\nproperty float y\nproperty float z\nelement face ";
  append_uint(out, mesh.n_faces());
  out += "\nproperty list uchar int vertex_indices\nend_header\n";
  out.reserve(out.size() + 12 * mesh.n_vertices() + 13 * mesh.n_faces());
  for (const auto v : mesh.vertices()) {
    const Vec3& p = mesh.point(v);
    for (int c = 0; c < 3; ++c) append_le(out, p[c]);
  }
  for (const auto f : mesh.faces()) {
    append_le(out, std::uint8_t{3});
    for (const VertexHandle v : face_vertices(mesh, f)) append_le(out, std::int32_t{v.idx()});
  }
}

}  // namespace sculpt::engine::io
