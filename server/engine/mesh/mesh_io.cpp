#include "engine/mesh/mesh_io.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cassert>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string_view>
#include <system_error>
#include <utility>
#include <vector>

#include "engine/mesh/invariants.h"

namespace sculpt::engine {
namespace {

namespace fs = std::filesystem;

constexpr std::size_t kMaxPolygonVertices = 1024;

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

// prefixes a status message with where it happened ("cube.obj:12: ...")
Status at(const std::string& where, const Status& s) {
  return {s.code(), where + ": " + s.message()};
}

// --- numbers ----------------------------------------------------------------------------

bool parse_int(std::string_view t, std::int64_t& out) {
  if (!t.empty() && t[0] == '+') t.remove_prefix(1);
  const char* end = t.data() + t.size();
  const auto r = std::from_chars(t.data(), end, out);
  return !t.empty() && r.ec == std::errc() && r.ptr == end;
}

// Decimal to float, correctly rounded. Accepts what from_chars accepts, plus a leading '+';
// nan/inf parse (and are rejected later as non-finite); overflow fails; underflow gives a
// subnormal or zero.
bool parse_float(std::string_view t, float& out) {
  if (!t.empty() && t[0] == '+') t.remove_prefix(1);
  if (t.empty()) return false;
  const char* end = t.data() + t.size();
  auto r = std::from_chars(t.data(), end, out);
  if (r.ec == std::errc::result_out_of_range) {
    double d = 0.0;
    r = std::from_chars(t.data(), end, d);
    if (r.ec != std::errc() || std::fabs(d) > std::numeric_limits<float>::max()) return false;
    out = static_cast<float>(d);
  }
  return r.ec == std::errc() && r.ptr == end;
}

bool parse_double(std::string_view t, double& out) {
  if (!t.empty() && t[0] == '+') t.remove_prefix(1);
  const char* end = t.data() + t.size();
  const auto r = std::from_chars(t.data(), end, out);
  return !t.empty() && r.ec == std::errc() && r.ptr == end;
}

// a double that fits a float, or false (the cast would be undefined)
bool to_float(double d, float& out) {
  if (std::isfinite(d) && std::fabs(d) > std::numeric_limits<float>::max()) return false;
  out = static_cast<float>(d);  // nan and inf pass through, rejected as non-finite later
  return true;
}

// --- the reader output ------------------------------------------------------------------

// What every reader produces: positions, and faces fan-triangulated into index triples.
// Checks each vertex and face as it arrives; indices are checked against the vertex count
// at the end (a PLY file may list its faces first).
class MeshSink {
 public:
  explicit MeshSink(const MeshLimits& limits) : limits_(limits) {}

  void reserve(std::size_t n_vertices, std::size_t n_faces) {
    points_.reserve(n_vertices);
    triangles_.reserve(n_faces);
    triangle_face_.reserve(n_faces);
  }

  std::size_t n_vertices() const { return points_.size(); }
  std::size_t n_faces() const { return n_faces_; }

