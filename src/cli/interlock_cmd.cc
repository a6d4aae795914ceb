// `plumb interlock set|show|verify`: the tube node's horizon interlock (docs/interlock.md).
//   set     converts a calibration (and the optical axis, from a mount model or given) into
//           the node's 130-byte record (src/interlock), writes it over the bus in chunks and
//           verifies it (protocol/interlock_link.h);
//   show    reads the record back and prints it decoded in degrees, with the node's state and
//           the altitude its latest bin gives through the stored record;
//   verify  has the node check its stored record again (CRC, validity); with --cal and the
//           limits it also compares the stored CRC with the record those would give.
#include <cmath>
#include <cstdio>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "cli/bridge_token.h"
#include "cli/command.h"
#include "core/units.h"
#include "daq/bridge_client.h"
#include "firmware/app/interlock.h"
#include "interlock/convert.h"
#include "io/csv.h"
#include "mount/model.h"
#include "protocol/crc16.h"
#include "protocol/interlock_link.h"
#include "protocol/master.h"
#include "sensor/calibration.h"

namespace plumb::cli {
// A named namespace of its own, not an anonymous one: the command is a unity build
// (src/cli/CMakeLists.txt), in which the files' local names must not meet.
namespace interlock_cmd {

using units::kDeg;

struct Options {
  std::string connect;
  std::string token_file;
  int node = -1;
  std::string cal;
  std::string model;
  std::vector<double> axis;
  std::optional<double> limit_deg;
  double margin_deg = 0.75;
  double hysteresis_deg = 2.0;
  double norm_tolerance = 0.1;
  double counts_per_raw_unit = 0;
};

// The bus, with a retry for replies lost on the wire (every interlock command is idempotent).
struct Bus {
  std::unique_ptr<daq::BridgeClient> client;
  uint8_t node = 0;
  uint8_t seq = 0x40;

