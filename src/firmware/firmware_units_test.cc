// Unit tests of the node application's parts: binning arithmetic against a double-precision
// reference (10-bit samples exactly; 14-bit samples on the wire's 10-bit scale within the
// stated rounding), the MMA8453Q and MMA8451Q output decoding, the bin queue (wrap, overflow
// accounting, cursor release), and the EEPROM records (checksum, defaults on corruption).
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "firmware/app/bin_queue.h"
#include "firmware/app/binning.h"
#include "firmware/app/eeprom_layout.h"
#include "firmware/hal/host/host_hal.h"
#include "protocol/master.h"

namespace plumb::firmware {
namespace {

using protocol::Bin;

Bin to_bin(const BinAccumulator& a, uint16_t seq) {
  Bin b{};
  b.seq = seq;
  b.n = a.n;
  for (int i = 0; i < 3; ++i) {
    b.sum[i] = a.sum[i];
    b.sumsq[i] = static_cast<uint32_t>(a.sumsq[i]);
  }
  b.status = a.flags;
  return b;
}

Bin to_bin(const WireSums& w, uint16_t n) {
  Bin b{};
  b.n = n;
  for (int i = 0; i < 3; ++i) {
    b.sum[i] = w.sum[i];
    b.sumsq[i] = w.sumsq[i];
  }
  return b;
}

TEST(Binning, ExactAgainstDoubleReference) {
  std::mt19937 rng(11);
  for (int trial = 0; trial < 50; ++trial) {
    const int n = 1 + static_cast<int>(rng() % 2000);
    const int centre = static_cast<int>(rng() % 1000) - 500;
    std::normal_distribution<double> noise(0.0, 1.0 + trial % 5);
    BinAccumulator a;
    bin_reset(&a, 0);
    std::vector<std::array<int16_t, 3>> xs;
    for (int i = 0; i < n; ++i) {
      std::array<int16_t, 3> c;
      for (int k = 0; k < 3; ++k) {
        c[k] = static_cast<int16_t>(
            std::clamp(static_cast<int>(std::lround(centre / (k + 1) + noise(rng))), -512, 511));
      }
      xs.push_back(c);
      bin_add(&a, c.data(), 10);
    }
    // Through the wire encoding and the host's statistics.
    uint8_t wire[protocol::kBinSize];
    protocol::encode_bin(to_bin(a, 0), wire);
    Bin back;
    ASSERT_TRUE(protocol::decode_bin(wire, sizeof wire, &back));
    const protocol::BinStats s = protocol::bin_stats(back);
    for (int k = 0; k < 3; ++k) {
      double mean = 0;
      for (const auto& c : xs) mean += c[k];
      mean /= n;
      double var = 0;
      for (const auto& c : xs) var += (c[k] - mean) * (c[k] - mean);
      EXPECT_NEAR(s.mean_counts[k], mean, 1e-12 * (1 + std::fabs(mean))) << trial;
      if (n > 1) {
        EXPECT_NEAR(s.stddev_counts[k], std::sqrt(var / (n - 1)), 1e-9) << trial;
      }
    }
  }
}

TEST(Binning, FullScaleAtTheLargestBinStaysExact) {
  BinAccumulator a;
  bin_reset(&a, 0);
  const int16_t lo[3] = {-512, 511, 0};
  for (int i = 0; i < protocol::kMaxBinSamples; ++i) bin_add(&a, lo, 10);
  EXPECT_EQ(a.sum[0], -512 * 16383);
  EXPECT_EQ(a.sum[1], 511 * 16383);
  EXPECT_EQ(a.sumsq[0], 512u * 512u * 16383u);
  EXPECT_TRUE(a.flags & protocol::kBinSaturated);
  uint8_t wire[protocol::kBinSize];
  protocol::encode_bin(to_bin(a, 7), wire);
  Bin back;
  ASSERT_TRUE(protocol::decode_bin(wire, sizeof wire, &back));
  EXPECT_EQ(back.sum[0], -512 * 16383);
  EXPECT_EQ(back.sumsq[0], 512u * 512u * 16383u);
  const protocol::BinStats s = protocol::bin_stats(back);
  EXPECT_DOUBLE_EQ(s.mean_counts[0], -512.0);
  EXPECT_DOUBLE_EQ(s.stddev_counts[0], 0.0);
}

TEST(Binning, NoSaturationFlagInsideTheRange) {
  BinAccumulator a;
  bin_reset(&a, 0);
  const int16_t c[3] = {-511, 510, 3};
  bin_add(&a, c, 10);
  EXPECT_FALSE(a.flags & protocol::kBinSaturated);
  const int16_t c14[3] = {-8191, 8190, 600};  // beyond 10 bits, inside 14
  bin_add(&a, c14, 14);
  EXPECT_FALSE(a.flags & protocol::kBinSaturated);
  const int16_t top14[3] = {0, 8191, 0};
  bin_add(&a, top14, 14);
  EXPECT_TRUE(a.flags & protocol::kBinSaturated);
}

// Why 14-bit samples cannot go on the wire as they are: at 1 g on the ±2 g range (4096
// counts) the sum of squares of a 400-sample calibration bin exceeds the u32 field, and at
// full scale a bin of 64 does.
TEST(Binning, FourteenBitSumsOfSquaresOverflowTheWireField) {
  EXPECT_GT(400ull * 4096 * 4096, 0xFFFFFFFFull);
  EXPECT_GT(64ull * 8192 * 8192, 0xFFFFFFFFull);
  EXPECT_LE(63ull * 8192 * 8192, 0xFFFFFFFFull);
  BinAccumulator a;
  bin_reset(&a, 0);
  const int16_t g[3] = {4096, -4096, 0};
  for (int i = 0; i < 400; ++i) bin_add(&a, g, 14);
  EXPECT_EQ(a.sumsq[0], 400ull * 4096 * 4096);  // the 64-bit accumulator holds it
}

// 14-bit bins on the wire's 10-bit scale: the host's mean and spread (protocol::bin_stats)
// equal those of the 14-bit samples / 16 within the rounding bin_wire_sums_14bit states,
// including at full scale in the largest bin.
TEST(Binning, FourteenBitBinsOnTheTenBitScaleKeepMeanAndSpread) {
  std::mt19937 rng(29);
  for (int trial = 0; trial < 60; ++trial) {
    const int n = trial == 0 ? protocol::kMaxBinSamples : 2 + static_cast<int>(rng() % 2000);
    const int centre = trial == 0 ? 8191 : static_cast<int>(rng() % 16000) - 8000;
    std::normal_distribution<double> noise(0.0, trial == 0 ? 0.0 : 1.0 + trial % 9);
    BinAccumulator a;
    bin_reset(&a, 0);
    std::vector<std::array<int16_t, 3>> xs;
    for (int i = 0; i < n; ++i) {
      std::array<int16_t, 3> c;
      for (int k = 0; k < 3; ++k) {
        const int v =
            static_cast<int>(std::lround((k == 1 ? -centre : centre / (k + 1)) + noise(rng)));
        c[k] = static_cast<int16_t>(std::clamp(v, -8192, 8191));
      }
      xs.push_back(c);
      bin_add(&a, c.data(), 14);
    }
    WireSums w;
    bin_wire_sums_14bit(a, &w);
    uint8_t wire[protocol::kBinSize];
    protocol::encode_bin(to_bin(w, static_cast<uint16_t>(n)), wire);
    Bin back;
    ASSERT_TRUE(protocol::decode_bin(wire, sizeof wire, &back));
    const protocol::BinStats s = protocol::bin_stats(back);
    for (int k = 0; k < 3; ++k) {
      long double mean = 0;
      for (const auto& c : xs) mean += c[k];
      mean /= n;
      long double ss = 0;
      for (const auto& c : xs) ss += (c[k] - mean) * (c[k] - mean);
      const double var10 = static_cast<double>(ss / (n - 1) / 256);
      EXPECT_NEAR(s.mean_counts[k], static_cast<double>(mean / 16), 0.5 / n + 1e-12) << trial;
      const double var_host = s.stddev_counts[k] * s.stddev_counts[k];
      EXPECT_NEAR(var_host, var10, 1.0 / (n - 1) + 1e-9 * (1 + var10)) << trial;
      EXPECT_GE(var_host, 0.0) << trial;
    }
  }
}

TEST(Mma845xDecode, LeftJustifiedTenBit) {
  const uint8_t raw[6] = {0x7F, 0xC0, 0x80, 0x00, 0xFF, 0xC0};
  int16_t c[3];
  mma845x_decode(raw, 10, c);
  EXPECT_EQ(c[0], 511);
  EXPECT_EQ(c[1], -512);
  EXPECT_EQ(c[2], -1);
  const uint8_t raw2[6] = {0x00, 0x40, 0x40, 0x00, 0x00, 0x00};
  mma845x_decode(raw2, 10, c);
  EXPECT_EQ(c[0], 1);
  EXPECT_EQ(c[1], 256);
  EXPECT_EQ(c[2], 0);
}

// The MMA8451Q datasheet's examples (Table 6 of Rev. 10.3: 14-bit two's complement, 0x1FFF =
// +8191, 0x2000 = -8192, left-justified in OUT_x_MSB:OUT_x_LSB).
TEST(Mma845xDecode, LeftJustifiedFourteenBit) {
  const uint8_t raw[6] = {0x7F, 0xFC, 0x80, 0x00, 0xFF, 0xFC};
  int16_t c[3];
  mma845x_decode(raw, 14, c);
  EXPECT_EQ(c[0], 8191);
  EXPECT_EQ(c[1], -8192);
  EXPECT_EQ(c[2], -1);
  const uint8_t raw2[6] = {0x00, 0x04, 0x40, 0x00, 0x00, 0x00};
  mma845x_decode(raw2, 14, c);
  EXPECT_EQ(c[0], 1);
  EXPECT_EQ(c[1], 4096);
  EXPECT_EQ(c[2], 0);
}

struct Encoded {
  uint8_t bytes[protocol::kBinSize];
};
Encoded seq_bin(uint16_t seq) {
  Bin b{};
  b.seq = seq;
  b.n = 1;
  b.sum[0] = seq;
  Encoded e;
  protocol::encode_bin(b, e.bytes);
  return e;
}

TEST(BinQueue, OverflowDropsTheNewestAndFlagsTheNextQueued) {
  BinQueue q;
  queue_reset(&q, kQueueBins);
  for (uint16_t s = 0; s < kQueueBins; ++s) {
    Encoded b = seq_bin(s);
    EXPECT_TRUE(queue_push(&q, b.bytes));
  }
  Encoded lost1 = seq_bin(kQueueBins), lost2 = seq_bin(kQueueBins + 1);
  EXPECT_FALSE(queue_push(&q, lost1.bytes));
  EXPECT_FALSE(queue_push(&q, lost2.bytes));
  EXPECT_EQ(q.overflow_count, 2);
  EXPECT_EQ(q.count, kQueueBins);
  EXPECT_EQ(queue_seq_at(&q, 0), 0);
  EXPECT_EQ(queue_seq_at(&q, kQueueBins - 1), kQueueBins - 1);
  queue_release_before(&q, 3);
  EXPECT_EQ(q.count, kQueueBins - 3);
  Encoded next = seq_bin(kQueueBins + 2);
  ASSERT_TRUE(queue_push(&q, next.bytes));
  Bin back;
  ASSERT_TRUE(protocol::decode_bin(queue_at(&q, q.count - 1), protocol::kBinSize, &back));
  EXPECT_EQ(back.seq, kQueueBins + 2);
  EXPECT_TRUE(back.status & protocol::kBinOverflow);
  Encoded after = seq_bin(kQueueBins + 3);
  ASSERT_TRUE(queue_push(&q, after.bytes));
  ASSERT_TRUE(protocol::decode_bin(queue_at(&q, q.count - 1), protocol::kBinSize, &back));
  EXPECT_FALSE(back.status & protocol::kBinOverflow);
}

TEST(BinQueue, WrapsAndReleasesAcrossTheSequenceWrap) {
  BinQueue q;
  queue_reset(&q, kQueueBins);
  uint16_t seq = 0xFFF0;
  std::vector<uint16_t> expected;
  for (int round = 0; round < 40; ++round) {
    Encoded b = seq_bin(seq);
    ASSERT_TRUE(queue_push(&q, b.bytes));
    expected.push_back(seq);
    ++seq;
    if (q.count == kQueueBins) {
      // Acknowledge all but the last two; a repeated cursor releases nothing more.
      const uint16_t cursor = expected[expected.size() - 2];
      queue_release_before(&q, cursor);
      queue_release_before(&q, cursor);
      ASSERT_EQ(q.count, 2);
      EXPECT_EQ(queue_seq_at(&q, 0), cursor);
      EXPECT_EQ(queue_seq_at(&q, 1), static_cast<uint16_t>(cursor + 1));
    }
  }
  EXPECT_EQ(q.overflow_count, 0);
  // A cursor that lies behind the queue (an old retry) releases nothing.
  const uint8_t before = q.count;
  queue_release_before(&q, static_cast<uint16_t>(queue_seq_at(&q, 0) - 5));
  EXPECT_EQ(q.count, before);
}

TEST(Eeprom, SettingsRoundTripAndSurviveOnlyWithAGoodChecksum) {
  HostHal h;
  NodeSettings s;
  EXPECT_FALSE(ee_load_settings(&h, &s));  // erased
  EXPECT_EQ(s.address, protocol::kAddressUnassigned);
  EXPECT_EQ(s.config.bin_samples, kDefaultConfig.bin_samples);
  EXPECT_EQ(ee_load_uid(&h), kUidNone);

  ASSERT_TRUE(ee_store_settings(&h, {7, {protocol::kOdr200Hz, protocol::kRange8g, 400}}));
  ASSERT_TRUE(ee_store_uid(&h, 0x12345678));
  NodeSettings back;
  ASSERT_TRUE(ee_load_settings(&h, &back));
  EXPECT_EQ(back.address, 7);
  EXPECT_EQ(back.config.odr_code, protocol::kOdr200Hz);
  EXPECT_EQ(back.config.range_code, protocol::kRange8g);
  EXPECT_EQ(back.config.bin_samples, 400);
  EXPECT_EQ(ee_load_uid(&h), 0x12345678u);

  for (int i = 0; i < kEeConfigSize + 2; ++i) {
    HostHal c = h;
    c.eeprom[kEeConfig + i] ^= 0x10;
    NodeSettings d;
    EXPECT_FALSE(ee_load_settings(&c, &d)) << "byte " << i;
    EXPECT_EQ(d.address, protocol::kAddressUnassigned);
    EXPECT_EQ(d.config.odr_code, kDefaultConfig.odr_code);
    EXPECT_EQ(d.config.bin_samples, kDefaultConfig.bin_samples);
  }
}

TEST(Eeprom, OutOfRangeValuesWithAValidChecksumGiveDefaults) {
  HostHal h;
  uint8_t rec[kEeConfigSize] = {7, 9 /* no such ODR */, 0, 80, 0};
  ASSERT_TRUE(ee_write_record(&h, kEeConfig, rec, kEeConfigSize));
  NodeSettings s;
  EXPECT_FALSE(ee_load_settings(&h, &s));
  EXPECT_EQ(s.config.odr_code, kDefaultConfig.odr_code);
}

TEST(Eeprom, ImageMatchesTheLoaders) {
  HostHal h;
  ee_make_image(0xC0FFEE01, {5, {protocol::kOdr100Hz, protocol::kRange2g, 10}}, h.eeprom.data());
  NodeSettings s;
  ASSERT_TRUE(ee_load_settings(&h, &s));
  EXPECT_EQ(s.address, 5);
  EXPECT_EQ(s.config.bin_samples, 10);
  EXPECT_EQ(ee_load_uid(&h), 0xC0FFEE01u);
}

TEST(Eeprom, WritesOnlyChangedBytes) {
  HostHal h;
  ASSERT_TRUE(ee_store_settings(&h, {7, kDefaultConfig}));
  const uint64_t writes = h.eeprom_writes;
  ASSERT_TRUE(ee_store_settings(&h, {7, kDefaultConfig}));
  EXPECT_EQ(h.eeprom_writes, writes);
}

}  // namespace
}  // namespace plumb::firmware
