// The wire -> engine adapter on stroke files (adapter/events.h over wire/stroke_file.h):
// good lines parse and convert with the wire's defaults; every bad line is
// invalid_argument naming the file and its line; the engine refuses a bad value with the
// adapter's message; the writer round-trips.

#include "adapter/events.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "engine/mesh/primitives.h"
#include "engine/sculptor.h"

namespace sculpt::adapter {
namespace {

using wire::StrokeFile;
using wire::to_json_line;

constexpr const char* kBegin =
    R"({"begin":{"brush":{"tool":"BRUSH_TOOL_DRAW","radius":0.1,"strength":0.5,)"
    R"("detailMode":"DETAIL_MODE_CONSTANT","detailSize":0.01}}})";
constexpr const char* kDab =
    R"({"dab":{"point":{"position":{"x":0,"y":0,"z":1},"normal":{"x":0,"y":0,"z":1}},"pressure":1}})";
constexpr const char* kEnd = R"({"end":{}})";

// A brush line with `fields` spliced into an otherwise valid brush.
std::string begin_with(const std::string& fields) {
  return R"({"begin":{"brush":{"tool":"BRUSH_TOOL_DRAW","radius":0.1,)"
         R"("detailMode":"DETAIL_MODE_CONSTANT","detailSize":0.01)" +
         (fields.empty() ? "" : "," + fields) + "}}}";
}

// Parses `line` as line 3 of "s.jsonl" (after a comment and a blank line) and expects
// invalid_argument located there.
void expect_bad_line(const std::string& line, const std::string& fragment = {}) {
  StrokeFile file;
  const std::string text = "# comment\n\n" + line + "\n" + kEnd + "\n";
  const engine::Status s = adapter::parse_stroke_text(text, "s.jsonl", file);
  ASSERT_FALSE(s.is_ok()) << line;
  EXPECT_EQ(s.code(), engine::ErrorCode::kInvalidArgument) << s.message();
  EXPECT_EQ(s.message().rfind("s.jsonl:3: ", 0), 0u) << s.message();
  if (!fragment.empty()) {
    EXPECT_NE(s.message().find(fragment), std::string::npos) << s.message();
  }
  EXPECT_EQ(s.message().find('\n'), std::string::npos) << "one line: " << s.message();
}

TEST(StrokeFile, ParsesEventsWithLineNumbersSkippingBlanksAndComments) {
  // CRLF line ends, indented comment, trailing spaces, no final newline
  const std::string text = std::string("# header\r\n") + kBegin + "\r\n\r\n   # note\n" + kDab +
                           "  \n" + R"({"undo":{}})" + "\n" + R"({"redo":{}})" + "\n" + kEnd;
  StrokeFile file;
  ASSERT_TRUE(adapter::parse_stroke_text(text, "a.jsonl", file).is_ok());
  EXPECT_EQ(file.path, "a.jsonl");
  ASSERT_EQ(file.events.size(), 5u);
  EXPECT_EQ(file.events[0].line, 2);
  EXPECT_TRUE(file.events[0].event.has_begin());
  EXPECT_EQ(file.events[1].line, 5);
  EXPECT_TRUE(file.events[1].event.has_dab());
  EXPECT_TRUE(file.events[2].event.has_undo());
  EXPECT_TRUE(file.events[3].event.has_redo());
  EXPECT_EQ(file.events[4].line, 8);
  EXPECT_TRUE(file.events[4].event.has_end());
}

TEST(StrokeFile, EmptyTextHasNoEvents) {
  StrokeFile file;
  ASSERT_TRUE(adapter::parse_stroke_text("", "e.jsonl", file).is_ok());
  EXPECT_TRUE(file.events.empty());
  ASSERT_TRUE(adapter::parse_stroke_text("\n# only a comment\n\n", "e.jsonl", file).is_ok());
  EXPECT_TRUE(file.events.empty());
}

TEST(StrokeFile, ConvertsBrushWithDefaults) {
  v1::StrokeEvent ev;
  ASSERT_TRUE(parse_stroke_line(begin_with(""), ev).is_ok());
  engine::BrushSettings b;
  b.strength = 0.9f;  // must be overwritten by the wire default
  b.topology = false;
  ASSERT_TRUE(to_engine(ev.begin().brush(), b).is_ok());
  EXPECT_EQ(b.tool, engine::BrushTool::kDraw);
  EXPECT_FLOAT_EQ(b.radius_world, 0.1f);
  EXPECT_FLOAT_EQ(b.strength, 0.5f);  // unset -> 0.5
  EXPECT_TRUE(b.topology);            // unset -> on
  EXPECT_FALSE(b.invert);
  EXPECT_EQ(b.detail_mode, engine::DetailMode::kConstant);
  EXPECT_FLOAT_EQ(b.detail_size, 0.01f);
  EXPECT_FALSE(b.mirror[0] || b.mirror[1] || b.mirror[2]);
}

TEST(StrokeFile, ConvertsEveryBrushField) {
  v1::StrokeEvent ev;
  // snake_case names are accepted too (proto3 JSON)
  ASSERT_TRUE(
      parse_stroke_line(
          R"({"begin":{"strokeId":"7","brush":{"tool":"BRUSH_TOOL_CREASE","radius":0.25,)"
          R"("strength":0,"invert":true,"detail_mode":"DETAIL_MODE_RELATIVE","detailSize":3,)"
          R"("mirrorX":true,"mirrorZ":true,"topology":false}}})",
          ev)
          .is_ok());
  EXPECT_EQ(ev.begin().stroke_id(), 7u);
  engine::BrushSettings b;
  ASSERT_TRUE(to_engine(ev.begin().brush(), b).is_ok());
  EXPECT_EQ(b.tool, engine::BrushTool::kCrease);
  EXPECT_FLOAT_EQ(b.radius_world, 0.25f);
  EXPECT_FLOAT_EQ(b.strength, 0.0f);  // set to 0 is not unset
  EXPECT_TRUE(b.invert);
  EXPECT_EQ(b.detail_mode, engine::DetailMode::kRelative);
  EXPECT_FLOAT_EQ(b.detail_size, 3.0f);
  EXPECT_TRUE(b.mirror[0]);
  EXPECT_FALSE(b.mirror[1]);
  EXPECT_TRUE(b.mirror[2]);
  EXPECT_FALSE(b.topology);
}

TEST(StrokeFile, MapsEveryToolAndDetailMode) {
  const std::pair<const char*, engine::BrushTool> tools[] = {
      {"BRUSH_TOOL_DRAW", engine::BrushTool::kDraw},
      {"BRUSH_TOOL_CLAY", engine::BrushTool::kClay},
      {"BRUSH_TOOL_CREASE", engine::BrushTool::kCrease},
      {"BRUSH_TOOL_SMOOTH", engine::BrushTool::kSmooth},
      {"BRUSH_TOOL_INFLATE", engine::BrushTool::kInflate},
      {"BRUSH_TOOL_FLATTEN", engine::BrushTool::kFlatten},
      {"BRUSH_TOOL_PINCH", engine::BrushTool::kPinch},
      {"BRUSH_TOOL_GRAB", engine::BrushTool::kGrab},
      {"BRUSH_TOOL_SNAKE_HOOK", engine::BrushTool::kSnakeHook},
  };
  static_assert(std::size(tools) == engine::kBrushToolCount);
  for (const auto& [name, tool] : tools) {
    v1::StrokeEvent ev;
    const std::string line =
        R"({"begin":{"brush":{"tool":")" + std::string(name) +
        R"(","radius":0.1,"detailMode":"DETAIL_MODE_BRUSH_RELATIVE","detailSize":0.1}}})";
    ASSERT_TRUE(parse_stroke_line(line, ev).is_ok()) << name;
    engine::BrushSettings b;
    ASSERT_TRUE(to_engine(ev.begin().brush(), b).is_ok()) << name;
    EXPECT_EQ(b.tool, tool) << name;
    EXPECT_EQ(b.detail_mode, engine::DetailMode::kBrushRelative);
  }
}

