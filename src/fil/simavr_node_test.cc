// Tests of the harness itself against its own small AVR program (testfw/echo.c), so that a
// failure in the node-firmware tests points at the firmware, not at the plumbing.
#include "fil/simavr_node.h"

#include <gtest/gtest.h>

#include <array>
#include <string>

namespace plumb::fil {
namespace {

const std::string kEchoApp = std::string(FIL_TESTFW_DIR) + "/echo-app-atmega8.elf";
const std::string kEchoBoot = std::string(FIL_TESTFW_DIR) + "/echo-boot-atmega8.elf";

// A register file of 16 bytes with an auto-incrementing register pointer.
class RegisterDevice : public TwiDevice {
 public:
  explicit RegisterDevice(uint8_t address) : address_(address) {}
  uint8_t address() const override { return address_; }
  bool start(bool read) override {
    ++starts;
    first_write_ = !read;
    return true;
  }
  bool write(uint8_t byte) override {
    if (node != nullptr) write_cycles.push_back(node->cycle());
    if (first_write_) {
      pointer_ = byte & 0x0F;
      first_write_ = false;
    } else {
      regs[pointer_++ & 0x0F] = byte;
    }
    return true;
  }
  uint8_t read() override { return regs[pointer_++ & 0x0F]; }
  void stop() override { ++stops; }

  std::array<uint8_t, 16> regs{};
  const SimavrNode* node = nullptr;  // when set, write() records the cycle
  std::vector<uint64_t> write_cycles;
  int starts = 0;
  int stops = 0;

 private:
  uint8_t address_;
  uint8_t pointer_ = 0;
  bool first_write_ = false;
};

std::unique_ptr<SimavrNode> make_node() {
  auto node = SimavrNode::create({});
  EXPECT_TRUE(node.ok()) << node.status().message();
  return std::move(node).value();
}

// Power-on and 1 ms for the program's start-up: words sent before it enables the receiver
// are lost, as on the real part.
void boot(SimavrNode& node) {
  node.power_on();
  node.run_cycles(node.frequency_hz() / 1000);
}

// Runs until `n` words have come back (or 2 ms of simulated time pass).
std::vector<uint16_t> exchange(SimavrNode& node, const std::vector<uint16_t>& words, size_t n) {
  node.take_output();
  node.send(words);
  node.run_until([&] { return node.output().size() >= n; }, node.frequency_hz() / 500);
  std::vector<uint16_t> out;
  for (const UartWord& w : node.take_output()) out.push_back(w.word);
  return out;
}

TEST(SimavrNode, RejectsUnknownCoreAndMissingImage) {
  SimavrNodeOptions options;
  options.mcu = "atmega8535";
  auto bad = SimavrNode::create(options);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("no core named 'atmega8535'"), std::string::npos);

