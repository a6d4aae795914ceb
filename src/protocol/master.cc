#include "protocol/master.h"

#include <cmath>
#include <cstdio>
#include <limits>

#include "protocol/crc16.h"
#include "protocol/motor.h"
#include "protocol/reply_check.h"

namespace plumb::protocol {
namespace {

using detail::expect_reply;
using detail::make_request;
using detail::payload_size_error;
using detail::reply_problem;

}  // namespace

double reply_timeout_s(size_t reply_bytes, double baud, uint8_t cmd) {
  return max_reply_delay_us(cmd) * 1e-6 + static_cast<double>(reply_bytes) * char_time_s(baud) +
         2e-3;
}

std::vector<uint8_t> Request::bytes() const {
  PLUMB_CHECK(payload.size() <= kMaxPayload);
  std::vector<uint8_t> out(frame_size(static_cast<uint8_t>(payload.size())));
  encode_frame(address, cmd, seq, payload.data(), static_cast<uint8_t>(payload.size()), out.data());
  return out;
}

std::vector<uint16_t> Request::words() const {
  const std::vector<uint8_t> b = bytes();
  std::vector<uint16_t> w(b.begin(), b.end());
  w[0] = address_word(b[0]);
  return w;
}

Request make_identify(uint8_t address, uint8_t seq) {
  return make_request(address, kCmdIdentify, seq);
}
Request make_get_config(uint8_t address, uint8_t seq) {
  return make_request(address, kCmdGetConfig, seq);
}
Request make_configure(uint8_t address, uint8_t seq, const Config& config, bool persist) {
  std::vector<uint8_t> p(kConfigureRequestSize);
  encode_configure_request({config, static_cast<uint8_t>(persist ? kConfigurePersist : 0)},
                           p.data());
  return make_request(address, kCmdConfigure, seq, std::move(p));
}
Request make_read_latest(uint8_t address, uint8_t seq) {
  return make_request(address, kCmdReadLatest, seq);
}
Request make_queue_status(uint8_t address, uint8_t seq) {
  return make_request(address, kCmdQueueStatus, seq);
}
Request make_download(uint8_t address, uint8_t seq, uint16_t cursor, uint8_t max_bins) {
  std::vector<uint8_t> p(kDownloadRequestSize);
  encode_download_request({cursor, max_bins}, p.data());
  return make_request(address, kCmdDownload, seq, std::move(p));
}
Request make_set_address(uint8_t address, uint8_t seq, uint32_t uid, uint8_t new_address) {
  std::vector<uint8_t> p(kSetAddressRequestSize);
  encode_set_address_request({uid, new_address}, p.data());
  return make_request(address, kCmdSetAddress, seq, std::move(p));
}
Request make_sync_start(uint8_t seq) { return make_request(kAddressMulticast, kCmdSyncStart, seq); }
Request make_sync_start(uint8_t seq, const SyncStartRequest& stagger) {
  std::vector<uint8_t> p(kSyncStartRequestSize);
  encode_sync_start_request(stagger, p.data());
  return make_request(kAddressMulticast, kCmdSyncStart, seq, std::move(p));
}
Request make_get_counters(uint8_t address, uint8_t seq) {
  return make_request(address, kCmdGetCounters, seq);
}
Request make_enter_bootloader(uint8_t address, uint8_t seq) {
  std::vector<uint8_t> p(4);
  put_u32(p.data(), kBootMagic);
  return make_request(address, kCmdEnterBootloader, seq, std::move(p));
}
Request make_boot_write_page(uint8_t address, uint8_t seq, uint16_t page_address,
                             std::span<const uint8_t> page) {
  std::vector<uint8_t> p(kBootWritePageHeader + page.size());
  put_u16(p.data(), page_address);
  std::copy(page.begin(), page.end(), p.begin() + kBootWritePageHeader);
  return make_request(address, kCmdBootWritePage, seq, std::move(p));
}
Request make_boot_crc(uint8_t address, uint8_t seq, uint16_t flash_address, uint16_t length) {
  std::vector<uint8_t> p(kBootCrcRequestSize);
  put_u16(p.data(), flash_address);
  put_u16(p.data() + 2, length);
  return make_request(address, kCmdBootCrc, seq, std::move(p));
}
Request make_boot_start_app(uint8_t address, uint8_t seq, uint16_t app_length, uint16_t app_crc) {
  std::vector<uint8_t> p(kBootStartAppRequestSize);
  put_u16(p.data(), app_length);
  put_u16(p.data() + 2, app_crc);
  return make_request(address, kCmdBootStartApp, seq, std::move(p));
}

Request make_interlock_write(uint8_t address, uint8_t seq, uint8_t offset,
                             std::span<const uint8_t> bytes) {
  std::vector<uint8_t> p(kInterlockWriteHeader + bytes.size());
  p[0] = offset;
  std::copy(bytes.begin(), bytes.end(), p.begin() + kInterlockWriteHeader);
  return make_request(address, kCmdInterlockWrite, seq, std::move(p));
}
Request make_interlock_read(uint8_t address, uint8_t seq, uint8_t offset, uint8_t length) {
  std::vector<uint8_t> p(kInterlockReadRequestSize);
  encode_interlock_read_request({offset, length}, p.data());
  return make_request(address, kCmdInterlockRead, seq, std::move(p));
}
Request make_interlock_state(uint8_t address, uint8_t seq) {
  return make_request(address, kCmdInterlockState, seq);
}
Request make_interlock_verify(uint8_t address, uint8_t seq) {
  return make_request(address, kCmdInterlockVerify, seq);
}

bool ReplyAssembler::add(uint8_t byte) {
  bytes_.push_back(byte);
  return complete();
}
bool ReplyAssembler::complete() const {
  return bytes_.size() >= 2 && bytes_.size() >= frame_size(bytes_[1]);
}
bool ReplyAssembler::overlong() const {
  return bytes_.size() >= 2 && bytes_.size() > frame_size(bytes_[1]);
}

Result<ReplyFrame> parse_reply(std::span<const uint8_t> bytes) {
  auto fail = [](const std::string& what) {
    return Status(StatusCode::kInvalidInput, "reply frame: " + what);
  };
  if (bytes.size() < kFrameOverhead) {
    return fail("only " + std::to_string(bytes.size()) + " bytes, a frame has at least " +
                std::to_string(kFrameOverhead) + " (truncated)");
  }
  const size_t want = frame_size(bytes[1]);
  if (bytes.size() != want) {
    return fail("byte 1 (len) says " + std::to_string(want) + " bytes in all, got " +
                std::to_string(bytes.size()) +
                (bytes.size() < want ? " (truncated)" : " (overlong)"));
  }
  const uint16_t crc = crc16(bytes.data(), want - kCrcSize);
  const uint16_t got = get_u16(bytes.data() + want - kCrcSize);
  if (crc != got) {
    char buf[96];
    std::snprintf(buf, sizeof buf, "CRC at byte %zu is 0x%04X, computed 0x%04X (corrupted)",
                  want - kCrcSize, got, crc);
    return fail(buf);
  }
  if (!(bytes[2] & kReplyFlag)) {
    return fail("byte 2 (cmd) lacks the reply flag 0x80: this is a request, not a reply");
  }
  if (bytes[1] < 1) return fail("empty payload: a reply starts with a status byte");
  ReplyFrame f;
  f.address = bytes[0];
  f.cmd = static_cast<uint8_t>(bytes[2] & ~kReplyFlag);
  f.seq = bytes[3];
  f.status = bytes[4];
  f.payload.assign(bytes.begin() + kHeaderSize + 1, bytes.end() - kCrcSize);
  return f;
}

Status match_reply(const Request& request, const ReplyFrame& reply) {
  if (reply.address != request.address || reply.cmd != request.cmd || reply.seq != request.seq) {
    char buf[160];
    std::snprintf(buf, sizeof buf,
                  "reply from node %u to %s seq %u does not answer the request to node %u, "
                  "%s seq %u (a stale or foreign reply)",
                  reply.address, command_name(reply.cmd), reply.seq, request.address,
                  command_name(request.cmd), request.seq);
    return Status(StatusCode::kInvalidInput, buf);
  }
  return Status::Ok();
}

Status reply_status(const ReplyFrame& reply) {
  if (reply.status == kStatusOk) return Status::Ok();
  const StatusCode code =
      reply.status == kStatusNoData ? StatusCode::kUnavailable : StatusCode::kInvalidInput;
  return Status(code, detail::reply_prefix(reply) + "node answered " + status_name(reply.status));
}

const char* command_name(uint8_t cmd) {
  switch (cmd) {
    case kCmdIdentify:
      return "identify";
    case kCmdGetConfig:
      return "get-config";
    case kCmdConfigure:
      return "configure";
    case kCmdReadLatest:
      return "read-latest";
    case kCmdQueueStatus:
      return "queue-status";
    case kCmdDownload:
      return "download";
    case kCmdSetAddress:
      return "set-address";
    case kCmdSyncStart:
      return "sync-start";
    case kCmdGetCounters:
      return "get-counters";
    case kCmdEnterBootloader:
      return "enter-bootloader";
    case kCmdBootWritePage:
      return "boot-write-page";
    case kCmdBootCrc:
      return "boot-crc";
    case kCmdBootStartApp:
      return "boot-start-app";
    case kCmdInterlockWrite:
      return "interlock-write";
    case kCmdInterlockRead:
      return "interlock-read";
    case kCmdInterlockState:
      return "interlock-state";
    case kCmdInterlockVerify:
      return "interlock-verify";
    case kCmdMotorStatus:
      return "motor-status";
    case kCmdMotorMove:
      return "motor-move";
    case kCmdMotorHome:
      return "motor-home";
    case kCmdMotorConfigure:
      return "motor-configure";
    case kCmdMotorGetConfig:
      return "motor-get-config";
    case kCmdMotorStop:
      return "motor-stop";
    case kCmdSkyPosition:
      return "sky-position";
    default:
      return cmd >= kCmdMotorFirst && cmd <= kCmdMotorLast ? "motor-command" : "unknown";
  }
}

const char* status_name(uint8_t status) {
  switch (status) {
    case kStatusOk:
      return "ok";
    case kStatusUnknownCommand:
      return "unknown command";
    case kStatusBadLength:
      return "bad payload length";
    case kStatusBadValue:
      return "value out of range";
    case kStatusNoData:
      return "no data yet";
    case kStatusDeviceError:
      return "accelerometer did not answer";
    case kStatusVerifyFailed:
      return "verify failed";
    case kStatusBadAddress:
      return "flash address outside the application section";
    case kStatusEepromError:
      return "EEPROM write failed";
    case kStatusBusy:
      return "busy (EEPROM write in progress)";
    default:
      return "unknown status";
  }
}

const char* sensor_name(uint16_t capabilities) {
  switch (sensor_code(capabilities)) {
    case kSensorMma8453q:
      return "mma8453q";
    case kSensorMma8451q:
      return "mma8451q";
    case kSensorAdxl355:
      return "adxl355";
    default:
      return "unknown";
  }
}

Result<IdentifyReply> parse_identify(const ReplyFrame& reply) {
  if (Status s = expect_reply(reply, kCmdIdentify); !s.ok()) return s;
  IdentifyReply v;
  if (!decode_identify(reply.payload.data(), reply.payload.size(), &v)) {
    return payload_size_error(reply, kIdentifySize);
  }
  return v;
}

Result<Config> parse_config(const ReplyFrame& reply) {
  if (reply.cmd != kCmdGetConfig && reply.cmd != kCmdConfigure) {
    return reply_problem(reply, "expected a reply to get-config or configure");
  }
  if (Status s = reply_status(reply); !s.ok()) return s;
  Config v;
  if (reply.payload.size() != kConfigSize) return payload_size_error(reply, kConfigSize);
  if (!decode_config(reply.payload.data(), reply.payload.size(), &v)) {
    return reply_problem(reply, "configuration out of range");
  }
  return v;
}

Result<Bin> parse_read_latest(const ReplyFrame& reply) {
  if (Status s = expect_reply(reply, kCmdReadLatest); !s.ok()) return s;
  Bin v;
  if (reply.payload.size() != kBinSize) return payload_size_error(reply, kBinSize);
  if (!decode_bin(reply.payload.data(), reply.payload.size(), &v)) {
    return reply_problem(reply, "bin sample count n is 0 or above 16383");
  }
  return v;
}

Result<QueueStatus> parse_queue_status(const ReplyFrame& reply) {
  if (Status s = expect_reply(reply, kCmdQueueStatus); !s.ok()) return s;
  QueueStatus v;
  if (!decode_queue_status(reply.payload.data(), reply.payload.size(), &v)) {
    return payload_size_error(reply, kQueueStatusSize);
  }
  return v;
}

Result<std::vector<Bin>> parse_download(const ReplyFrame& reply) {
  if (Status s = expect_reply(reply, kCmdDownload); !s.ok()) return s;
  if (reply.payload.empty()) return payload_size_error(reply, 1);
  const uint8_t count = reply.payload[0];
  const size_t want = 1 + size_t{count} * kBinSize;
  if (reply.payload.size() != want) return payload_size_error(reply, want);
  std::vector<Bin> bins(count);
  for (uint8_t i = 0; i < count; ++i) {
    if (!decode_bin(reply.payload.data() + 1 + i * kBinSize, kBinSize, &bins[i])) {
      return reply_problem(reply,
                           "bin " + std::to_string(i) + ": sample count n is 0 or above 16383");
    }
  }
  return bins;
}

Result<Counters> parse_counters(const ReplyFrame& reply) {
  if (Status s = expect_reply(reply, kCmdGetCounters); !s.ok()) return s;
  Counters v;
  if (!decode_counters(reply.payload.data(), reply.payload.size(), &v)) {
    return payload_size_error(reply, kCountersSize);
  }
  return v;
}

Result<uint16_t> parse_boot_crc(const ReplyFrame& reply) {
  if (Status s = expect_reply(reply, kCmdBootCrc); !s.ok()) return s;
  if (reply.payload.size() != 2) return payload_size_error(reply, 2);
  return get_u16(reply.payload.data());
}

namespace {
// The interlock commands' own reading of a non-OK status: an old node (or the ATmega8535
// image, which has no room for the interlock) does not know them.
Status interlock_reply(const ReplyFrame& reply, uint8_t cmd) {
  if (reply.cmd == cmd && reply.status == kStatusUnknownCommand) {
    return Status(StatusCode::kUnavailable,
                  "node " + std::to_string(reply.address) +
                      " firmware has no interlock (it answered " + command_name(cmd) +
                      " with \"unknown command\"); flash the ATmega328P image "
                      "(build/firmware/node-atmega328p.hex, docs/firmware.md) into that node, "
                      "or, on an ATmega8535 board, put in an ATmega16A and flash "
                      "build/firmware/node-atmega16.hex");
  }
  if (reply.cmd == cmd && reply.status == kStatusBusy) {
    return Status(StatusCode::kUnavailable, detail::reply_prefix(reply) +
                                                "node answered busy: an EEPROM write is still "
                                                "in progress; ask again in 0.1 s");
  }
  return expect_reply(reply, cmd);
}
}  // namespace

Status parse_interlock_write(const ReplyFrame& reply) {
  if (Status s = interlock_reply(reply, kCmdInterlockWrite); !s.ok()) return s;
  if (!reply.payload.empty()) return payload_size_error(reply, 0);
  return Status::Ok();
}

Result<std::vector<uint8_t>> parse_interlock_read(const ReplyFrame& reply) {
  if (Status s = interlock_reply(reply, kCmdInterlockRead); !s.ok()) return s;
  if (reply.payload.empty() || reply.payload.size() > kInterlockChunkMax) {
    return reply_problem(reply, std::to_string(reply.payload.size()) +
                                    " record bytes after the status, expected 1.." +
                                    std::to_string(kInterlockChunkMax));
  }
  return reply.payload;
}

Result<InterlockStatus> parse_interlock_status(const ReplyFrame& reply) {
  const uint8_t cmd = reply.cmd == kCmdInterlockVerify ? kCmdInterlockVerify : kCmdInterlockState;
  if (Status s = interlock_reply(reply, cmd); !s.ok()) return s;
  if (reply.payload.size() != kInterlockStatusSize) {
    return payload_size_error(reply, kInterlockStatusSize);
  }
  InterlockStatus v;
  if (!decode_interlock_status(reply.payload.data(), reply.payload.size(), &v)) {
    return reply_problem(
        reply, "go above 1 or an unknown reason code " + std::to_string(reply.payload[1]));
  }
  return v;
}

const char* interlock_reason_name(uint8_t reason) {
  switch (reason) {
    case kIlReasonPowerUp:
      return "power-up";
    case kIlReasonNoConfig:
      return "no valid record";
    case kIlReasonSensorFault:
      return "sensor fault";
    case kIlReasonNoTemp:
      return "no temperature";
    case kIlReasonBadNorm:
      return "|a| outside the window (moving or broken)";
    case kIlReasonBelow:
      return "below the limit";
    case kIlReasonAbove:
      return "above the limit";
    default:
      return "unknown reason";
  }
}

BinStats bin_stats(const Bin& bin) {
  BinStats s;
  const int64_t n = bin.n;
  const double cpg = counts_per_g(static_cast<uint8_t>(bin_status_range(bin.status)));
  for (int a = 0; a < 3; ++a) {
    s.mean_counts[a] = static_cast<double>(bin.sum[a]) / static_cast<double>(n);
    if (n > 1) {
      // n*sumsq < 2^14 * 2^32 and sum^2 < 2^46: exact in int64.
      const int64_t num =
          n * static_cast<int64_t>(bin.sumsq[a]) - static_cast<int64_t>(bin.sum[a]) * bin.sum[a];
      s.stddev_counts[a] = std::sqrt(static_cast<double>(num) / static_cast<double>(n * (n - 1)));
    }
    s.mean_g[a] = cpg > 0 ? s.mean_counts[a] / cpg : std::numeric_limits<double>::quiet_NaN();
    s.stddev_g[a] = cpg > 0 ? s.stddev_counts[a] / cpg : std::numeric_limits<double>::quiet_NaN();
  }
  const double nan = std::numeric_limits<double>::quiet_NaN();
  s.temp_lo_c = bin.temp_lo == kTempInvalid ? nan : bin.temp_lo / 128.0;
  s.temp_hi_c = bin.temp_hi == kTempInvalid ? nan : bin.temp_hi / 128.0;
  return s;
}

}  // namespace plumb::protocol