TEST(StrokeFile, ConvertsDabsWithDefaults) {
  v1::StrokeEvent ev;
  ASSERT_TRUE(
      parse_stroke_line(
          R"({"dab":{"point":{"position":{"x":0.5,"y":-1,"z":2},"normal":{"z":3}},"clientSeq":"12"}})",
          ev)
          .is_ok());
  engine::Dab d;
  d.pressure = 0.25f;
  ASSERT_TRUE(to_engine(ev.dab(), d).is_ok());
  EXPECT_EQ(d.kind, engine::Dab::Kind::kSurfacePoint);
  EXPECT_EQ(d.position, engine::Vec3(0.5f, -1.0f, 2.0f));
  EXPECT_EQ(d.direction, engine::Vec3(0.0f, 0.0f, 3.0f));  // need not be unit length
  EXPECT_FLOAT_EQ(d.pressure, 1.0f);                       // unset -> 1
  EXPECT_FLOAT_EQ(d.pixel_size_world, 0.0f);

  ASSERT_TRUE(
      parse_stroke_line(
          R"({"dab":{"ray":{"origin":{"z":3},"direction":{"z":-1}},"pressure":0,"pixelSizeWorld":0.002}})",
          ev)
          .is_ok());
  ASSERT_TRUE(to_engine(ev.dab(), d).is_ok());
  EXPECT_EQ(d.kind, engine::Dab::Kind::kRay);
  EXPECT_EQ(d.position, engine::Vec3(0.0f, 0.0f, 3.0f));
  EXPECT_EQ(d.direction, engine::Vec3(0.0f, 0.0f, -1.0f));
  EXPECT_FLOAT_EQ(d.pressure, 0.0f);  // set to 0 is not unset
  EXPECT_FLOAT_EQ(d.pixel_size_world, 0.002f);
}