  auto node = make_node();
  Status s = node->load_elf("/nonexistent/node.elf");
  EXPECT_EQ(s.code(), StatusCode::kUnavailable);
  EXPECT_NE(s.message().find("/nonexistent/node.elf"), std::string::npos);
}

TEST(SimavrNode, NinthBitBothWays) {
  auto node = make_node();
  ASSERT_TRUE(node->load_elf(kEchoApp).ok());
  boot(*node);
  // Another node's address: the program stays silent.
  EXPECT_TRUE(exchange(*node, {0x106, 'E', 7}, 1).empty());
  // A data word 0x05 (9th bit clear) is not an address either.
  EXPECT_TRUE(exchange(*node, {0x005, 'E', 7}, 1).empty());
  // Its own address: the reply has the 9th bit set, the echo has it clear.
  EXPECT_EQ(exchange(*node, {0x105}, 1), std::vector<uint16_t>({0x100 | 'A'}));
  EXPECT_EQ(exchange(*node, {'E', 0x41}, 1), std::vector<uint16_t>({0x42}));
  EXPECT_EQ(node->rxb8_order_violations(), 0);
  EXPECT_EQ(node->rx_overruns(), 0);
}

// A program that reads UDR before UCSRB never sees the 9th bit: the harness counts it.
TEST(SimavrNode, ReadingUdrBeforeUcsrbIsCounted) {
  auto node = make_node();
  ASSERT_TRUE(node->load_elf(kEchoApp).ok());
  boot(*node);
  ASSERT_EQ(exchange(*node, {0x105}, 1).size(), 1u);
  EXPECT_EQ(node->rxb8_order_violations(), 0);
  EXPECT_EQ(exchange(*node, {'U', 0x033}, 1), std::vector<uint16_t>({0x33}));
  EXPECT_EQ(node->rxb8_order_violations(), 1);
  EXPECT_EQ(exchange(*node, {'E', 1}, 1), std::vector<uint16_t>({2}));
  EXPECT_EQ(node->rxb8_order_violations(), 1);
}

// simavr 1.6 never delivers an interrupt whose flag rose while it was disabled; the part does
// as soon as the enable bit is set. The harness restores that for TXC.
TEST(SimavrNode, TransmitCompleteInterruptFiresWhenEnabledAfterTheFlag) {
  auto node = make_node();
  ASSERT_TRUE(node->load_elf(kEchoApp).ok());
  boot(*node);
  ASSERT_EQ(exchange(*node, {0x105}, 1).size(), 1u);
  EXPECT_EQ(exchange(*node, {'T'}, 2), std::vector<uint16_t>({'x', 'T'}));
}

// A shorter watchdog period set while the watchdog runs takes effect at once (simavr 1.6 kept
// the old 2 s): the program resets about 16 ms after 'X' (2048 cycles of the 128 kHz
// watchdog oscillator) and answers its address again.
TEST(SimavrNode, WatchdogPrescalerChangeTakesEffectAtOnce) {
  auto node = make_node();
  ASSERT_TRUE(node->load_elf(kEchoApp).ok());
  boot(*node);
  ASSERT_EQ(exchange(*node, {0x105}, 1).size(), 1u);
  node->send({'X'});
  node->run_until([&] { return node->send_done(); }, 100000);
  uint64_t sent = node->line_to_node_idle_cycle();
  node->run_until([&] { return node->pc() < 0x10; }, node->frequency_hz());  // reset vector
  double reset_ms = 1e3 * static_cast<double>(node->cycle() - sent) / node->frequency_hz();
  EXPECT_GT(reset_ms, 15.0);
  EXPECT_LT(reset_ms, 18.0);
  node->run_cycles(node->frequency_hz() / 1000);
  EXPECT_EQ(exchange(*node, {0x105}, 1), std::vector<uint16_t>({0x100 | 'A'}));
}

TEST(SimavrNode, WordTimingFollowsTheProgrammedBaudRate) {
  auto node = make_node();
  ASSERT_TRUE(node->load_elf(kEchoApp).ok());
  boot(*node);
  node->run_cycles(1000);
  // UBRR = 3, no U2X: 64 cycles per bit; 1 start + 9 data + 1 stop bits.
  EXPECT_EQ(node->word_cycles(), 11u * 64u);
  node->send({0x105, 'E', 1, 'E', 2});
  node->run_until([&] { return node->output().size() >= 3; }, 100000);
  auto out = node->take_output();
  ASSERT_EQ(out.size(), 3u);
  // The replies cannot leave the wire faster than one word time apart.
  for (size_t i = 1; i < out.size(); ++i) {
    EXPECT_GE(out[i].end_cycle - out[i - 1].end_cycle, node->word_cycles());
  }
  // The echo of 'E' 1 is written after its argument word has fully arrived.
  EXPECT_GE(out[1].write_cycle, 3 * node->word_cycles());
}

TEST(SimavrNode, TwiReadAndWriteReachTheDevice) {
  auto node = make_node();
  RegisterDevice dev(0x1C);
  for (int i = 0; i < 16; ++i) dev.regs[i] = static_cast<uint8_t>(0x30 + i);
  node->attach(&dev);
  ASSERT_TRUE(node->load_elf(kEchoApp).ok());
  boot(*node);
  ASSERT_EQ(exchange(*node, {0x105}, 1).size(), 1u);
  EXPECT_EQ(exchange(*node, {'R', 0x1C, 0x03, 4}, 4),
            std::vector<uint16_t>({0x33, 0x34, 0x35, 0x36}));
  EXPECT_EQ(exchange(*node, {'W', 0x1C, 0x0A, 0x99}, 1), std::vector<uint16_t>({'K'}));
  EXPECT_EQ(dev.regs[0x0A], 0x99);
  EXPECT_EQ(exchange(*node, {'R', 0x1C, 0x0A, 1}, 1), std::vector<uint16_t>({0x99}));
  // Nobody at 0x48: the address is not acknowledged.
  EXPECT_EQ(exchange(*node, {'R', 0x48, 0x00, 2}, 1), std::vector<uint16_t>({'N'}));
  // Each register read is a write of the register pointer, a repeated START and the reads:
  // two transactions for the device. The write is one.
  EXPECT_EQ(dev.starts, 5);
  EXPECT_EQ(dev.stops, 5);
}

// Two bytes written back to back are one byte time apart: 9 SCL periods of 16 + 2·TWBR
// cycles (TWBR = 1: 18 cycles) with the bus timing on; simavr's own 9 µs (66 cycles) without.
TEST(SimavrNode, TwiBytesTakeTheProgrammedSclTime) {
  for (bool bus_timing : {true, false}) {
    SimavrNodeOptions options;
    options.twi_bus_timing = bus_timing;
    auto created = SimavrNode::create(options);
    ASSERT_TRUE(created.ok());
    SimavrNode& node = *created.value();
    RegisterDevice dev(0x1C);
    dev.node = &node;
    node.attach(&dev);
    ASSERT_TRUE(node.load_elf(kEchoApp).ok());
    boot(node);
    ASSERT_EQ(exchange(node, {0x105}, 1).size(), 1u);
    ASSERT_EQ(exchange(node, {'W', 0x1C, 0x02, 0x55}, 1), std::vector<uint16_t>({'K'}));
    ASSERT_EQ(dev.write_cycles.size(), 2u);
    uint64_t gap = dev.write_cycles[1] - dev.write_cycles[0];
    uint64_t byte_time = bus_timing ? 9 * 18 : 66;
    EXPECT_GE(gap, byte_time) << "bus_timing " << bus_timing;
    EXPECT_LE(gap, byte_time + 30) << "bus_timing " << bus_timing;
  }
}

TEST(SimavrNode, ReceiveOverrunIsCountedLikeTheHardware) {
  auto node = make_node();
  ASSERT_TRUE(node->load_elf(kEchoApp).ok());
  boot(*node);
  ASSERT_EQ(exchange(*node, {0x105}, 1).size(), 1u);
  // 'S' 20 stalls for 20480 cycles (~29 word times) without reading; five more words
  // arrive meanwhile: two fit the receive buffer, three are lost.
  node->send({'S', 20, 'E', 10, 'E', 20, 'E'});
  node->run_until([&] { return node->output().size() >= 2 && node->send_done(); }, 200000);
  node->run_cycles(20000);
  std::vector<uint16_t> out;
  for (const UartWord& w : node->take_output()) out.push_back(w.word);
  EXPECT_EQ(node->rx_overruns(), 3);
  EXPECT_EQ(out, std::vector<uint16_t>({'S', 11}));
}

TEST(SimavrNode, StackDepthByPaintAndBySpAgree) {
  auto node = make_node();
  ASSERT_TRUE(node->load_elf(kEchoApp).ok());
  boot(*node);
  ASSERT_EQ(exchange(*node, {0x105}, 1).size(), 1u);
  ASSERT_EQ(exchange(*node, {'P', 100}, 1), std::vector<uint16_t>({'P'}));
  int by_sp = node->stack_depth_by_sp();
  int by_paint = node->stack_depth_by_paint();
  EXPECT_GT(by_sp, 100);
  // Each push writes the byte at SP and then decrements it, so the lowest written byte is
  // one above the lowest SP: both methods see the same depth.
  EXPECT_EQ(by_paint, by_sp);

  // Pushing 60 more bytes deepens both by exactly 60.
  ASSERT_EQ(exchange(*node, {'P', 160}, 1), std::vector<uint16_t>({'P'}));
  EXPECT_EQ(node->stack_depth_by_sp(), by_sp + 60);
  EXPECT_EQ(node->stack_depth_by_paint(), by_paint + 60);

  // A power-on repaints and starts over.
  boot(*node);
  node->run_cycles(2000);
  EXPECT_LT(node->stack_depth_by_paint(), by_paint);
}

TEST(SimavrNode, ResetVectorSelectsTheBootSectionImage) {
  auto node = make_node();
  ASSERT_TRUE(node->load_elf(kEchoApp).ok());
  ASSERT_TRUE(node->load_elf(kEchoBoot).ok());
  // Both images are in flash at once: the application's vectors at 0, the boot copy's at
  // 0x1800 (an rjmp/jmp opcode, not erased flash).
  EXPECT_NE(node->flash_byte(0x1801), 0xFF);
  EXPECT_NE(node->flash_byte(0x0001), 0xFF);
  boot(*node);
  EXPECT_EQ(exchange(*node, {0x105}, 1), std::vector<uint16_t>({0x100 | 'A'}));
  node->set_reset_vector(0x1800);
  boot(*node);
  EXPECT_EQ(exchange(*node, {0x105}, 1), std::vector<uint16_t>({0x100 | 'B'}));
}

TEST(SimavrNode, ReadImageMatchesWhatLoadingWrites) {
  auto image = SimavrNode::read_image(kEchoBoot);
  ASSERT_TRUE(image.ok()) << image.status().message();
  EXPECT_EQ(image->base, 0x1800u);
  ASSERT_FALSE(image->bytes.empty());
  auto node = make_node();
  ASSERT_TRUE(node->load_elf(kEchoBoot).ok());
  for (size_t i = 0; i < image->bytes.size(); ++i) {
    ASSERT_EQ(node->flash_byte(image->base + static_cast<uint32_t>(i)), image->bytes[i]) << i;
  }
  EXPECT_EQ(node->flash_byte(0), 0xFF);  // nothing below the boot section
}

TEST(SimavrNode, FlashAndEepromSurvivePowerOn) {
  auto node = make_node();
  ASSERT_TRUE(node->load_elf(kEchoApp).ok());
  EXPECT_EQ(node->read_eeprom().size(), 512u);
  EXPECT_EQ(node->read_eeprom()[7], 0xFF);  // erased
  node->write_eeprom(5, {1, 2, 3});
  boot(*node);
  boot(*node);
  std::vector<uint8_t> ee = node->read_eeprom();
  EXPECT_EQ(ee[4], 0xFF);
  EXPECT_EQ(ee[5], 1);
  EXPECT_EQ(ee[7], 3);
  EXPECT_EQ(exchange(*node, {0x105}, 1), std::vector<uint16_t>({0x100 | 'A'}));
}

}  // namespace
}  // namespace plumb::fil