  Status add_vertex(const Vec3& p) {
    if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2]))
      return invalid_argument("non-finite coordinate");
    if (points_.size() >= limits_.max_vertices)
      return resource_exhausted("more than " + std::to_string(limits_.max_vertices) +
                                " vertices (limit)");
    points_.push_back(p);
    return Status::ok();
  }

  // `idx`: 0-based vertex indices of one polygon, in file order
  Status add_face(const std::vector<std::int64_t>& idx) {
    const std::size_t n = idx.size();
    if (n < 3) return invalid_argument("face with " + std::to_string(n) + " vertices");
    if (n > kMaxPolygonVertices)
      return invalid_argument("face with " + std::to_string(n) + " vertices (more than " +
                              std::to_string(kMaxPolygonVertices) + ")");
    for (const std::int64_t i : idx) {
      if (i < 0 || i >= std::int64_t{std::numeric_limits<std::int32_t>::max()})
        return invalid_argument("vertex index " + std::to_string(i) + " out of range");
    }
    if (has_repeat(idx)) return invalid_argument("face with a repeated vertex");
    if (triangles_.size() + (n - 2) > limits_.max_faces)
      return resource_exhausted("more than " + std::to_string(limits_.max_faces) +
                                " faces (limit)");
    // fan from the first corner, as OpenMesh triangulates
    const auto face = static_cast<std::uint32_t>(n_faces_++);
    for (std::size_t k = 1; k + 1 < n; ++k) {
      triangles_.push_back({static_cast<std::uint32_t>(idx[0]), static_cast<std::uint32_t>(idx[k]),
                            static_cast<std::uint32_t>(idx[k + 1])});
      triangle_face_.push_back(face);
    }
    return Status::ok();
  }

  enum class Unused { kRemove, kReject };

  // Builds the OpenMesh mesh: drops unused vertices (or, with Unused::kReject, refuses
  // them), adds faces in file order, then checks the manifold invariants OpenMesh's
  // add_face does not enforce.
  Status build(TriMesh& out, Unused unused = Unused::kRemove) const {
    if (triangles_.empty()) return invalid_argument("no faces");
    const auto nv = static_cast<std::uint32_t>(points_.size());
    for (std::size_t t = 0; t < triangles_.size(); ++t) {
      for (const std::uint32_t v : triangles_[t]) {
        if (v >= nv)
          return invalid_argument("face " + std::to_string(triangle_face_[t]) + ": vertex index " +
                                  std::to_string(v) + " out of range (" + std::to_string(nv) +
                                  " vertices)");
      }
    }

    // note: isolated vertices are removed by renumbering before the mesh exists (stable,
    // deterministic), not by garbage_collection(), which would move the last vertices into
    // the holes and break file order
    constexpr std::uint32_t kUnused = ~std::uint32_t{0};
    std::vector<std::uint32_t> remap(nv, kUnused);
    for (const auto& t : triangles_)
      for (const std::uint32_t v : t) remap[v] = 0;
    std::uint32_t n_used = 0;
    for (std::uint32_t v = 0; v < nv; ++v) {
      if (remap[v] != kUnused)
        remap[v] = n_used++;
      else if (unused == Unused::kReject)
        return invalid_argument("vertex " + std::to_string(v) + " is used by no face");
    }

    TriMesh mesh;
    mesh.reserve(n_used, n_used + triangles_.size(), triangles_.size());
    // note: OpenMesh leaves new normals uninitialized; zero them (AdaptiveMesh computes them)
    for (std::uint32_t v = 0; v < nv; ++v)
      if (remap[v] != kUnused) mesh.set_normal(mesh.add_vertex(points_[v]), Vec3(0.0f));
    for (std::size_t t = 0; t < triangles_.size(); ++t) {
      const auto& tri = triangles_[t];
      const FaceHandle f = mesh.add_face(VertexHandle(static_cast<int>(remap[tri[0]])),
                                         VertexHandle(static_cast<int>(remap[tri[1]])),
                                         VertexHandle(static_cast<int>(remap[tri[2]])));
      if (!f.is_valid())
        return invalid_argument("non-manifold or inconsistently oriented input: face " +
                                std::to_string(triangle_face_[t]) +
                                " cannot be glued to its neighbours (an edge already has two "
                                "faces, or a neighbour runs the same way)");
    }

    // add_face allows a vertex whose faces form several fans, and two faces on the same
    // three vertices (back to back)
    const InvariantReport report = check_invariants(mesh);
    if (report.non_manifold_vertices > 0 || report.non_manifold_edges > 0)
      return invalid_argument("non-manifold input: " + first_problem(report, "non-manifold"));
    if (report.duplicate_faces > 0)
      return invalid_argument("duplicate faces: " + first_problem(report, "same vertices"));
    out = std::move(mesh);
    return Status::ok();
  }

 private:
  static bool has_repeat(const std::vector<std::int64_t>& idx) {
    if (idx.size() <= 16) {
      for (std::size_t a = 0; a < idx.size(); ++a)
        for (std::size_t b = a + 1; b < idx.size(); ++b)
          if (idx[a] == idx[b]) return true;
      return false;
    }
    std::vector<std::int64_t> sorted(idx);
    std::sort(sorted.begin(), sorted.end());
    return std::adjacent_find(sorted.begin(), sorted.end()) != sorted.end();
  }

  static std::string first_problem(const InvariantReport& report, std::string_view needle) {
    for (const std::string& p : report.problems)
      if (p.find(needle) != std::string::npos) return p;
    return report.summary();
  }

  const MeshLimits& limits_;
  std::vector<Vec3> points_;
  std::vector<std::array<std::uint32_t, 3>> triangles_;
  std::vector<std::uint32_t> triangle_face_;  // file face number of each triangle
  std::size_t n_faces_ = 0;
};

// --- text -------------------------------------------------------------------------------

// A cursor over text, by line or by token. Lines end at '\n'; '\r' counts as a blank.
class TextCursor {
 public:
  explicit TextCursor(std::string_view text) : p_(text.data()), end_(text.data() + text.size()) {}

  std::size_t line() const { return line_; }
  bool at_end() const { return p_ == end_; }

  // true when nothing but blanks (and a '#' comment, if `comments`) remains on this line
  bool at_line_end(bool comments) {
    skip_blanks();
    return p_ == end_ || *p_ == '\n' || (comments && *p_ == '#');
  }

