// The node's horizon interlock (app/interlock.h): the record's bytes, its validation, and the
// decision with hysteresis and its fail-safe states, against expectations worked out from the
// definitions (altitudes chosen on either side of the thresholds, by hand).
#include "firmware/app/interlock.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "protocol/crc16.h"
#include "protocol/wire.h"

namespace plumb::firmware {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kQ30 = 1073741824.0;

// An ideal node on ±2 g: no offsets, M = 2^28·I (1 count = 1/256 g), optical axis along x,
// trip at 10°, clear at 12°, |a| within 0.9–1.1 g, no thermal term.
InterlockConfig ideal_config() {
  InterlockConfig c{};
  c.range_code = protocol::kRange2g;
  c.thermal = false;
  for (int e = 0; e < 9; ++e) c.matrix[e] = (e % 4 == 0) ? (1 << 28) : 0;
  c.t0 = 20 * 128;
  c.axis[0] = 1 << 30;
  c.sin_trip = static_cast<int32_t>(std::lround(std::sin(10 * kPi / 180) * kQ30));
  c.sin_clear = static_cast<int32_t>(std::lround(std::sin(12 * kPi / 180) * kQ30));
  c.norm_lo = static_cast<uint32_t>(0.81 * 268435456.0);
  c.norm_hi = static_cast<uint32_t>(1.21 * 268435456.0);
  return c;
}

// A static bin of 80 samples with the tube at altitude h (degrees), |a| = scale g: the
// specific force (sin h, 0, cos h) in counts, rounded as integer sums.
InterlockBin bin_at(double h_deg, double scale = 1.0, uint16_t flags = 0) {
  InterlockBin b{};
  b.n = 80;
  const double h = h_deg * kPi / 180;
  b.sum[0] = static_cast<int32_t>(std::lround(80 * 256 * scale * std::sin(h)));
  b.sum[1] = 0;
  b.sum[2] = static_cast<int32_t>(std::lround(80 * 256 * scale * std::cos(h)));
  b.temp_lo = b.temp_hi = 21 * 128;
  b.status = protocol::bin_status_with_config(flags, protocol::kRange2g, 3);
  return b;
}

struct Node {
  uint8_t rec[kInterlockRecordSize];
  InterlockState s;
  explicit Node(const InterlockConfig& c) {
    interlock_encode(c, rec);
    interlock_init(&s);
  }
  InterlockRecord r() const { return {rec, nullptr, 0}; }
  bool feed(const InterlockBin& b, bool fault = false) {
    return interlock_update(&s, r(), interlock_record_valid(r()), b, fault);
  }
};

TEST(Interlock, RecordTestVectorIsByteExact) {
  // docs/interlock.md, "Test vector": the ideal configuration above, bytes written out there.
  const uint8_t expected[kInterlockRecordSize] = {
      0x01, 0x00,                                                              // version, flags
      0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,  // o
      0x00, 0x00, 0x00, 0x10, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,  // M row 0
      0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x10, 0x00, 0x00, 0x00, 0x00,  // M row 1
      0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x10,  // M row 2
      0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,  // Ṁ row 0
      0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,  // Ṁ row 1
      0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,  // Ṁ row 2
      0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,  // ḋ
      0x00, 0x0A,                                                              // T0 = 2560 (20 °C)
      0x00, 0x00, 0x00, 0x40, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,  // ô = (1, 0, 0)
      0x3F, 0x0D, 0x1D, 0x0B,  // sin 10° · 2^30 = 186453311
      0xD6, 0x6C, 0x4E, 0x0D,  // sin 12° · 2^30 = 223243478
      0x8F, 0xC2, 0xF5, 0x0C,  // 0.81 · 2^28 = 217432719 (|a| ≥ 0.9 g)
      0xF5, 0x28, 0x5C, 0x13,  // 1.21 · 2^28 = 324806901 (|a| ≤ 1.1 g)
      0x15, 0x3E,              // CRC-16/CCITT-FALSE of bytes 0..127 = 0x3E15
  };
  uint8_t got[kInterlockRecordSize];
  interlock_encode(ideal_config(), got);
  for (int i = 0; i < kInterlockRecordSize; ++i) EXPECT_EQ(got[i], expected[i]) << "byte " << i;
  InterlockConfig back{};
  ASSERT_TRUE(interlock_decode(expected, &back));
  uint8_t again[kInterlockRecordSize];
  interlock_encode(back, again);
  EXPECT_EQ(0, std::memcmp(again, expected, kInterlockRecordSize));
}

TEST(Interlock, CorruptedOrForeignRecordsAreInvalid) {
  uint8_t rec[kInterlockRecordSize];
  interlock_encode(ideal_config(), rec);
  const InterlockRecord r = {rec, nullptr, 0};
  ASSERT_TRUE(interlock_record_valid(r));
  for (int i = 0; i < kInterlockRecordSize; ++i) {  // every single-bit error is caught
    rec[i] ^= 0x10;
    EXPECT_FALSE(interlock_record_valid(r)) << "byte " << i;
    rec[i] ^= 0x10;
  }
  std::memset(rec, 0xFF, sizeof rec);  // erased EEPROM
  EXPECT_FALSE(interlock_record_valid(r));
  // A wrong version or incoherent values with a correct CRC.
  auto resealed = [](InterlockConfig c, uint8_t version) {
    uint8_t b[kInterlockRecordSize];
    interlock_encode(c, b);
    b[kIlVersion] = version;
    const uint16_t crc = protocol::crc16(b, kIlCrc);
    b[kIlCrc] = static_cast<uint8_t>(crc);
    b[kIlCrc + 1] = static_cast<uint8_t>(crc >> 8);
    const InterlockRecord rr = {b, nullptr, 0};
    return interlock_record_valid(rr);
  };
  EXPECT_TRUE(resealed(ideal_config(), kInterlockVersion));
  EXPECT_FALSE(resealed(ideal_config(), kInterlockVersion + 1));
  InterlockConfig c = ideal_config();
  c.axis[0] = 1 << 29;  // |ô| = 1/2
  EXPECT_FALSE(resealed(c, kInterlockVersion));
  c = ideal_config();
  std::swap(c.sin_trip, c.sin_clear);  // clearing below tripping
  EXPECT_FALSE(resealed(c, kInterlockVersion));
  c = ideal_config();
  c.norm_hi = c.norm_lo;
  EXPECT_FALSE(resealed(c, kInterlockVersion));
  c = ideal_config();
  c.range_code = 3;
  EXPECT_FALSE(resealed(c, kInterlockVersion));
}

TEST(Interlock, HysteresisAroundTheLimit) {
  Node node(ideal_config());
  EXPECT_EQ(node.s.reason, kIlPowerUp);
  EXPECT_FALSE(node.s.go);
  // From power-up: stop until above the clearing altitude (12°), not just the limit (10°).
  const struct {
    double h_deg;
    bool go;
  } steps[] = {{5, false},   {11, false},   {11.99, false}, {12.01, true},
               {45, true},   {10.01, true}, {9.99, false},  {11.5, false},
               {-30, false}, {12.5, true},  {89.9, true},   {0, false}};
  for (const auto& st : steps) {
    EXPECT_EQ(node.feed(bin_at(st.h_deg)), st.go) << st.h_deg << "°";
    EXPECT_EQ(node.s.reason, st.go ? kIlAbove : kIlBelow) << st.h_deg << "°";
  }
}

TEST(Interlock, FailSafeStates) {
  Node node(ideal_config());
  ASSERT_TRUE(node.feed(bin_at(30)));
  // Each fault stops, and the next valid reading above the clearing altitude goes again.
  const struct {
    InterlockBin bin;
    bool fault;
    uint8_t reason;
  } faults[] = {
      {bin_at(30, 1.0, protocol::kBinI2cError), false, kIlSensorFault},
      {bin_at(30, 1.0, protocol::kBinSaturated), false, kIlSensorFault},
      {bin_at(30, 1.0, protocol::kBinSampleOverrun), false, kIlSensorFault},
      {bin_at(30), true, kIlSensorFault},     // the caller's fault: WHO_AM_I, data stuck
      {bin_at(30, 1.15), false, kIlBadNorm},  // |a| = 1.15 g: moving or broken
      {bin_at(30, 0.85), false, kIlBadNorm},
      {bin_at(30, 3.0), false, kIlBadNorm},  // beyond 2 g per axis
  };
  for (const auto& f : faults) {
    EXPECT_FALSE(node.feed(f.bin, f.fault));
    EXPECT_EQ(node.s.reason, f.reason);
    EXPECT_TRUE(node.feed(bin_at(30)));
  }
  // |a| just inside the window still decides.
  EXPECT_TRUE(node.feed(bin_at(30, 1.09)));
  EXPECT_TRUE(node.feed(bin_at(30, 0.91)));
  // A bin with no samples.
  InterlockBin empty = bin_at(30);
  empty.n = 0;
  EXPECT_FALSE(node.feed(empty));
  EXPECT_EQ(node.s.reason, kIlSensorFault);
  // A bin on another range than the record's.
  ASSERT_TRUE(node.feed(bin_at(30)));
  InterlockBin other = bin_at(30);
  other.status = protocol::bin_status_with_config(0, protocol::kRange4g, 3);
  EXPECT_FALSE(node.feed(other));
  EXPECT_EQ(node.s.reason, kIlNoConfig);
  // A corrupted record: stop, whatever the reading.
  ASSERT_TRUE(node.feed(bin_at(30)));
  node.rec[20] ^= 1;
  EXPECT_FALSE(node.feed(bin_at(30)));
  EXPECT_EQ(node.s.reason, kIlNoConfig);
  // A reset (watchdog, power) reads stop until the next valid reading above.
  node.rec[20] ^= 1;
  interlock_init(&node.s);
  EXPECT_FALSE(node.s.go);
  EXPECT_TRUE(node.feed(bin_at(30)));
}

TEST(Interlock, ThermalTermNeedsAThermometer) {
  InterlockConfig c = ideal_config();
  c.thermal = true;
  // A thermal offset of a_x of +1/256 g per K (ḋ in 2^-22 g per 2^-16 · 1/256 K: 2^30 per g/K).
  c.offset_dot[0] = 1 << 22;
  Node node(c);
  InterlockBin b = bin_at(12.5);
  b.temp_lo = b.temp_hi = 20 * 128;  // at T0 the thermal term is zero
  EXPECT_TRUE(node.feed(b));
  b.temp_lo = b.temp_hi = protocol::kTempInvalid;
  EXPECT_FALSE(node.feed(b));
  EXPECT_EQ(node.s.reason, kIlNoTemp);
  b.temp_lo = 20 * 128;  // one thermometer is enough
  EXPECT_TRUE(node.feed(b));
  // At T0 + 2 K the offset is 2/256 g: a_x = (256·sin 12.5° + 2) / 256 g.
  b.temp_lo = b.temp_hi = 22 * 128;
  InterlockReading m;
  interlock_measure(node.r(), b, false, &m);
  EXPECT_EQ(m.reason, kIlBelow);
  EXPECT_NEAR(m.a[0] / 4194304.0 * 256, 256 * std::sin(12.5 * kPi / 180) + 2, 0.01);
}

TEST(Interlock, ArithmeticMatchesDoublePrecision) {
  // A general record (offsets, a full matrix, thermal slopes, a tilted axis) against the same
  // formula in double precision: a and p carry 2^-22 g (0.05″), each rounded three times, so the
  // altitude is within 0.2″ (in altitudes within ±60°).
  InterlockConfig c{};
  c.range_code = protocol::kRange2g;
  c.thermal = true;
  const double o[3] = {3.3, -7.25, 12.5};  // counts
  const double M[9] = {1.02, 0.01, -0.004, 0.01, 0.985, 0.003, -0.004, 0.003, 1.011};
  const double Md[9] = {2e-4, 1e-5, 0, 1e-5, -1e-4, 3e-5, 0, 3e-5, 5e-5};  // per K
  const double dd[3] = {8e-5, -4e-5, 1.2e-4};                              // g per K
  for (int k = 0; k < 3; ++k) {
    c.offset[k] = static_cast<int32_t>(std::lround(o[k] * 65536));
    c.offset_dot[k] = static_cast<int32_t>(std::lround(dd[k] * 1073741824.0));
  }
  for (int e = 0; e < 9; ++e) {
    c.matrix[e] = static_cast<int32_t>(std::lround(M[e] * 268435456.0));
    c.matrix_dot[e] = static_cast<int32_t>(std::lround(Md[e] / 256 * 268435456.0 * 65536));
  }
  c.t0 = 20 * 128;
  const double ax[3] = {0.6, 0.48, 0.64};
  for (int k = 0; k < 3; ++k) c.axis[k] = static_cast<int32_t>(std::lround(ax[k] * kQ30));
  c.sin_trip = 0;
  c.sin_clear = 1 << 20;
  c.norm_lo = 1 << 26;
  c.norm_hi = 1 << 29;
  uint8_t rec[kInterlockRecordSize];
  interlock_encode(c, rec);
  const InterlockRecord r = {rec, nullptr, 0};
  ASSERT_TRUE(interlock_record_valid(r));
  double worst = 0;
  for (int i = 0; i < 200; ++i) {
    const double th = 0.7 * i, ph = 0.37 * i;
    const double f[3] = {250 * std::cos(th) * std::cos(ph), 250 * std::sin(th) * std::cos(ph),
                         250 * std::sin(ph)};
    const double temp = -5 + 0.2 * i;  // °C
    InterlockBin b{};
    b.n = 400;
    for (int k = 0; k < 3; ++k) b.sum[k] = static_cast<int32_t>(std::lround(f[k] * 400));
    b.temp_lo = b.temp_hi = static_cast<int16_t>(std::lround(temp * 128));
    b.status = protocol::bin_status_with_config(0, protocol::kRange2g, 0);
    InterlockReading m;
    interlock_measure(r, b, false, &m);
    ASSERT_EQ(m.reason, kIlBelow);
    const double tau = b.temp_lo / 128.0 - 20;
    double x[3], a[3], p = 0, n2 = 0;
    for (int j = 0; j < 3; ++j) x[j] = b.sum[j] / 400.0 - o[j];
    for (int k = 0; k < 3; ++k) {
      a[k] = tau * dd[k];
      for (int j = 0; j < 3; ++j) a[k] += x[j] * (M[3 * j + k] + tau * Md[3 * j + k]) / 256;
      p += a[k] * ax[k];
      n2 += a[k] * a[k];
    }
    const double h_ref = std::asin(p / std::sqrt(n2));
    const double h_node = std::asin(m.p / 4194304.0 / std::sqrt(m.norm / 268435456.0));
    // sin h carries the altitude well away from the zenith (near ±90° asin magnifies the
    // rounding of p and |a|², which no limit uses).
    if (std::fabs(h_ref) < 60 * kPi / 180) worst = std::max(worst, std::fabs(h_node - h_ref));
    EXPECT_NEAR(m.norm / 268435456.0, n2, 1e-6);
    EXPECT_EQ(m.above_trip, p > 0);
  }
  EXPECT_LT(worst * 206264.8, 0.2);
}

}  // namespace
}  // namespace plumb::firmware