  Result<protocol::ReplyFrame> call(const protocol::Request& r) {
    Result<protocol::ReplyFrame> f = client->call(r);
    for (int retry = 0; retry < 2 && !f.ok() && f.status().code() == StatusCode::kUnavailable;
         ++retry) {
      f = client->call(r);
    }
    return f;
  }
  protocol::InterlockLink link() {
    return protocol::InterlockLink(
        node, [this](const protocol::Request& r) { return call(r); },
        [] { std::this_thread::sleep_for(std::chrono::milliseconds(10)); });
  }
};

Bus connect(const Options& o) {
  if (o.connect.empty()) throw CommandError("give --connect HOST:PORT (the bridge)");
  if (o.node < 1 || o.node > 239) throw CommandError("--node must be a node address, 1..239");
  auto client = daq::BridgeClient::connect(o.connect, read_bridge_token(o.token_file));
  if (!client.ok()) throw CommandError("--connect " + o.connect + ": " + client.status().message());
  Bus bus{std::move(client).value(), static_cast<uint8_t>(o.node)};
  auto id = bus.call(protocol::make_identify(bus.node, bus.seq++));
  if (!id.ok()) throw CommandError(id.status().message());
  auto parsed = protocol::parse_identify(id.value());
  if (!parsed.ok()) throw CommandError(parsed.status().message());
  if (!(parsed->capabilities & protocol::kCapInterlock)) {
    throw CommandError("node " + std::to_string(o.node) +
                       " firmware has no interlock (its identify reply lacks the interlock "
                       "capability); flash the ATmega328P image (build/firmware/"
                       "node-atmega328p.hex) into that node, or on an ATmega8535 board put "
                       "in an ATmega16A and flash build/firmware/node-atmega16.hex "
                       "(docs/firmware.md)");
  }
  return bus;
}

// The record that --cal, --model/--axis and the limits give, for the node's current range.
std::vector<uint8_t> build_record(const Options& o, uint8_t range_code, bool print_notes) {
  if (o.cal.empty()) throw CommandError("give --cal cal.json (the tube sensor's calibration)");
  if (!o.limit_deg) throw CommandError("give --limit-deg (the lowest allowed altitude, degrees)");
  if (o.model.empty() == o.axis.empty()) {
    throw CommandError(
        "give either --model model.json (the optical axis from its tube "
        "attitude) or --axis x,y,z (the optical axis in the sensor frame)");
  }
  auto cal = sensor::parse_calibration_json(io::read_text_file(o.cal));
  if (!cal.ok()) throw io::InputError(o.cal + ": " + cal.status().message());
  Eigen::RowVector3d axis;
  if (!o.model.empty()) {
    auto model = mount::parse_model_json(io::read_text_file(o.model));
    if (!model.ok()) throw io::InputError(o.model + ": " + model.status().message());
    axis = interlock::optical_axis_in_sensor(model.value());
  } else {
    if (o.axis.size() != 3) throw CommandError("--axis: give three numbers, x,y,z");
    axis = Eigen::RowVector3d(o.axis[0], o.axis[1], o.axis[2]);
    if (axis.norm() < 1e-6) throw CommandError("--axis: the zero vector has no direction");
    axis.normalize();
  }
  interlock::InterlockOptions opt;
  opt.limit_rad = *o.limit_deg * kDeg;
  opt.margin_rad = o.margin_deg * kDeg;
  opt.hysteresis_rad = o.hysteresis_deg * kDeg;
  opt.norm_tolerance = o.norm_tolerance;
  opt.range_code = range_code;
  opt.counts_per_raw_unit = o.counts_per_raw_unit;
  auto conv = interlock::make_interlock_config(cal.value(), axis, opt);
  if (!conv.ok()) throw CommandError(o.cal + ": " + conv.status().message());
  if (print_notes) {
    for (const std::string& n : conv->notes) std::printf("note: %s\n", n.c_str());
  }
  std::vector<uint8_t> rec(firmware::kInterlockRecordSize);
  firmware::interlock_encode(conv->config, rec.data());
  return rec;
}

uint8_t node_range(Bus& bus) {
  auto r = bus.call(protocol::make_get_config(bus.node, bus.seq++));
  if (!r.ok()) throw CommandError(r.status().message());
  auto c = protocol::parse_config(r.value());
  if (!c.ok()) throw CommandError(c.status().message());
  return c->range_code;
}

double asin_deg(int32_t q30) { return std::asin(q30 / 1073741824.0) / kDeg; }

void print_status(const protocol::InterlockStatus& st) {
  std::printf("output: %s (%s)\n", st.go ? "go" : "stop",
              protocol::interlock_reason_name(st.reason));
  std::printf("record: %s, CRC of bytes 0..127 0x%04X%s\n",
              (st.flags & protocol::kIlStatusRecordOk) ? "valid" : "NOT valid", st.crc,
              (st.flags & protocol::kIlStatusWriting) ? ", being written" : "");
}

int run_set(const Options& o) {
  Bus bus = connect(o);
  const std::vector<uint8_t> rec = build_record(o, node_range(bus), true);
  protocol::InterlockLink link = bus.link();
  if (Status s = link.load(rec); !s.ok()) throw CommandError(s.message());
  // The output stays stop from the write until the node's next bin is through the new record.
  auto st = link.state();
  for (int i = 0; i < 30 && st.ok() && st->reason == protocol::kIlReasonNoConfig &&
                  (st->flags & protocol::kIlStatusRecordOk);
       ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    st = link.state();
  }
  if (!st.ok()) throw CommandError(st.status().message());
  std::printf(
      "node %d: interlock record written and verified (CRC 0x%04X): trip below %.3f deg, "
      "go again above %.3f deg\n",
      o.node, protocol::crc16(rec.data(), firmware::kIlCrc), *o.limit_deg + o.margin_deg,
      *o.limit_deg + o.margin_deg + o.hysteresis_deg);
  print_status(st.value());
  return 0;
}

int run_show(const Options& o) {
  Bus bus = connect(o);
  protocol::InterlockLink link = bus.link();
  auto rec = link.read_record();
  if (!rec.ok()) throw CommandError(rec.status().message());
  auto st = link.state();
  if (!st.ok()) throw CommandError(st.status().message());
  std::printf("node %d interlock\n", o.node);
  print_status(st.value());
  firmware::InterlockConfig c;
  if (!firmware::interlock_decode(rec->data(), &c)) {
    std::printf(
        "stored record does not decode (erased or corrupted): the output stays stop; "
        "write one with `plumb interlock set`\n");
    return 0;
  }
  std::printf("range code: %u (+-%d g)%s\n", c.range_code, 2 << c.range_code,
              c.thermal ? ", thermal term in use" : "");
  const double q30 = 1073741824.0;
  std::printf("optical axis (sensor frame): %.6f %.6f %.6f\n", c.axis[0] / q30, c.axis[1] / q30,
              c.axis[2] / q30);
  std::printf("trip altitude: %.4f deg (limit + margin)\n", asin_deg(c.sin_trip));
  std::printf("clearing altitude: %.4f deg (trip + hysteresis)\n", asin_deg(c.sin_clear));
  std::printf("|a| window: %.4f .. %.4f g\n", std::sqrt(c.norm_lo / 268435456.0),
              std::sqrt(c.norm_hi / 268435456.0));
  std::printf("T0: %.3f degC\n", c.t0 / 128.0);
  // The node's latest bin through the stored record, with the node's own arithmetic.
  auto latest = bus.call(protocol::make_read_latest(bus.node, bus.seq++));
  if (latest.ok()) {
    auto bin = protocol::parse_read_latest(latest.value());
    if (bin.ok()) {
      firmware::InterlockBin b{
          bin->n, {bin->sum[0], bin->sum[1], bin->sum[2]}, bin->temp_lo, bin->temp_hi, bin->status};
      const firmware::InterlockRecord r{rec->data(), nullptr, 0};
      firmware::InterlockReading m;
      firmware::interlock_measure(r, b, false, &m);
      if (m.reason == firmware::kIlBelow) {
        std::printf("altitude of the latest bin (seq %u): %.4f deg\n", bin->seq,
                    interlock::reading_altitude_rad(m) / kDeg);
      } else {
        std::printf("latest bin (seq %u): no altitude (%s)\n", bin->seq,
                    protocol::interlock_reason_name(m.reason));
      }
    }
  }
  return 0;
}

int run_verify(const Options& o) {
  Bus bus = connect(o);
  auto st = bus.link().verify();
  if (!st.ok()) throw CommandError(st.status().message());
  std::printf("node %d interlock\n", o.node);
  print_status(st.value());
  if (!o.cal.empty()) {
    const std::vector<uint8_t> rec = build_record(o, node_range(bus), false);
    const uint16_t want = protocol::crc16(rec.data(), firmware::kIlCrc);
    if (want != st->crc) {
      char buf[160];
      std::snprintf(buf, sizeof buf,
                    "node %d: the stored record (CRC 0x%04X) is not the one --cal and the limits "
                    "give (CRC 0x%04X); write it with `plumb interlock set`",
                    o.node, st->crc, want);
      throw CommandError(buf);
    }
    std::printf("matches the record --cal and the limits give\n");
  }
  return (st->flags & protocol::kIlStatusRecordOk) ? 0 : 1;
}

void add_bus_options(CLI::App* app, Options* o) {
  app->add_option("--connect", o->connect, "the bridge, HOST:PORT")->required();
  app->add_option("--token-file", o->token_file, "file holding the bridge's shared token");
  app->add_option("--node", o->node, "the tube sensor node's address")->required();
}

void add_record_options(CLI::App* app, Options* o) {
  app->add_option("--cal", o->cal, "the tube sensor's calibration (plumb calibrate)");
  app->add_option("--model", o->model, "mount model: the optical axis from its tube attitude");
  app->add_option("--axis", o->axis, "or the optical axis in the sensor frame, x,y,z")
      ->delimiter(',');
  app->add_option("--limit-deg", o->limit_deg, "lowest allowed altitude of the optical axis");
  app->add_option("--margin-deg", o->margin_deg,
                  "added to the limit: covers the node's accuracy (docs/interlock.md)")
      ->capture_default_str();
  app->add_option("--hysteresis-deg", o->hysteresis_deg,
                  "after a trip, go again only this far above limit + margin")
      ->capture_default_str();
  app->add_option("--norm-tolerance", o->norm_tolerance,
                  "stop when |a| is further than this from 1 g (moving or broken)")
      ->capture_default_str();
  app->add_option("--counts-per-raw-unit", o->counts_per_raw_unit,
                  "the calibration's raw units in node counts (default: inferred)");
}

const bool registered = register_command(
    "interlock",
    "the tube node's horizon interlock: write (set), read back (show) or check (verify) its "
    "record",
    [](CLI::App& app) {
      auto o = std::make_shared<Options>();
      app.require_subcommand(1);
      CLI::App* set = app.add_subcommand(
          "set", "convert a calibration into the node's record, write it and verify it");
      CLI::App* show =
          app.add_subcommand("show", "the stored record in degrees and the node's state");
      CLI::App* verify = app.add_subcommand(
          "verify", "the node checks its stored record (with --cal: against that record too)");
      for (CLI::App* s : {set, show, verify}) add_bus_options(s, o.get());
      add_record_options(set, o.get());
      add_record_options(verify, o.get());
      return [o, set, show, verify] {
        if (set->parsed()) return run_set(*o);
        if (show->parsed()) return run_show(*o);
        (void)verify;
        return run_verify(*o);
      };
    });

}  // namespace interlock_cmd
}  // namespace plumb::cli
