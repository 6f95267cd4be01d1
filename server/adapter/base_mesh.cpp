#include "adapter/base_mesh.h"

#include <cctype>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <vector>

#include "engine/mesh/mesh_io.h"
#include "engine/mesh/primitives.h"

namespace sculpt::adapter {
namespace {

// The procedural shelf (base_mesh.h); sizes are part of the replay contract, so benchmark
// figures taken on "torus" stay comparable.
constexpr int kPlaneCells = 32;
constexpr float kPlaneSize = 2.0f;
constexpr int kTorusMajorSegments = 64, kTorusMinorSegments = 24;
constexpr float kTorusMajorRadius = 1.0f, kTorusMinorRadius = 0.35f;

engine::Status bad_spec(std::string_view spec, const std::string& why) {
  return engine::invalid_argument("base " + engine::quote_text(spec) + ": " + why);
}

// Parses all of `text` as one finite float.
bool parse_float(std::string_view text, float& out) {
  if (text.empty()) return false;
  // note: from_chars rejects a leading '+'; accept it as people write it
  if (text.front() == '+') text.remove_prefix(1);
  const auto r = std::from_chars(text.data(), text.data() + text.size(), out);
  return r.ec == std::errc() && r.ptr == text.data() + text.size() && std::isfinite(out);
}

// Parses all of `text` as a non-negative decimal integer.
bool parse_int(std::string_view text, int& out) {
  if (text.empty()) return false;
  const auto r = std::from_chars(text.data(), text.data() + text.size(), out);
  return r.ec == std::errc() && r.ptr == text.data() + text.size();
}

// "x,y,z" -> Vec3.
bool parse_point(std::string_view text, engine::Vec3& out) {
  float v[3];
  for (int i = 0; i < 3; ++i) {
    const std::size_t comma = i < 2 ? text.find(',') : text.size();
    if (comma == std::string_view::npos) return false;
    if (!parse_float(text.substr(0, comma), v[i])) return false;
    text.remove_prefix(i < 2 ? comma + 1 : comma);
  }
  out = engine::Vec3(v[0], v[1], v[2]);
  return true;
}

bool has_mesh_extension(std::string_view path) {
  const std::size_t dot = path.rfind('.');
  if (dot == std::string_view::npos) return false;
  std::string ext(path.substr(dot + 1));
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext == "obj" || ext == "ply" || ext == "off";
}

bool is_primitive_name(std::string_view name) {
  for (const std::string_view p : kPrimitiveNames)
    if (name == p) return true;
  return false;
}

}  // namespace

void append_mesh(const engine::TriMesh& src, const engine::Vec3& offset, engine::TriMesh& dst) {
  // note: copy in handle order, so the same specs give bit-identical arrays (replay
  // determinism); deleted elements of `src` are skipped
  std::vector<engine::VertexHandle> map(src.n_vertices());
  dst.reserve(dst.n_vertices() + src.n_vertices(), dst.n_edges() + src.n_edges(),
              dst.n_faces() + src.n_faces());
  for (const auto v : src.vertices()) map[v.idx()] = dst.add_vertex(src.point(v) + offset);
  for (const auto f : src.faces()) {
    engine::VertexHandle corners[3];
    int n = 0;
    for (const auto v : src.fv_range(f)) {
      if (n < 3) corners[n] = map[v.idx()];
      ++n;
    }
    if (n == 3) dst.add_face(corners[0], corners[1], corners[2]);
  }
}

engine::Status append_base(std::string_view spec, engine::TriMesh& mesh) {
  if (spec.empty()) return engine::invalid_argument("base spec is empty");

  // split "name[:arg][@x,y,z]" when the name is a primitive; otherwise it is a path
  const std::size_t name_end = spec.find_first_of(":@");
  const std::string_view name = spec.substr(0, name_end);
  if (!is_primitive_name(name)) {
    // a typo of a primitive ("sphere:3") is not a file either: say what a spec can be
    std::error_code ec;
    if (!std::filesystem::exists(std::filesystem::path(std::string(spec)), ec) &&
        !has_mesh_extension(spec)) {
      return bad_spec(spec,
                      "no such primitive or mesh file (expected icosphere:N, cube, plane, "
                      "torus, each with an optional @x,y,z, or an .obj/.ply/.off file)");
    }
    engine::TriMesh file_mesh;
    if (auto s = engine::read_mesh(std::string(spec), file_mesh); !s) {
      return {s.code(), "base " + engine::quote_text(spec) + ": " + s.message()};
    }
    append_mesh(file_mesh, engine::Vec3(0.0f), mesh);
    return engine::Status::ok();
  }

  std::string_view rest =
      name_end == std::string_view::npos ? std::string_view{} : spec.substr(name_end);
  std::string_view arg, at;
  bool has_arg = false, has_at = false;
  if (!rest.empty() && rest.front() == ':') {
    has_arg = true;
    const std::size_t a = rest.find('@');
    arg = rest.substr(1, a == std::string_view::npos ? std::string_view::npos : a - 1);
    rest = a == std::string_view::npos ? std::string_view{} : rest.substr(a);
  }
  if (!rest.empty()) {  // starts with '@'
    has_at = true;
    at = rest.substr(1);
  }

  engine::Vec3 center(0.0f);
  if (has_at && !parse_point(at, center)) {
    return bad_spec(spec, "malformed position " + engine::quote_text(at) +
                              " (expected three finite numbers x,y,z)");
  }
  // note: the primitive's own size is a few units; placed far out, its extent overflows
  // as an upload's would (engine/mesh/mesh_limits.h)
  const engine::Vec3 reach(3.0f);
  const engine::Vec3 corners[2] = {center - reach, center + reach};
  if (auto s = engine::check_extent(corners); !s) return bad_spec(spec, s.message());

  if (name == "icosphere") {
    if (!has_arg) {
      return bad_spec(spec, "icosphere needs a level: icosphere:N with N in 0.." +
                                std::to_string(kMaxBaseIcosphereLevel));
    }
    int level = -1;
    if (!parse_int(arg, level) || level < 0 || level > kMaxBaseIcosphereLevel) {
      return bad_spec(spec, "icosphere level must be an integer in 0.." +
                                std::to_string(kMaxBaseIcosphereLevel) + ", got " +
                                engine::quote_text(arg));
    }
    append_mesh(engine::make_icosphere(level, 1.0f, center), engine::Vec3(0.0f), mesh);
    return engine::Status::ok();
  }
  if (has_arg) {
    return bad_spec(spec, std::string(name) + " takes no ':' argument (write " + std::string(name) +
                              " or " + std::string(name) + "@x,y,z)");
  }
  if (name == "cube") {
    append_mesh(engine::make_cube(1.0f, center), engine::Vec3(0.0f), mesh);
  } else if (name == "plane") {
    append_mesh(engine::make_plane(kPlaneCells, kPlaneCells, kPlaneSize, kPlaneSize), center, mesh);
  } else {  // torus
    append_mesh(engine::make_torus(kTorusMajorSegments, kTorusMinorSegments, kTorusMajorRadius,
                                   kTorusMinorRadius),
                center, mesh);
  }
  return engine::Status::ok();
}

engine::Status build_base_mesh(const std::vector<std::string>& specs, engine::TriMesh& out) {
  if (specs.empty()) return engine::invalid_argument("no base mesh given (--base SPEC)");
  engine::TriMesh mesh;
  for (const std::string& spec : specs) {
    if (auto s = append_base(spec, mesh); !s) return s;
  }
  out = std::move(mesh);
  return engine::Status::ok();
}

engine::Status build_primitive_mesh(std::string_view spec, std::size_t max_faces,
                                    engine::TriMesh& out) {
  const std::string_view name = spec.substr(0, spec.find_first_of(":@"));
  if (!is_primitive_name(name))
    return bad_spec(spec,
                    "not a primitive (expected icosphere:N, cube, plane or torus, each "
                    "with an optional @x,y,z)");
  if (name == "icosphere" && spec.size() > name.size() && spec[name.size()] == ':') {
    // refuse before building: icosphere:9 alone is 5 million faces
    std::string_view arg = spec.substr(name.size() + 1);
    arg = arg.substr(0, arg.find('@'));
    int level = -1;
    if (parse_int(arg, level) && level >= 0 && level <= kMaxBaseIcosphereLevel &&
        (std::size_t{20} << (2 * level)) > max_faces)
      return {engine::ErrorCode::kResourceExhausted,
              "base " + engine::quote_text(spec) + " has " +
                  std::to_string(std::size_t{20} << (2 * level)) + " faces, above the limit of " +
                  std::to_string(max_faces)};
  }
  engine::TriMesh mesh;
  if (auto s = append_base(spec, mesh); !s) return s;
  if (mesh.n_faces() > max_faces)
    return {engine::ErrorCode::kResourceExhausted,
            "base " + engine::quote_text(spec) + " has " + std::to_string(mesh.n_faces()) +
                " faces, above the limit of " + std::to_string(max_faces)};
  out = std::move(mesh);
  return engine::Status::ok();
}

}  // namespace sculpt::adapter
