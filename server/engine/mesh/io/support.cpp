#include "engine/mesh/io/support.h"

#include <charconv>
#include <cmath>
#include <limits>
#include <system_error>

namespace sculpt::engine::io {

Status at(const std::string& where, const Status& s) {
  return {s.code(), where + ": " + s.message()};
}

bool parse_int(std::string_view t, std::int64_t& out) {
  if (!t.empty() && t[0] == '+') t.remove_prefix(1);
  const char* end = t.data() + t.size();
  const auto r = std::from_chars(t.data(), end, out);
  return !t.empty() && r.ec == std::errc() && r.ptr == end;
}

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

bool to_float(double d, float& out) {
  if (std::isfinite(d) && std::fabs(d) > std::numeric_limits<float>::max()) return false;
  out = static_cast<float>(d);  // nan and inf pass through, rejected as non-finite later
  return true;
}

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

Status check_compacted(const TriMesh& mesh) {
  for (const auto v : mesh.all_vertices())
    if (mesh.status(v).deleted())
      return failed_precondition("mesh has deleted elements; compact it first");
  for (const auto f : mesh.all_faces())
    if (mesh.status(f).deleted())
      return failed_precondition("mesh has deleted elements; compact it first");
  return Status::ok();
}

}  // namespace sculpt::engine::io
