// The simavr node as bus::SimBus drives it: words handed over after the fact (their stop bit
// already in the past), the reply taken with its wire times.
#include "fil/sim_node.h"

#include <gtest/gtest.h>

#include "protocol/master.h"

namespace plumb::fil {
namespace {

TEST(SimavrSimNode, AnswersWordsDeliveredLikeTheSimBusDoes) {
  Result<FirmwareImages> images =
      find_firmware_images({std::string(PLUMB_BINARY_DIR) + "/firmware",
                            std::string(PLUMB_SOURCE_DIR) + "/build/firmware"});
  ASSERT_TRUE(images.ok()) << images.status().message();
  SimavrSimNodeOptions o;
  o.images = images.value();
  o.address = 9;
  o.seed = 3;
  auto node = make_simavr_sim_node(o);
  ASSERT_TRUE(node.ok()) << node.status().message();
  bus::SimNode& n = *node.value();
  EXPECT_EQ(n.address(), 9);

  const double char_s = 11.0 / 115200;
  n.advance_to(0.200);  // start-up (the bootloader's CRC check, ~90 ms)
  protocol::Request request = protocol::make_get_config(9, 77);
  double end = 0.200 - 0.001;
  for (uint16_t w : request.words()) {
    end += char_s;
    n.on_word(w, std::min(end, 0.200));
  }
  n.advance_to(0.215);
  std::vector<bus::TimedWord> out = n.take_output();
  std::vector<uint8_t> bytes;
  for (const bus::TimedWord& w : out) {
    EXPECT_EQ(w.word & protocol::kAddressFlag, 0);
    EXPECT_GT(w.end_s, 0.200);
    bytes.push_back(static_cast<uint8_t>(w.word));
  }
  Result<protocol::ReplyFrame> reply = protocol::parse_reply(bytes);
  ASSERT_TRUE(reply.ok()) << reply.status().message();
  EXPECT_TRUE(protocol::match_reply(request, reply.value()).ok());
  Result<protocol::Config> config = protocol::parse_config(reply.value());
  ASSERT_TRUE(config.ok()) << config.status().message();
  EXPECT_EQ(config->bin_samples, 80);
}

}  // namespace
}  // namespace plumb::fil