  // moves to the start of the next line (or the end)
  void next_line() {
    while (p_ != end_ && *p_ != '\n') ++p_;
    if (p_ != end_) {
      ++p_;
      ++line_;
    }
  }

  // skips lines holding only blanks or comments; returns false at the end of the text
  bool skip_empty_lines(bool comments) {
    while (p_ != end_ && at_line_end(comments)) next_line();
    return !at_line_end(comments);
  }

  // the next token on this line, or empty at its end
  std::string_view token_on_line() {
    skip_blanks();
    const char* start = p_;
    while (p_ != end_ && !is_space(*p_)) ++p_;
    return {start, static_cast<std::size_t>(p_ - start)};
  }

  // the next token, crossing lines; empty at the end of the text
  std::string_view token() {
    while (p_ != end_ && is_space(*p_)) {
      if (*p_ == '\n') ++line_;
      ++p_;
    }
    return token_on_line();
  }

 private:
  static bool is_space(char c) {
    return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\v' || c == '\f';
  }
  void skip_blanks() {
    while (p_ != end_ && *p_ != '\n' && is_space(*p_)) ++p_;
  }

  const char* p_;
  const char* end_;
  std::size_t line_ = 1;
};

// --- OBJ --------------------------------------------------------------------------------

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

// --- OFF --------------------------------------------------------------------------------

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
  if (static_cast<std::uint64_t>(n_vertices) > limits.max_vertices)
    return at(path, resource_exhausted("declares " + std::to_string(n_vertices) +
                                       " vertices, more than the limit " +
                                       std::to_string(limits.max_vertices)));
  if (static_cast<std::uint64_t>(n_faces) > limits.max_faces)
    return at(path, resource_exhausted("declares " + std::to_string(n_faces) +
                                       " faces, more than the limit " +
                                       std::to_string(limits.max_faces)));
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

// --- PLY --------------------------------------------------------------------------------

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
  std::string where() const { return ":" + std::to_string(first_line_ + in_.line() - 1); }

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

Status read_ply(std::string_view text, const std::string& path, const MeshLimits& limits,
                MeshSink& sink) {
  PlyHeader h;
  if (Status s = parse_ply_header(text, path, h); !s) return s;
  const PlyElement& vertices = h.elements[h.vertex_element];
  const PlyElement& faces = h.elements[h.face_element];
  if (vertices.count > limits.max_vertices)
    return at(path, resource_exhausted("declares " + std::to_string(vertices.count) +
                                       " vertices, more than the limit " +
                                       std::to_string(limits.max_vertices)));
  if (faces.count > limits.max_faces)
    return at(path, resource_exhausted("declares " + std::to_string(faces.count) +
                                       " faces, more than the limit " +
                                       std::to_string(limits.max_faces)));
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

// --- files ------------------------------------------------------------------------------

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

// --- writers ----------------------------------------------------------------------------

Status check_compacted(const TriMesh& mesh) {
  for (const auto v : mesh.all_vertices())
    if (mesh.status(v).deleted())
      return failed_precondition("mesh has deleted elements; compact it first");
  for (const auto f : mesh.all_faces())
    if (mesh.status(f).deleted())
      return failed_precondition("mesh has deleted elements; compact it first");
  return Status::ok();
}

// Appends `x` as printf's "%.9g" does (which is what OpenMesh's writers get from an ostream
// at precision 9): the shortest form with 9 significant digits, enough for any float.
void append_float(std::string& out, float x) {
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof(buf), x, std::chars_format::general, 9);
  out.append(buf, r.ptr);
}

void append_uint(std::string& out, std::uint64_t x) {
  char buf[24];
  const auto r = std::to_chars(buf, buf + sizeof(buf), x);
  out.append(buf, r.ptr);
}

