// `serve --encode-speed N`: the Draco speed of every chunk encode, an operator's trade of
// bytes on the wire for server CPU. Two real servers sculpt the same stroke, one at the
// default (7, edgebreaker) and one at 10 (sequential): the geometry every replica decodes
// must be the same, only the size of the chunks differs.

#include "integration/support.h"

namespace sculpt::integration {
namespace {

class EncodeSpeed : public ServerTest {};

struct Sculpted {
  v1::SessionInfo info;
  std::uint64_t replica_checksum = 0;
  double bytes_per_chunk = 0;
};

// Creates an icosphere:3 session on the server behind `client`, sculpts one stroke into it
// and reads back its state, its replica's checksum and the server's encoded bytes per chunk.
void sculpt_one_stroke(client::SessionClient& client, int http_port, Sculpted& out) {
  const auto created = client.create_session("speed", "icosphere:3");
  ASSERT_TRUE(created.ok()) << describe(created.status);
  Participant p(client, created.value.session_id(), "ada");
  ASSERT_TRUE(p.wait_ready());
  ASSERT_TRUE(send_all(p, stroke(test_brush(), arc_dabs(24, 0.3, -0.6, 0.6))));
  const auto info = client.get_session(created.value.session_id());
  ASSERT_TRUE(info.ok()) << describe(info.status);
  ASSERT_TRUE(p.wait_replica_seq(info.value.seq()));
  EXPECT_TRUE(p.apply_errors.empty()) << p.apply_errors.front();
  EXPECT_EQ(hex64(p.replica().checksum()), hex64(info.value.mirror_checksum()))
      << "the replica does not decode what the server encoded";
  out.info = info.value;
  out.replica_checksum = p.replica().checksum();
  const HttpResponse metrics = http_get(http_port, "/metrics");
  const auto bytes = metric_sum(metrics.body, "sculpt_chunk_bytes_encoded_total");
  const auto chunks = metric_sum(metrics.body, "sculpt_chunks_encoded_total");
  ASSERT_TRUE(bytes && chunks && *chunks > 0) << metrics.body;
  out.bytes_per_chunk = *bytes / *chunks;
}

TEST_F(EncodeSpeed, SequentialChunksCarryTheSameGeometryInMoreBytes) {
  ASSERT_NO_FATAL_FAILURE(start_server());
  std::vector<std::string> args = default_args();
  args.insert(args.end(), {"--encode-speed", "10"});
  ServerProcess* fast = start_extra_server(args);
  ASSERT_NE(fast, nullptr);
  client::SessionClient fast_client = client::SessionClient::connect(fast->grpc_target());

  Sculpted standard, sequential;
  ASSERT_NO_FATAL_FAILURE(sculpt_one_stroke(*client_, server_->http_port(), standard));
  ASSERT_NO_FATAL_FAILURE(sculpt_one_stroke(fast_client, fast->http_port(), sequential));
  EXPECT_EQ(sequential.info.seq(), standard.info.seq());
  EXPECT_EQ(sequential.info.faces(), standard.info.faces());
  EXPECT_GT(standard.info.faces(), 1280u) << "the stroke refined nothing";
  EXPECT_EQ(hex64(sequential.replica_checksum), hex64(standard.replica_checksum))
      << "the encode speed changed the geometry the replicas see";
  // sequential connectivity keeps every index: measured 2.4x to 6x bigger than edgebreaker
  EXPECT_GT(sequential.bytes_per_chunk, 1.5 * standard.bytes_per_chunk);
}

TEST_F(EncodeSpeed, AnOutOfRangeSpeedIsRefusedAtStartup) {
  for (const char* bad : {"11", "-1", "fast"}) {
    ServerOptions options;
    options.extra_args = {"--encode-speed", bad};
    ServerProcess server(options);
    std::string error;
    EXPECT_FALSE(server.start(&error)) << "--encode-speed " << bad << " was accepted";
    EXPECT_NE(error.find("--encode-speed"), std::string::npos) << error;
  }
}

}  // namespace
}  // namespace sculpt::integration
