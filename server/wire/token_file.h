#pragma once
// The operator token's file (`--admin-token-file FILE`, docs/server.md "Access"): the token
// is its first line, a trailing CR dropped. The server reads it to know its operator, the
// client CLI and the load generator to be it: one reader, so they agree on the format.

#include <string>

namespace sculpt::wire {

// False with *error set ("cannot read --admin-token-file PATH", or its first line is empty).
bool read_token_file(const std::string& path, std::string* token, std::string* error);

}  // namespace sculpt::wire