TEST(StrokeFile, RejectsMalformedLines) {
  expect_bad_line(R"({"dab":{"point":{"position":{"x":0,"y":0)", "cannot parse");
  expect_bad_line("not json", "cannot parse");
  expect_bad_line(R"([1, 2])", "cannot parse");
  expect_bad_line(R"({"dab":{"pont":{}}})", "cannot parse");  // unknown field (typo)
  expect_bad_line(R"({"begin":{"brush":{"tool":"BRUSH_TOOL_HAMMER","radius":0.1}}})",
                  "cannot parse");
  expect_bad_line(R"({})", "none of begin");
  expect_bad_line(R"({"begin":{}})", "no brush");
  // a float beyond the float range is not silently infinite
  expect_bad_line(begin_with(R"("strength":1e40)"));
}

TEST(StrokeFile, RejectsBadBrushes) {
  expect_bad_line(
      R"({"begin":{"brush":{"radius":0.1,"detailMode":"DETAIL_MODE_CONSTANT","detailSize":0.01}}})",
      "tool is unspecified");
  expect_bad_line(
      R"({"begin":{"brush":{"tool":42,"radius":0.1,"detailMode":"DETAIL_MODE_CONSTANT","detailSize":0.01}}})",
      "tool 42 is unknown");
  expect_bad_line(
      R"({"begin":{"brush":{"tool":"BRUSH_TOOL_DRAW","radius":0.1,"detailSize":0.01}}})",
      "detail mode is unspecified");
  expect_bad_line(
      R"({"begin":{"brush":{"tool":"BRUSH_TOOL_DRAW","radius":0.1,"detailMode":9,"detailSize":0.01}}})",
      "detail mode 9 is unknown");
  expect_bad_line(
      R"({"begin":{"brush":{"tool":"BRUSH_TOOL_DRAW","radius":"NaN","detailMode":"DETAIL_MODE_CONSTANT","detailSize":0.01}}})",
      "radius must be finite");
  expect_bad_line(
      R"({"begin":{"brush":{"tool":"BRUSH_TOOL_DRAW","radius":"Infinity","detailMode":"DETAIL_MODE_CONSTANT","detailSize":0.01}}})",
      "radius must be finite");
  expect_bad_line(
      R"({"begin":{"brush":{"tool":"BRUSH_TOOL_DRAW","radius":-1,"detailMode":"DETAIL_MODE_CONSTANT","detailSize":0.01}}})",
      "brush radius must be > 0, got -1");
  expect_bad_line(
      R"({"begin":{"brush":{"tool":"BRUSH_TOOL_DRAW","detailMode":"DETAIL_MODE_CONSTANT","detailSize":0.01}}})",
      "brush radius must be > 0, got 0");
  expect_bad_line(
      R"({"begin":{"brush":{"tool":"BRUSH_TOOL_DRAW","radius":0.1,"detailMode":"DETAIL_MODE_CONSTANT"}}})",
      "detail size must be > 0");
  expect_bad_line(
      R"({"begin":{"brush":{"tool":"BRUSH_TOOL_DRAW","radius":0.1,"detailMode":"DETAIL_MODE_CONSTANT","detailSize":"-Infinity"}}})",
      "detail size must be finite");
  expect_bad_line(begin_with(R"("strength":1.5)"), "strength must be in [0, 1], got 1.5");
  expect_bad_line(begin_with(R"("strength":-0.1)"), "strength must be in [0, 1]");
  expect_bad_line(begin_with(R"("strength":"NaN")"), "strength must be finite");
}

