// StaticFiles: the web page's files from a temp root. Content types, "/" -> index.html,
// caching (ETag + 304 for the revalidated files, a year for /assets/), and every way out
// of the root we could think of: "..", its percent escapes, double escapes, backslashes,
// NULs, symlinks, directories; plus the "page not built" answer and the router fallback.

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <optional>
#include <string>

#include "net/http_server.h"
#include "support/temp_dir.h"

namespace sculpt::net {
namespace {

namespace fs = std::filesystem;
using test::TempDir;

void write_file(const fs::path& p, const std::string& bytes) {
  fs::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary) << bytes;
}

std::string header(const HttpResponse& r, const std::string& name) {
  for (const auto& [n, v] : r.headers)
    if (n == name) return v;
  return {};
}

HttpRequest get(const std::string& target) {
  HttpRequest r;
  r.method = "GET";
  r.target = target;
  return r;
}

class StaticFilesTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = tmp_.path() / "root";
    write_file(root_ / "index.html", "<html>");
    write_file(root_ / "app.js", "export {}");
    write_file(root_ / "style.css", "body{}");
    write_file(root_ / "draco" / "draco_decoder.wasm", std::string("\0asm", 4));
    write_file(root_ / "logo.png", "png");
    write_file(root_ / "icon.svg", "<svg/>");
    write_file(root_ / "data.json", "{}");
    write_file(root_ / "blob.bin", "?");
    write_file(root_ / "assets" / "app-ABC123.js", "hashed");
    write_file(root_ / "odd name.js", "spaced");
    write_file(tmp_.path() / "secret.txt", "secret");  // beside the root, not under it
    fs::create_directory_symlink(tmp_.path(), root_ / "escape");
    fs::create_symlink(tmp_.path() / "secret.txt", root_ / "secret-link.txt");
    files_.emplace(root_);
  }

  HttpResponse serve(const std::string& target) { return (*files_)(get(target)); }

  TempDir tmp_;
  fs::path root_;
  std::optional<StaticFiles> files_;
};

TEST_F(StaticFilesTest, ServesFilesWithTheirContentType) {
  const struct {
    const char* target;
    const char* type;
  } cases[] = {
      {"/index.html", "text/html; charset=utf-8"},
      {"/app.js", "text/javascript; charset=utf-8"},
      {"/style.css", "text/css; charset=utf-8"},
      {"/draco/draco_decoder.wasm", "application/wasm"},
      {"/logo.png", "image/png"},
      {"/icon.svg", "image/svg+xml"},
      {"/data.json", "application/json"},
      {"/blob.bin", "application/octet-stream"},
  };
  for (const auto& c : cases) {
    const HttpResponse r = serve(c.target);
    EXPECT_EQ(r.status, 200) << c.target;
    EXPECT_EQ(r.content_type, c.type) << c.target;
    EXPECT_EQ(header(r, "X-Content-Type-Options"), "nosniff");
  }
  EXPECT_EQ(serve("/draco/draco_decoder.wasm").body, std::string("\0asm", 4));
}

TEST_F(StaticFilesTest, RootIsIndexAndTheQueryIsIgnored) {
  EXPECT_EQ(serve("/").body, "<html>");
  EXPECT_EQ(serve("/?session=abc").body, "<html>");
  EXPECT_EQ(serve("/app.js?v=2").body, "export {}");
  EXPECT_EQ(serve("/odd%20name.js").body, "spaced");
}

TEST_F(StaticFilesTest, RevalidatedFilesHaveAnETagAndA304) {
  const HttpResponse first = serve("/index.html");
  EXPECT_EQ(header(first, "Cache-Control"), "no-cache");
  const std::string etag = header(first, "ETag");
  ASSERT_FALSE(etag.empty());
  HttpRequest again = get("/index.html");
  again.headers.emplace_back("if-none-match", etag);
  const HttpResponse second = (*files_)(again);
  EXPECT_EQ(second.status, 304);
  EXPECT_TRUE(second.body.empty());
  again.headers.back().second = "\"other\"";
  EXPECT_EQ((*files_)(again).status, 200);
}

TEST_F(StaticFilesTest, HashedAssetsAreCachedForAYear) {
  const HttpResponse r = serve("/assets/app-ABC123.js");
  EXPECT_EQ(r.status, 200);
  EXPECT_EQ(header(r, "Cache-Control"), "public, max-age=31536000, immutable");
}

TEST_F(StaticFilesTest, TraversalIsRefused) {
  // note: 400 for a path that names a parent, 404 for what resolves outside the root
  const char* bad_request[] = {
      "/..",
      "/../secret.txt",
      "/%2e%2e/secret.txt",
      "/%2E%2E/secret.txt",
      "/a/../../secret.txt",
      "/..%2fsecret.txt",
      "/draco/%2e%2e/%2e%2e/secret.txt",
      "/./index.html",
      "//etc/passwd",
      "/..\\secret.txt",
      "/%5c..%5csecret.txt",
      "/index.html%00.js",
      "/%zz",
      "/%2",
      "/assets/",
  };
  for (const char* target : bad_request) EXPECT_EQ(serve(target).status, 400) << target;
  const char* not_found[] = {
      "/%252e%252e/secret.txt",  // decoded once: a file named "%2e%2e" (there is none)
      "/escape/secret.txt",      // a symlink out of the root
      "/secret-link.txt",        // a file symlink out of the root
      "/draco",                  // a directory
      "/nothing.js",
  };
  for (const char* target : not_found) EXPECT_EQ(serve(target).status, 404) << target;
  for (const char* target : bad_request)
    EXPECT_EQ(serve(target).body.find("secret"), std::string::npos);
}

TEST_F(StaticFilesTest, OtherMethodsGet405) {
  HttpRequest post = get("/index.html");
  post.method = "POST";
  const HttpResponse r = (*files_)(post);
  EXPECT_EQ(r.status, 405);
  EXPECT_EQ(header(r, "Allow"), "GET, HEAD");
}

TEST_F(StaticFilesTest, AMissingRootAnswers404WithTheMessage) {
  const StaticFiles missing(tmp_.path() / "no-such-dir", "build the page first\n");
  EXPECT_EQ(missing(get("/")).status, 404);
  EXPECT_EQ(missing(get("/")).body, "build the page first\n");
  const StaticFiles unnamed(tmp_.path() / "no-such-dir");
  EXPECT_NE(unnamed(get("/index.html")).body.find("no web root"), std::string::npos);
}

TEST(HttpRouterFallback, UnknownPathsGoToTheFallbackRoutesStayExact) {
  HttpRouter router;
  router.add("GET", "/api/sessions", [](const HttpRequest&) {
    return HttpResponse{200, {}, "api", {}};
  });
  router.set_fallback([](const HttpRequest& r) {
    return HttpResponse{200, {}, "file " + std::string(r.path()), {}};
  });
  EXPECT_EQ(router(get("/api/sessions")).body, "api");
  EXPECT_EQ(router(get("/index.html")).body, "file /index.html");
  HttpRequest post = get("/api/sessions");
  post.method = "POST";
  EXPECT_EQ(router(post).status, 405);  // a known path keeps its 405
}

TEST(StaticFilesContentType, ByExtension) {
  EXPECT_EQ(StaticFiles::content_type("/a/b.mjs"), "text/javascript; charset=utf-8");
  EXPECT_EQ(StaticFiles::content_type("/a.b/c"), "application/octet-stream");
  EXPECT_EQ(StaticFiles::content_type("/x.js.map"), "application/json");
}

}  // namespace
}  // namespace sculpt::net
