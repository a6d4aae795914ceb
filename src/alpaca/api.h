// The ASCOM Alpaca API of plumb: a read-only Telescope (device 0) and a SafetyMonitor
// (device 0), the management API, and the HTML setup pages, as one function from an HTTP
// request to its response. No sockets here (alpaca/server.h carries the bytes), no pointing
// either: the values come from a Sky (alpaca/live_sky.h: the live pipeline through
// indi::DriverCore), so every rule below is tested with a scripted one.
//
//   Api api(sky, {.uid_seed = "...", .driver_info = "..."});
//   HttpResponse r = api.handle(request);   // thread-safe
//
// The contract followed is the ASCOM Alpaca API Reference (version 10, July 2025) and its
// OpenAPI documents AlpacaDeviceAPI_v1.yaml and AlpacaManagementAPI_v1.yaml (docs/alpaca.md
// says which parts and where this server departs from them):
//   - paths are case-sensitive, lower case: /api/v1/{telescope|safetymonitor}/0/{member};
//     anything else (unknown type, device number, member, a GET of a PUT-only member, a bad
//     method) is HTTP 400 with a text/plain message;
//   - GET parameters come from the query string, their names case-insensitive; PUT parameters
//     from the form-encoded body, their names case-sensitive as the API defines them (a
//     wrongly cased required parameter is missing: 400);
//   - a required parameter that is missing or does not parse (a bool that is not true/false,
//     a number that is not one), and a ClientID or ClientTransactionID that is present but not
//     an unsigned 32-bit integer, is HTTP 400; a value that parses but is out of range is
//     ErrorNumber 0x401 (InvalidValue) with HTTP 200;
//   - every HTTP 200 device response carries ClientTransactionID (the client's, 0 if none),
//     ServerTransactionID (1, 2, ... over the server's life), ErrorNumber and ErrorMessage,
//     and Value when there is one and no error;
//   - motion, guiding, parking, homing, syncing and the optional telescope properties answer
//     0x400 (NotImplemented); every Can* is false; members other than the common ones answer
//     0x407 (NotConnected) until the client connects, except SafetyMonitor.IsSafe, which is
//     false then;
//   - driver errors: 0x500 no position (the source has none: a bridge or node that does not
//     answer, no bin yet), 0x501 the solution is flagged (ambiguous, off-stripe,
//     inconsistent, near-pole: the flag is named), 0x502 the position is stale (no new tube
//     bin for stale_s).
#pragma once

#include <atomic>
#include <cstdint>
#include <mutex>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "alpaca/http.h"
#include "core/status.h"

namespace plumb::alpaca {

// Alpaca error numbers (API Reference §2.8.3; 0x500.. are this driver's own).
inline constexpr int kNotImplemented = 0x400;
inline constexpr int kInvalidValue = 0x401;
inline constexpr int kNotConnected = 0x407;
inline constexpr int kActionNotImplemented = 0x40C;
inline constexpr int kNoPosition = 0x500;
inline constexpr int kFlaggedSolution = 0x501;
inline constexpr int kStalePosition = 0x502;

// The observing site as the Telescope shows it, degrees and metres.
struct SiteDeg {
  double latitude_deg = 0;   // north positive
  double longitude_deg = 0;  // east positive
  double elevation_m = 0;
};

// What the devices show at one instant. Angles in the units Alpaca speaks.
struct SkyState {
  // A position that may be used: a fresh solution whose flag is ok. When false, error_number
  // (kNoPosition, kFlaggedSolution or kStalePosition) and error say why.
  bool position_ok = false;
  int error_number = kNoPosition;
  std::string error = "no position yet";
  double ra_hours = 0;    // apparent RA of date (JNow), [0, 24)
  double dec_deg = 0;     // apparent declination of date
  double alt_deg = 0;     // observed altitude of the tube's axis
  double az_deg = 0;      // observed azimuth, from north through east, [0, 360)
  int side_of_pier = -1;  // 0 East (pointing west), 1 West (pointing east), -1 unknown
  // Local apparent sidereal time, hours, [0, 24): always known (clock and site).
  double sidereal_hours = 0;
  // The horizon switch: true only for a fresh, usable solution above the limit.
  bool safe = false;
  std::string safety = "no position yet";  // why it is (un)safe, for the log and DriverInfo
  double utc_unix_s = 0;                   // the instant these values are for
  SiteDeg site;
  bool does_refraction = false;  // the sky conversion removes refraction (a pressure is set)
};

// Where the values come from (alpaca/live_sky.h is the live one).
class Sky {
 public:
  virtual ~Sky() = default;
  virtual SkyState state() = 0;
  // A new site from the client (Telescope.SiteLatitude etc.): kInvalidInput for a value out of
  // range, with the message to return.
  virtual Status set_site(const SiteDeg& site) = 0;
};

struct ApiOptions {
  // Mixed into the devices' UniqueIDs with the device type: the same seed gives the same IDs
  // on every start (Alpaca wants them never to change), different seeds different ones.
  std::string uid_seed = "plumb";
  std::string server_name = "plumb";
  std::string location;     // the management description's Location
  std::string driver_info;  // appended to DriverInfo (e.g. the bridge and nodes)
  std::string version;      // DriverVersion; "" takes plumb's (the CMake project version)
};

struct HttpResponse {
  int status = 200;
  std::string content_type = "application/json; charset=utf-8";
  std::string body;
};

class Api {
 public:
  Api(Sky& sky, ApiOptions options);

  // One request (method, path, query, form body) to its response. Thread-safe.
  HttpResponse handle(const HttpRequest& request);

  // The devices' UniqueIDs (management configureddevices).
  const std::string& telescope_uid() const { return telescope_uid_; }
  const std::string& safety_uid() const { return safety_uid_; }

 private:
  enum class Device { kTelescope, kSafetyMonitor };
  struct Call;  // one device request being answered (api.cc)

  HttpResponse device(const HttpRequest& request, Device device, const std::string& member);
  HttpResponse management(const HttpRequest& request, const std::string& path);
  HttpResponse setup_page(Device* device);
  // 1, 2, ...; 0 is skipped when the count wraps (the API reserves it for "not supplied").
  uint32_t next_server_id() {
    uint32_t id = ++server_transaction_;
    return id != 0 ? id : ++server_transaction_;
  }

  Sky& sky_;
  ApiOptions options_;
  std::string telescope_uid_, safety_uid_;
  std::atomic<uint32_t> server_transaction_{0};
  std::atomic<bool> telescope_connected_{false};
  std::atomic<bool> safety_connected_{false};
};

// A stable 128-bit identifier of `text` in UUID layout (xxxxxxxx-xxxx-xxxx-xxxx-xxxxxxxxxxxx,
// lower-case hexadecimal): two 64-bit FNV-1a hashes, of the text and of the text with a suffix.
// Not a secret and not random: the same text always gives the same ID.
std::string stable_uid(const std::string& text);

}  // namespace plumb::alpaca
