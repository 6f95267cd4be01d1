#pragma once
// TempDir: a scratch directory for one test, removed with everything in it when the object
// goes. Header-only, so the unit and the integration test binaries share it.

#include <stdlib.h>  // mkdtemp

#include <filesystem>
#include <stdexcept>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

namespace sculpt::test {

class TempDir {
 public:
  // Makes `<system temp dir>/<prefix>-XXXXXX` with mkdtemp: unique across the threads and
  // processes of concurrent test runs (ctest -j), created empty with mode 0700. Throws
  // std::runtime_error when it cannot be made (gtest reports it as the test's failure).
  explicit TempDir(std::string_view prefix = "sculpt-test") {
    std::string pattern =
        (std::filesystem::temp_directory_path() / (std::string(prefix) + "-XXXXXX")).string();
    std::vector<char> buf(pattern.begin(), pattern.end());
    buf.push_back('\0');
    if (mkdtemp(buf.data()) == nullptr) throw std::runtime_error("mkdtemp failed for " + pattern);
    path_ = buf.data();
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  const std::filesystem::path& path() const { return path_; }
  std::string str() const { return path_.string(); }
  // The path of `name` inside the directory (not created).
  std::string file(std::string_view name) const { return (path_ / name).string(); }

 private:
  std::filesystem::path path_;
};

}  // namespace sculpt::test
