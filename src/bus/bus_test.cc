#include <fcntl.h>
#include <stdlib.h>
#include <termios.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <filesystem>
#include <thread>

#include "bus/pty_test_support.h"
#include "bus/serial_transport.h"
#include "bus/sim_bus.h"
#include "bus/sim_transport.h"
#include "bus/transport.h"

namespace plumb::bus {
namespace {

using namespace std::chrono_literals;

// ---- ParmrkDecoder: byte-literal cases ----

std::vector<Word> decode(std::vector<uint8_t> bytes) {
  ParmrkDecoder d;
  std::vector<Word> out;
  d.feed(bytes, out);
  return out;
}

TEST(ParmrkDecoder, PlainBytesAreDataWords) {
  EXPECT_EQ(decode({0x00, 0x12, 0xFE}), (std::vector<Word>{0x000, 0x012, 0x0FE}));
}

TEST(ParmrkDecoder, DoubledFFIsOneDataFF) {
  EXPECT_EQ(decode({0x01, 0xFF, 0xFF, 0x02}), (std::vector<Word>{0x001, 0x0FF, 0x002}));
}

TEST(ParmrkDecoder, MarkedByteHasNinthBitSet) {
  EXPECT_EQ(decode({0xFF, 0x00, 0x05, 0x10}), (std::vector<Word>{0x105, 0x010}));
  EXPECT_EQ(decode({0xFF, 0x00, 0xFF}), (std::vector<Word>{0x1FF}));
  EXPECT_EQ(decode({0xFF, 0x00, 0x00}), (std::vector<Word>{0x100}));
}

TEST(ParmrkDecoder, EscapeSplitAcrossReads) {
  ParmrkDecoder d;
  std::vector<Word> out;
  std::vector<uint8_t> a{0x07, 0xFF}, b{0x00}, c{0x09, 0xFF}, e{0xFF};
  d.feed(a, out);
  EXPECT_TRUE(d.pending());
  d.feed(b, out);
  d.feed(c, out);
  d.feed(e, out);
  EXPECT_FALSE(d.pending());
  EXPECT_EQ(out, (std::vector<Word>{0x007, 0x109, 0x0FF}));
}

TEST(ParmrkDecoder, UnknownEscapeKeepsBothBytes) {
  EXPECT_EQ(decode({0xFF, 0x41}), (std::vector<Word>{0x0FF, 0x041}));
}

// ---- SerialTransport on a pseudo-terminal (framing only: ptys carry no parity) ----

using testing::Pty;

TEST(SerialTransport, RejectsNonStandardBaud) {
  auto t = SerialTransport::open("/dev/null", {.baud = 12345, .rs485 = false});
  ASSERT_FALSE(t.ok());
  EXPECT_EQ(t.status().code(), StatusCode::kInvalidInput);
  EXPECT_NE(t.status().message().find("12345"), std::string::npos);
}

TEST(SerialTransport, MissingDeviceNamesIt) {
  auto t = SerialTransport::open("/dev/plumb-no-such-tty", {});
  ASSERT_FALSE(t.ok());
  EXPECT_EQ(t.status().code(), StatusCode::kUnavailable);
  EXPECT_NE(t.status().message().find("/dev/plumb-no-such-tty"), std::string::npos);
}

TEST(SerialTransport, NotATtyIsRefused) {
  auto t = SerialTransport::open("/dev/null", {});
  ASSERT_FALSE(t.ok());
  EXPECT_NE(t.status().message().find("not a serial port"), std::string::npos);
}

TEST(SerialTransport, PtyCarriesBytesInOrderBothWays) {
  Pty pty;
  ASSERT_FALSE(pty.slave.empty());
  auto t = SerialTransport::open(pty.slave, {.baud = 115200, .rs485 = true});
  ASSERT_TRUE(t.ok()) << t.status().message();
  // A pty has no RS485 mode: the transport must say so rather than fail.
  EXPECT_FALSE(t.value()->rs485_enabled());
  EXPECT_NE(t.value()->notes().find("TIOCSRS485"), std::string::npos);

  std::vector<Word> request{address_word(7), 0x01, 0xFF, 0x00, 0x42};
  ASSERT_TRUE(t.value()->send(request).ok());
  EXPECT_EQ(pty.read_master(5), (std::vector<uint8_t>{0x07, 0x01, 0xFF, 0x00, 0x42}));

  // A pty drops PARENB: the transport must report that the 9th bit is not carried.
  EXPECT_NE(t.value()->notes().find("9th bit is not carried"), std::string::npos);
  // After a send the port is back in space parity (the reply's parity), input marked.
  termios tio{};
  ASSERT_EQ(tcgetattr(t.value()->fd(), &tio), 0);
  EXPECT_TRUE(tio.c_cflag & CMSPAR);
  EXPECT_FALSE(tio.c_cflag & PARODD);
  EXPECT_TRUE(tio.c_iflag & PARMRK);
  EXPECT_TRUE(tio.c_iflag & INPCK);

  // Reply bytes, with a genuine FF, arrive as data words (the line discipline doubles FF
  // under PARMRK and the decoder undoes it).
  uint8_t reply[] = {0x10, 0xFF, 0x20, 0x00};
  ASSERT_EQ(write(pty.master, reply, sizeof reply), 4);
  std::vector<Word> got;
  auto deadline = Clock::now() + 1s;
  while (got.size() < 4 && Clock::now() < deadline) {
    ASSERT_TRUE(t.value()->receive(got, deadline).ok());
  }
  EXPECT_EQ(got, (std::vector<Word>{0x10, 0xFF, 0x20, 0x00}));
}

// Receives until `count` words arrived or 1 s passed; the first error is returned.
Result<std::vector<Word>> receive_words(Transport& t, size_t count) {
  std::vector<Word> got;
  auto deadline = Clock::now() + 1s;
  while (got.size() < count && Clock::now() < deadline) {
    Result<size_t> n = t.receive(got, deadline);
    if (!n.ok()) return n.status();
  }
  return got;
}

// An adapter that hears itself: the pty's far end plays it, writing back what was sent (in two
// pieces, the second with the reply) and once a corrupted echo.
TEST(SerialTransport, EchoIsCheckedAndDropped) {
  Pty pty;
  auto t = SerialTransport::open(pty.slave, {.baud = 115200, .rs485 = false, .echo = true});
  ASSERT_TRUE(t.ok()) << t.status().message();
  EXPECT_NE(t.value()->describe().find(":echo"), std::string::npos);
  std::vector<Word> request{address_word(7), 0x01, 0xFF, 0x00, 0x42};
  ASSERT_TRUE(t.value()->send(request).ok());
  std::vector<uint8_t> sent = pty.read_master(5);
  ASSERT_EQ(sent.size(), 5u);
  ASSERT_EQ(write(pty.master, sent.data(), 2), 2);
  uint8_t rest[] = {0xFF, 0x00, 0x42, 0x10, 0xFF, 0x20};  // echo bytes 2..4, then the reply
  ASSERT_EQ(write(pty.master, rest, sizeof rest), 6);
  auto got = receive_words(*t.value(), 3);
  ASSERT_TRUE(got.ok()) << got.status().message();
  EXPECT_EQ(got.value(), (std::vector<Word>{0x10, 0xFF, 0x20}));

  // A collision: the third byte of the echo comes back different.
  ASSERT_TRUE(t.value()->send(request).ok());
  ASSERT_EQ(pty.read_master(5).size(), 5u);
  uint8_t bad[] = {0x07, 0x01, 0xFE, 0x00, 0x42, 0x10};
  ASSERT_EQ(write(pty.master, bad, sizeof bad), 6);
  got = receive_words(*t.value(), 1);
  ASSERT_FALSE(got.ok());
  EXPECT_NE(got.status().message().find("echo byte 2 of the request differs (sent 0xFF, heard "
                                        "0xFE)"),
            std::string::npos)
      << got.status().message();

  // After discard_input the next transaction starts clean.
  t.value()->discard_input();
  ASSERT_TRUE(t.value()->send(request).ok());
  ASSERT_EQ(pty.read_master(5).size(), 5u);
  uint8_t good[] = {0x07, 0x01, 0xFF, 0x00, 0x42, 0x33};
  ASSERT_EQ(write(pty.master, good, sizeof good), 6);
  got = receive_words(*t.value(), 1);
  ASSERT_TRUE(got.ok()) << got.status().message();
  EXPECT_EQ(got.value(), (std::vector<Word>{0x33}));
}

TEST(SerialTransport, ReceiveReturnsZeroAtDeadline) {
  Pty pty;
  auto t = SerialTransport::open(pty.slave, {});
  ASSERT_TRUE(t.ok()) << t.status().message();
  std::vector<Word> got;
  auto start = Clock::now();
  auto n = t.value()->receive(got, start + 20ms);
  ASSERT_TRUE(n.ok());
  EXPECT_EQ(n.value(), 0u);
  EXPECT_GE(Clock::now() - start, 19ms);
  EXPECT_LT(Clock::now() - start, 500ms);
}

TEST(OpenTransport, EchoSuffixIsAnOptionNotABaudRate) {
  auto t = open_transport("serial:/dev/plumb-no-such-tty:115200:echo");
  ASSERT_FALSE(t.ok());
  EXPECT_NE(t.status().message().find("/dev/plumb-no-such-tty"), std::string::npos)
      << t.status().message();
  EXPECT_EQ(t.status().message().find("baud"), std::string::npos) << t.status().message();
}

TEST(OpenTransport, SpecErrorsShowTheAcceptedForms) {
  for (const char* spec : {"tcp:1.2.3.4", "serial:", "serial:/dev/x:fast", "sim:"}) {
    auto t = open_transport(spec);
    ASSERT_FALSE(t.ok()) << spec;
    EXPECT_EQ(t.status().code(), StatusCode::kInvalidInput) << spec;
    EXPECT_NE(t.status().message().find("serial:DEVICE[:BAUD]"), std::string::npos) << spec;
  }
}

TEST(OpenTransport, SimWithoutSimulatorSaysSo) {
  auto t = open_transport("sim:/tmp/plumb-no-such-sim.sock");
  ASSERT_FALSE(t.ok());
  EXPECT_NE(t.status().message().find("is `plumb sim` running?"), std::string::npos);
}

TEST(SimHello, RoundTripAndRejects) {
  auto h = parse_sim_hello(format_sim_hello({115200, 2.5}));
  ASSERT_TRUE(h.ok());
  EXPECT_EQ(h->baud, 115200);
  EXPECT_DOUBLE_EQ(h->speed, 2.5);
  EXPECT_FALSE(parse_sim_hello("SSH-2.0-OpenSSH").ok());
  EXPECT_FALSE(parse_sim_hello("plumb-sim 2 baud=9600 speed=1").ok());
  EXPECT_FALSE(parse_sim_hello("plumb-sim 1 baud=0 speed=1").ok());
}

// ---- SimBus ----

// Answers "addr, n, b1..bn" addressed to it with bn..b1 (reversed), starting `turnaround_s`
// after the last request word, one character per word at `baud`.
class ReverseNode : public SimNode {
 public:
  ReverseNode(uint8_t address, int baud, double turnaround_s)
      : address_(address), word_s_(word_time_s(baud)), turnaround_s_(turnaround_s) {}
  uint8_t address() const override { return address_; }
  void advance_to(double t_s) override { t_ = t_s; }
  void on_word(Word w, double end_s) override {
    if (is_address(w)) {
      selected_ = word_byte(w) == address_;
      want_ = -1;
      got_.clear();
      return;
    }
    if (!selected_) return;
    if (want_ < 0) {
      want_ = word_byte(w);
      return;
    }
    got_.push_back(word_byte(w));
    if (static_cast<int>(got_.size()) == want_) {
      double end = end_s + turnaround_s_;
      for (auto it = got_.rbegin(); it != got_.rend(); ++it) {
        end += word_s_;
        tx_.push_back({end, *it});
      }
      selected_ = false;
    }
  }
  std::vector<TimedWord> take_output() override {
    std::vector<TimedWord> out;
    while (!tx_.empty() && tx_.front().end_s <= t_) {
      out.push_back(tx_.front());
      tx_.erase(tx_.begin());
    }
    return out;
  }