TEST(StrokeFile, RejectsBadDabs) {
  expect_bad_line(R"({"dab":{"pressure":1}})", "neither a point nor a ray");
  expect_bad_line(R"({"dab":{"point":{"position":{"z":1}}}})", "normal must not be zero");
  expect_bad_line(R"({"dab":{"point":{"position":{"z":1},"normal":{"x":0,"y":0,"z":0}}}})",
                  "normal must not be zero");
  expect_bad_line(R"({"dab":{"ray":{"origin":{"z":3}}}})", "ray direction must not be zero");
  // too short to normalize in float: its squared length underflows
  expect_bad_line(R"({"dab":{"ray":{"origin":{"z":3},"direction":{"z":1e-30}}}})",
                  "cannot be normalized");
  expect_bad_line(R"({"dab":{"point":{"position":{"x":"NaN"},"normal":{"z":1}}}})",
                  "position must be finite");
  expect_bad_line(R"({"dab":{"point":{"position":{"z":1},"normal":{"y":"Infinity"}}}})",
                  "normal must be finite");
  expect_bad_line(R"({"dab":{"ray":{"origin":{"x":"-Infinity"},"direction":{"z":1}}}})",
                  "origin must be finite");
  expect_bad_line(R"({"dab":{"point":{"position":{"z":1},"normal":{"z":1}},"pressure":2}})",
                  "pressure must be in [0, 1], got 2");
  expect_bad_line(R"({"dab":{"point":{"position":{"z":1},"normal":{"z":1}},"pressure":"NaN"}})",
                  "pressure must be finite");
  expect_bad_line(
      R"({"dab":{"point":{"position":{"z":1},"normal":{"z":1}},"pixelSizeWorld":-0.5}})",
      "pixel size must be >= 0");
}

TEST(StrokeFile, EngineRefusesABadValueWithTheAdaptersMessage) {
  // why: one message per error: the engine's own guard and the adapter run one check
  v1::StrokeEvent ev;
  ASSERT_TRUE(parse_stroke_line(begin_with(""), ev).is_ok());
  ev.mutable_begin()->mutable_brush()->set_radius(-1.0f);
  engine::BrushSettings converted;
  const engine::Status from_wire = to_engine(ev.begin(), converted);
  ASSERT_FALSE(from_wire.is_ok());
  EXPECT_EQ(from_wire.message(), "brush radius must be > 0, got -1");

  engine::Sculptor sculptor{engine::AdaptiveMesh(engine::make_icosphere(2, 1.0f))};
  engine::BrushSettings b;
  b.radius_world = -1.0f;
  const engine::Status from_engine = sculptor.begin_stroke(b);
  EXPECT_EQ(from_engine.code(), from_wire.code());
  EXPECT_EQ(from_engine.message(), from_wire.message());

  engine::Dab d;  // zero normal
  d.position = engine::Vec3(0.0f, 0.0f, 1.0f);
  engine::BrushSettings good;
  ASSERT_TRUE(sculptor.begin_stroke(good).is_ok());
  EXPECT_EQ(sculptor.dab(d).message(), "dab normal must not be zero");
  v1::StrokeEvent dab_event;
  ASSERT_TRUE(
      wire::parse_stroke_line(R"({"dab":{"point":{"position":{"z":1}}}})", dab_event, nullptr));
  engine::Dab converted_dab;
  EXPECT_EQ(to_engine(dab_event.dab(), converted_dab).message(), "dab normal must not be zero");
}

TEST(StrokeFile, ReportsTheFirstBadLine) {
  StrokeFile file;
  const std::string text =
      std::string(kBegin) + "\n" + kDab + "\n" + "{oops\n" + R"({"dab":{"pressure":1}})" + "\n";
  const engine::Status s = adapter::parse_stroke_text(text, "dir/strokes.jsonl", file);
  ASSERT_FALSE(s.is_ok());
  EXPECT_EQ(s.message().rfind("dir/strokes.jsonl:3: ", 0), 0u) << s.message();
}

TEST(StrokeFile, MissingFileIsNotFound) {
  StrokeFile file;
  const engine::Status s = adapter::read_stroke_file("/nonexistent/dir/strokes.jsonl", file);
  EXPECT_EQ(s.code(), engine::ErrorCode::kNotFound);
  EXPECT_NE(s.message().find("/nonexistent/dir/strokes.jsonl"), std::string::npos);
}

