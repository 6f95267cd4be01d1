#include "wire/token_file.h"

#include <fstream>

namespace sculpt::wire {

bool read_token_file(const std::string& path, std::string* token, std::string* error) {
  std::ifstream in(path);
  if (!in) {
    *error = "cannot read --admin-token-file " + path;
    return false;
  }
  std::getline(in, *token);
  if (!token->empty() && token->back() == '\r') token->pop_back();
  if (token->empty()) {
    *error = "--admin-token-file " + path + ": the first line (the token) is empty";
    return false;
  }
  return true;
}

}  // namespace sculpt::wire