template <class T>
void append_le(std::string& out, T value) {
  static_assert(std::endian::native == std::endian::little);
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  out.append(bytes, sizeof(T));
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

// --- snapshots --------------------------------------------------------------------------

constexpr std::string_view kSnapshotMagic = "SCLPMSH1";
constexpr std::size_t kSnapshotHeaderBytes = 8 + 4 + 4;
constexpr std::size_t kSnapshotChecksumBytes = 8;
constexpr std::string_view kSnapshot = "mesh snapshot";

std::uint64_t fnv1a64(std::string_view bytes) {
  std::uint64_t h = 14695981039346656037ull;
  for (const char c : bytes) {
    h ^= static_cast<unsigned char>(c);
    h *= 1099511628211ull;
  }
  return h;
}

template <class T>
T load_le(const char* p) {
  static_assert(std::endian::native == std::endian::little);
  T value;
  std::memcpy(&value, p, sizeof(T));
  return value;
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
      s = read_obj(bytes, name, sink);
      break;
    case MeshFormat::kOff:
      s = read_off(bytes, name, limits, sink);
      break;
    case MeshFormat::kPly:
      s = read_ply(bytes, name, limits, sink);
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
  if (n_vertices > limits.max_vertices)
    return resource_exhausted(name + ": " + std::to_string(n_vertices) +
                              " vertices, more than the limit " +
                              std::to_string(limits.max_vertices));
  if (n_faces > limits.max_faces)
    return resource_exhausted(name + ": " + std::to_string(n_faces) +
                              " faces, more than the limit " + std::to_string(limits.max_faces));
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
  if (Status s = check_compacted(mesh); !s) return s;
  std::string bytes;
  switch (format) {
    case MeshFormat::kObj:
      write_obj(mesh, bytes);
      break;
    case MeshFormat::kPly:
      write_ply(mesh, bytes);
      break;
    case MeshFormat::kOff:
      write_off(mesh, bytes);
      break;
    default:
      return invalid_argument("unknown mesh format " + std::to_string(static_cast<int>(format)));
  }
  out = std::move(bytes);
  return Status::ok();
}

std::string encode_mesh_snapshot(const TriMesh& mesh) {
  assert(check_compacted(mesh).is_ok());
  // note: deleted elements (a broken precondition) are skipped and the rest renumbered, as
  // export_mesh() does, so the bytes always describe a well-formed mesh
  std::vector<std::uint32_t> remap(mesh.n_vertices());
  std::uint32_t n_vertices = 0, n_faces = 0;
  for (const auto v : mesh.vertices()) remap[static_cast<std::size_t>(v.idx())] = n_vertices++;
  for (const auto f : mesh.faces()) (void)f, ++n_faces;

  std::string out;
  out.reserve(kSnapshotHeaderBytes + 12 * std::size_t{n_vertices} + 12 * std::size_t{n_faces} +
              kSnapshotChecksumBytes);
  out.append(kSnapshotMagic);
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

Status decode_mesh_snapshot(std::string_view bytes, TriMesh& out, const MeshLimits& limits) {
  const std::string where(kSnapshot);
  if (bytes.size() < kSnapshotHeaderBytes + kSnapshotChecksumBytes)
    return invalid_argument(
        where + ": truncated (" + std::to_string(bytes.size()) + " bytes, fewer than the " +
        std::to_string(kSnapshotHeaderBytes + kSnapshotChecksumBytes) + " of an empty snapshot)");
  if (bytes.substr(0, kSnapshotMagic.size()) != kSnapshotMagic)
    return invalid_argument(where + ": bad magic (not a SCLPMSH1 mesh snapshot)");
  const auto n_vertices = load_le<std::uint32_t>(bytes.data() + 8);
  const auto n_faces = load_le<std::uint32_t>(bytes.data() + 12);
  if (n_vertices > limits.max_vertices)
    return invalid_argument(where + ": declares " + std::to_string(n_vertices) +
                            " vertices, more than the limit " +
                            std::to_string(limits.max_vertices));
  if (n_faces > limits.max_faces)
    return invalid_argument(where + ": declares " + std::to_string(n_faces) +
                            " faces, more than the limit " + std::to_string(limits.max_faces));
  // note: 64-bit arithmetic; counts below 2^32 cannot overflow it
  const std::uint64_t expected = kSnapshotHeaderBytes + std::uint64_t{12} * n_vertices +
                                 std::uint64_t{12} * n_faces + kSnapshotChecksumBytes;
  if (bytes.size() < expected)
    return invalid_argument(where + ": truncated (" + std::to_string(bytes.size()) + " of the " +
                            std::to_string(expected) + " bytes " + std::to_string(n_vertices) +
                            " vertices and " + std::to_string(n_faces) + " faces take)");
  if (bytes.size() > expected)
    return invalid_argument(where + ": " + std::to_string(bytes.size() - expected) +
                            " unexpected bytes after the checksum");
  const std::size_t body = bytes.size() - kSnapshotChecksumBytes;
  const auto stored = load_le<std::uint64_t>(bytes.data() + body);
  if (const std::uint64_t computed = fnv1a64(bytes.substr(0, body)); computed != stored)
    return invalid_argument(where + ": checksum mismatch (corrupt data)");

  MeshSink sink(limits);
  sink.reserve(n_vertices, n_faces);
  const char* p = bytes.data() + kSnapshotHeaderBytes;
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
  if (Status b = sink.build(out, MeshSink::Unused::kReject); !b) return at(where, b);
  return Status::ok();
}

}  // namespace sculpt::engine