TEST(StrokeFile, ReadsTheCommittedStandardScenario) {
  // regression: the file scripts/make-standard-stroke.mjs writes (docs/stroke-files.md)
  StrokeFile file;
  const engine::Status s = adapter::read_stroke_file(SCULPT_TEST_DATA_DIR "/standard.jsonl", file);
  ASSERT_TRUE(s.is_ok()) << s.message();
  ASSERT_EQ(file.events.size(), 130u);
  ASSERT_TRUE(file.events.front().event.has_begin());
  ASSERT_TRUE(file.events.back().event.has_end());
  engine::BrushSettings b;
  ASSERT_TRUE(to_engine(file.events.front().event.begin().brush(), b).is_ok());
  EXPECT_EQ(b.tool, engine::BrushTool::kDraw);
  EXPECT_FLOAT_EQ(b.radius_world, 0.1f);
  EXPECT_FLOAT_EQ(b.detail_size, 0.01f);
  // property: every dab centre is on the unit sphere in the xz-plane, normal = position,
  // 0.02 rad from the previous one
  float previous = 0.0f;
  for (int i = 0; i < 128; ++i) {
    engine::Dab d;
    ASSERT_TRUE(to_engine(file.events[static_cast<std::size_t>(i) + 1].event.dab(), d).is_ok());
    EXPECT_NEAR(d.position.norm(), 1.0f, 1e-6f);
    EXPECT_EQ(d.position[1], 0.0f);
    EXPECT_EQ(d.position, d.direction);
    EXPECT_FLOAT_EQ(d.pressure, 1.0f);
    const float a = std::atan2(d.position[0], d.position[2]);
    EXPECT_NEAR(a, (static_cast<float>(i) - 63.5f) * 0.02f, 1e-6f);
    if (i > 0) {
      EXPECT_NEAR(a - previous, 0.02f, 1e-6f);
    }
    previous = a;
  }
}

TEST(StrokeFile, ExamplesAndBadFilesBehave) {
  for (const char* name : {"draw_ray", "undo_redo", "symmetry", "relative_detail"}) {
    StrokeFile file;
    const engine::Status s = adapter::read_stroke_file(
        std::string(SCULPT_TEST_DATA_DIR "/examples/") + name + ".jsonl", file);
    EXPECT_TRUE(s.is_ok()) << name << ": " << s.message();
    EXPECT_FALSE(file.events.empty()) << name;
  }
  // value errors are the reader's; a dab outside a stroke is the engine's (replay)
  const std::pair<const char*, int> bad[] = {
      {"nan_radius", 2}, {"negative_radius", 3}, {"malformed", 4}, {"unknown_tool", 2}};
  for (const auto& [name, line] : bad) {
    StrokeFile file;
    const std::string path = std::string(SCULPT_TEST_DATA_DIR "/bad/") + name + ".jsonl";
    const engine::Status s = adapter::read_stroke_file(path, file);
    EXPECT_EQ(s.code(), engine::ErrorCode::kInvalidArgument) << name;
    EXPECT_EQ(s.message().rfind(path + ":" + std::to_string(line) + ": ", 0), 0u) << s.message();
  }
  StrokeFile file;
  EXPECT_TRUE(adapter::read_stroke_file(SCULPT_TEST_DATA_DIR "/bad/dab_outside_stroke.jsonl", file)
                  .is_ok());
}

TEST(StrokeFile, WriterRoundTrips) {
  v1::StrokeEvent ev;
  auto* brush = ev.mutable_begin()->mutable_brush();
  brush->set_tool(v1::BRUSH_TOOL_CLAY);
  brush->set_radius(0.1f);
  brush->set_strength(0.0f);  // present although zero
  brush->set_detail_mode(v1::DETAIL_MODE_CONSTANT);
  brush->set_detail_size(0.01f);
  brush->set_mirror_y(true);
  const std::string line = to_json_line(ev);
  EXPECT_EQ(line.find('\n'), std::string::npos);
  EXPECT_NE(line.find("\"detailMode\":\"DETAIL_MODE_CONSTANT\""), std::string::npos) << line;
  EXPECT_NE(line.find("\"radius\":0.1"), std::string::npos) << line;  // shortest float text
  v1::StrokeEvent back;
  ASSERT_TRUE(parse_stroke_line(line, back).is_ok()) << line;
  EXPECT_TRUE(back.begin().brush().has_strength());
  EXPECT_EQ(back.SerializeAsString(), ev.SerializeAsString());

  v1::StrokeEvent dab;
  auto* p = dab.mutable_dab()->mutable_point();
  p->mutable_position()->set_x(0.123456789f);
  p->mutable_position()->set_z(-1e-7f);
  p->mutable_normal()->set_z(1.0f);
  dab.mutable_dab()->set_pressure(0.75f);
  ASSERT_TRUE(parse_stroke_line(to_json_line(dab), back).is_ok());
  EXPECT_EQ(back.SerializeAsString(), dab.SerializeAsString());  // floats exact

  v1::StrokeEvent end;
  end.mutable_end();
  EXPECT_EQ(to_json_line(end), R"({"end":{}})");
}

}  // namespace
}  // namespace sculpt::adapter