 private:
  uint8_t address_;
  double word_s_;
  double turnaround_s_;
  double t_ = 0;
  bool selected_ = false;
  int want_ = -1;
  std::vector<uint8_t> got_;
  std::vector<TimedWord> tx_;
};

SimBusConfig bus_config(int baud, double speed) {
  SimBusConfig c;
  c.baud = baud;
  c.speed = speed;
  return c;
}

std::string temp_socket(const char* tag) {
  return (std::filesystem::temp_directory_path() /
          ("plumb-bus-test-" + std::string(tag) + "-" + std::to_string(getpid()) + ".sock"))
      .string();
}

struct RunningBus {
  SimBus bus;
  std::string path;
  std::thread thread;
  RunningBus(SimBusConfig config, std::vector<uint8_t> addresses, const char* tag,
             double turnaround_s = 50e-6)
      : bus(config, make_nodes(addresses, config.baud, turnaround_s)), path(temp_socket(tag)) {
    // A stale socket file (an earlier run whose pid this one reuses) would pass the wait below
    // before the bus has bound its own.
    std::filesystem::remove(path);
    thread = std::thread([this] { EXPECT_TRUE(bus.serve(path).ok()); });
    for (int i = 0; i < 200 && !std::filesystem::exists(path); ++i)
      std::this_thread::sleep_for(1ms);
  }
  ~RunningBus() {
    bus.stop();
    thread.join();
  }
  static std::vector<std::unique_ptr<SimNode>> make_nodes(const std::vector<uint8_t>& addrs,
                                                          int baud, double turnaround_s) {
    std::vector<std::unique_ptr<SimNode>> nodes;
    for (uint8_t a : addrs) nodes.push_back(std::make_unique<ReverseNode>(a, baud, turnaround_s));
    return nodes;
  }
};

// Sends "addr, n, bytes" and collects up to `expect` reply words or until the timeout.
std::vector<Word> transact(Transport& t, uint8_t node, std::vector<uint8_t> bytes, size_t expect,
                           std::chrono::milliseconds timeout) {
  std::vector<Word> req{address_word(node), static_cast<Word>(bytes.size())};
  for (uint8_t b : bytes) req.push_back(b);
  EXPECT_TRUE(t.send(req).ok());
  std::vector<Word> got;
  auto deadline = Clock::now() + timeout;
  while (got.size() < expect && Clock::now() < deadline) {
    auto n = t.receive(got, deadline);
    EXPECT_TRUE(n.ok());
  }
  return got;
}

TEST(SimBus, AddressedNodeAnswersOthersStayQuiet) {
  RunningBus rb(bus_config(115200, 1.0), {1, 2, 3}, "answer");
  auto t = SimTransport::connect(rb.path);
  ASSERT_TRUE(t.ok()) << t.status().message();
  EXPECT_EQ(t.value()->baud(), 115200);
  auto got = transact(*t.value(), 2, {0x11, 0x22, 0x33}, 3, 200ms);
  EXPECT_EQ(got, (std::vector<Word>{0x33, 0x22, 0x11}));
  // Node 9 does not exist: silence until the timeout.
  got = transact(*t.value(), 9, {0x01}, 1, 30ms);
  EXPECT_TRUE(got.empty());
}

TEST(SimBus, ReplyTakesWireTimeAtTheBaudRate) {
  // 9600 baud: 11 bits/word = 1.146 ms per word. Request 1+1+8 words, reply 8 words:
  // 18 words = 20.6 ms on the wire, plus the turnaround.
  RunningBus rb(bus_config(9600, 1.0), {5}, "timing", 1e-3);
  auto t = SimTransport::connect(rb.path);
  ASSERT_TRUE(t.ok()) << t.status().message();
  auto start = Clock::now();
  auto got = transact(*t.value(), 5, {1, 2, 3, 4, 5, 6, 7, 8}, 8, 500ms);
  double elapsed_ms = std::chrono::duration<double, std::milli>(Clock::now() - start).count();
  ASSERT_EQ(got.size(), 8u);
  double wire_ms = 18 * 11.0 / 9600 * 1e3 + 1.0;
  EXPECT_GE(elapsed_ms, wire_ms * 0.98);
  EXPECT_LT(elapsed_ms, wire_ms + 50.0);  // generous: the test machine may be loaded
}

TEST(SimBus, SpeedFactorRunsFasterThanRealTime) {
  // 40 bytes each way at 9600 baud: 82 words = 94 ms of wire time; at speed 20, 4.7 ms.
  RunningBus rb(bus_config(9600, 20.0), {5}, "speed", 1e-3);
  auto t = SimTransport::connect(rb.path);
  ASSERT_TRUE(t.ok());
  EXPECT_DOUBLE_EQ(t.value()->speed(), 20.0);
  std::vector<uint8_t> payload(40);
  for (size_t i = 0; i < payload.size(); ++i) payload[i] = static_cast<uint8_t>(i);
  auto start = Clock::now();
  auto got = transact(*t.value(), 5, payload, 40, 500ms);
  double elapsed_ms = std::chrono::duration<double, std::milli>(Clock::now() - start).count();
  ASSERT_EQ(got.size(), 40u);
  double real_time_ms = (82 * 11.0 / 9600 * 1e3 + 1.0);
  EXPECT_GE(elapsed_ms, real_time_ms / 20.0 * 0.98);
  EXPECT_LT(elapsed_ms, real_time_ms / 2);
}

TEST(SimBus, OneMasterAtATime) {
  RunningBus rb({}, {1}, "busy");
  auto first = SimTransport::connect(rb.path);
  ASSERT_TRUE(first.ok());
  auto second = SimTransport::connect(rb.path);
  ASSERT_FALSE(second.ok());
  EXPECT_NE(second.status().message().find("already has a bus master"), std::string::npos);
}

TEST(SimBus, CorruptsWordsAtTheConfiguredRate) {
  SimBusConfig config = bus_config(1000000, 50.0);
  config.faults.corrupt_word_rate = 0.05;
  config.faults.seed = 7;
  RunningBus rb(config, {1}, "corrupt");
  auto t = SimTransport::connect(rb.path);
  ASSERT_TRUE(t.ok());
  int bad_replies = 0, replies = 0;
  for (int i = 0; i < 200; ++i) {
    auto got = transact(*t.value(), 1, {1, 2, 3, 4}, 4, 20ms);
    if (got.size() == 4) {
      ++replies;
      if (got != std::vector<Word>{4, 3, 2, 1}) ++bad_replies;
    }
    t.value()->discard_input();
  }
  SimBusCounters c = rb.bus.counters();
  double words = static_cast<double>(c.words_from_master + c.words_to_master);
  double rate = static_cast<double>(c.corrupted_words) / words;
  EXPECT_GT(rate, 0.03);
  EXPECT_LT(rate, 0.07);
  // A corrupted request (address or count) loses the reply; a corrupted reply byte shows.
  EXPECT_GT(bad_replies, 0);
  EXPECT_LT(replies, 200);
}

TEST(SimBus, DropsWholeReplies) {
  SimBusConfig config = bus_config(1000000, 50.0);
  config.faults.drop_reply_rate = 0.3;
  RunningBus rb(config, {1}, "drop");
  auto t = SimTransport::connect(rb.path);
  ASSERT_TRUE(t.ok());
  int answered = 0;
  for (int i = 0; i < 100; ++i) {
    auto got = transact(*t.value(), 1, {9, 8}, 2, 10ms);
    if (!got.empty()) {
      EXPECT_EQ(got, (std::vector<Word>{8, 9}));
      ++answered;
    }
  }
  EXPECT_EQ(rb.bus.counters().dropped_replies, static_cast<uint64_t>(100 - answered));
  EXPECT_GT(answered, 55);
  EXPECT_LT(answered, 85);
}

TEST(SimBus, VanishedNodeComesBack) {
  SimBusConfig config = bus_config(115200, 10.0);
  config.faults.vanish.push_back({.address = 2, .start_s = 0.0, .duration_s = 2.0});
  RunningBus rb(config, {1, 2}, "vanish");
  auto t = SimTransport::connect(rb.path);
  ASSERT_TRUE(t.ok());
  EXPECT_EQ(transact(*t.value(), 2, {1}, 1, 20ms).size(), 0u);
  EXPECT_EQ(transact(*t.value(), 1, {1}, 1, 20ms).size(), 1u);
  while (rb.bus.now_s() < 2.05) std::this_thread::sleep_for(5ms);
  EXPECT_EQ(transact(*t.value(), 2, {1}, 1, 20ms).size(), 1u);
  EXPECT_GT(rb.bus.counters().words_missed_while_vanished, 0u);
}

// Master-paced time: while the master is silent, simulated time runs pace_lead_s past its last
// word and then stands still; the next word sets it going again. The same run in real time
// runs on: 300 ms of silence at speed 10 are 3 simulated seconds.
TEST(SimBus, MasterPacedTimeStandsStillWhileTheMasterIsSilent) {
  for (const double lead_s : {0.2, 0.0}) {
    SCOPED_TRACE(lead_s > 0 ? "master-paced" : "real time");
    SimBusConfig config = bus_config(115200, 10.0);
    config.pace_lead_s = lead_s;
    RunningBus rb(config, {1}, lead_s > 0 ? "paced" : "unpaced");
    auto t = SimTransport::connect(rb.path);
    ASSERT_TRUE(t.ok());
    ASSERT_EQ(transact(*t.value(), 1, {1, 2}, 2, 500ms).size(), 2u);
    const double after_reply = rb.bus.now_s();
    std::this_thread::sleep_for(300ms);
    const double later = rb.bus.now_s();
    if (lead_s > 0) {
      EXPECT_LE(later, after_reply + lead_s + 1e-6);
      EXPECT_GT(rb.bus.counters().paused_s, 0.2);
      // The master speaks: the reply comes and time moves on.
      ASSERT_EQ(transact(*t.value(), 1, {3, 4}, 2, 500ms).size(), 2u);
      std::this_thread::sleep_for(5ms);
      EXPECT_GT(rb.bus.now_s(), later);
    } else {
      EXPECT_GT(later, after_reply + 2.5);
      EXPECT_EQ(rb.bus.counters().paused_s, 0.0);
    }
  }
}

}  // namespace
}  // namespace plumb::bus
