#include "cli/common.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>

namespace sculpt::cli {

bool Args::parse(const std::vector<std::string>& valued, const std::vector<std::string>& switches,
                 std::string* error) {
  const auto in = [](const std::vector<std::string>& v, const std::string& s) {
    return std::find(v.begin(), v.end(), s) != v.end();
  };
  for (std::size_t i = 0; i < args_.size(); ++i) {
    const std::string& a = args_[i];
    if (a.size() < 2 || a.rfind("--", 0) != 0) {
      if (a == "-h") {
        values_.emplace_back("--help", "");
        continue;
      }
      positionals_.push_back(a);
      continue;
    }
    const std::size_t eq = a.find('=');
    const std::string flag = a.substr(0, eq);
    if (in(switches, flag)) {
      if (eq != std::string::npos) {
        *error = flag + " takes no value";
        return false;
      }
      values_.emplace_back(flag, "");
    } else if (in(valued, flag)) {
      if (eq != std::string::npos) {
        values_.emplace_back(flag, a.substr(eq + 1));
      } else if (i + 1 < args_.size()) {
        values_.emplace_back(flag, args_[++i]);
      } else {
        *error = flag + " needs a value";
        return false;
      }
    } else {
      *error = "unknown option " + flag;
      return false;
    }
  }
  return true;
}

std::optional<std::string> Args::value(const std::string& flag) const {
  std::optional<std::string> v;
  for (const auto& [f, x] : values_)
    if (f == flag) v = x;  // the last one wins
  return v;
}

bool Args::has(const std::string& flag) const {
  for (const auto& [f, x] : values_)
    if (f == flag) return true;
  return false;
}

int usage_error(const std::string& message, const std::string& usage) {
  std::cerr << "sculpt-client: " << message << "\n\n" << usage;
  return kExitBadInput;
}

int fail(int code, const std::string& message) {
  std::cerr << "sculpt-client: " << message << "\n";
  return code;
}

std::string describe(const grpc::Status& status) {
  return std::string(client::status_code_name(status.error_code())) + ": " + status.error_message();
}

int report_status(const GlobalOptions& g, const std::string& what, const grpc::Status& status,
                  grpc::Channel* channel) {
  const grpc::StatusCode code = status.error_code();
  const bool never_connected = code == grpc::StatusCode::DEADLINE_EXCEEDED && channel != nullptr &&
                               channel->GetState(false) != GRPC_CHANNEL_READY;
  if (code == grpc::StatusCode::UNAVAILABLE || never_connected) {
    return fail(kExitUnreachable,
                "cannot reach the server at " + g.server + " (" + what + "): " + describe(status));
  }
  if (code == grpc::StatusCode::NOT_FOUND) {
    return fail(kExitRuntime, what + ": " + describe(status));
  }
  if (code == grpc::StatusCode::INVALID_ARGUMENT) {
    return fail(kExitBadInput, what + ": " + describe(status));
  }
  return fail(kExitRuntime, what + " failed: " + describe(status));
}

std::string hex64(std::uint64_t v) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(v));
  return buf;
}

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  // nearest rank: the smallest value with at least q of the samples at or below it
  const double rank = std::ceil(q * static_cast<double>(v.size()));
  const std::size_t i =
      static_cast<std::size_t>(std::clamp(rank, 1.0, static_cast<double>(v.size())));
  return v[i - 1];
}

std::optional<double> parse_number(const std::string& text) {
  if (text.empty()) return std::nullopt;
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (end != text.c_str() + text.size() || !std::isfinite(v) || v < 0) return std::nullopt;
  return v;
}

std::string json_string(const std::string& s) {
  std::string out = "\"";
  for (const char c : s) {
    switch (c) {
      case '"':
        out += "\\\"";
        break;
      case '\\':
        out += "\\\\";
        break;
      case '\n':
        out += "\\n";
        break;
      case '\r':
        out += "\\r";
        break;
      case '\t':
        out += "\\t";
        break;
      default:
        if (static_cast<unsigned char>(c) < 0x20) {
          char buf[8];
          std::snprintf(buf, sizeof buf, "\\u%04x", c);
          out += buf;
        } else {
          out += c;
        }
    }
  }
  return out + "\"";
}

client::SessionClient connect(const GlobalOptions& g, const std::string& session_id) {
  client::SessionClient c = client::SessionClient::connect(g.server, g.channel);
  if (!session_id.empty()) c.set_key(session_id, g.key);
  c.set_operator_token(g.operator_token);
  return c;
}

}  // namespace sculpt::cli
