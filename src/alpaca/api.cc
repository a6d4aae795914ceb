#include "alpaca/api.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>

namespace plumb::alpaca {
namespace {

using Json = nlohmann::ordered_json;
using Params = std::vector<std::pair<std::string, std::string>>;

// The ASCOM interface versions served (Platform 7: ITelescopeV4, ISafetyMonitorV3).
constexpr int kTelescopeInterface = 4;
constexpr int kSafetyInterface = 3;

HttpResponse text(int status, const std::string& message) {
  return {status, "text/plain; charset=utf-8", message + "\n"};
}

enum class Kind { kBool, kNumber, kInt, kString };

struct Param {
  const char* name;
  Kind kind;
};

// What a member does once its parameters are checked: a value, or an Alpaca error.
struct Outcome {
  std::optional<Json> value;
  int error_number = 0;
  std::string error_message;
};

Outcome value(Json v) { return {std::move(v), 0, ""}; }
Outcome fail(int number, std::string message) { return {std::nullopt, number, std::move(message)}; }

std::string iso_utc(double unix_s) {
  double whole = std::floor(unix_s);
  long frac = std::lround((unix_s - whole) * 1e7);
  if (frac >= 10000000) {
    whole += 1;
    frac -= 10000000;
  }
  const std::time_t secs = static_cast<std::time_t>(whole);
  std::tm tm{};
  gmtime_r(&secs, &tm);
  char buf[96];
  std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02d.%07ldZ", tm.tm_year + 1900,
                tm.tm_mon + 1, tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec, frac);
  return buf;
}

double now_unix_s() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

// An unsigned 32-bit integer in decimal, nothing else.
std::optional<uint32_t> parse_u32(const std::string& s) {
  if (s.empty() || s.size() > 10) return std::nullopt;
  uint64_t v = 0;
  for (char c : s) {
    if (c < '0' || c > '9') return std::nullopt;
    v = v * 10 + static_cast<uint64_t>(c - '0');
  }
  if (v > 0xffffffffull) return std::nullopt;
  return static_cast<uint32_t>(v);
}

std::optional<int32_t> parse_i32(const std::string& s) {
  const bool negative = !s.empty() && s[0] == '-';
  std::optional<uint32_t> m = parse_u32(negative ? s.substr(1) : s);
  if (!m || *m > (negative ? 2147483648u : 2147483647u)) return std::nullopt;
  return negative ? static_cast<int32_t>(-static_cast<int64_t>(*m)) : static_cast<int32_t>(*m);
}

// A finite decimal number with '.' as the separator (API Reference §2.3.1).
std::optional<double> parse_number(const std::string& s) {
  if (s.empty() || s.find_first_not_of("0123456789+-.eE") != std::string::npos) return {};
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (end != s.c_str() + s.size() || !std::isfinite(v)) return std::nullopt;
  return v;
}

std::optional<bool> parse_bool(const std::string& s) {
  if (iequals(s, "true")) return true;
  if (iequals(s, "false")) return false;
  return std::nullopt;
}

const char* kind_name(Kind k) {
  switch (k) {
    case Kind::kBool:
      return "true or false";
    case Kind::kNumber:
      return "a decimal number";
    case Kind::kInt:
      return "an integer";
    case Kind::kString:
      break;
  }
  return "a string";
}

// Motion and guiding members that this read-only telescope never implements, by name: PUT
// methods with their parameters (checked before the answer, as the API's validation comes
// first), and GET properties.
const std::map<std::string, std::vector<Param>>& unimplemented_puts() {
  static const std::map<std::string, std::vector<Param>> m = {
      {"abortslew", {}},
      {"findhome", {}},
      {"park", {}},
      {"setpark", {}},
      {"unpark", {}},
      {"slewtotarget", {}},
      {"slewtotargetasync", {}},
      {"synctotarget", {}},
      {"moveaxis", {{"Axis", Kind::kInt}, {"Rate", Kind::kNumber}}},
      {"pulseguide", {{"Direction", Kind::kInt}, {"Duration", Kind::kInt}}},
      {"slewtoaltaz", {{"Azimuth", Kind::kNumber}, {"Altitude", Kind::kNumber}}},
      {"slewtoaltazasync", {{"Azimuth", Kind::kNumber}, {"Altitude", Kind::kNumber}}},
      {"synctoaltaz", {{"Azimuth", Kind::kNumber}, {"Altitude", Kind::kNumber}}},
      {"slewtocoordinates", {{"RightAscension", Kind::kNumber}, {"Declination", Kind::kNumber}}},
      {"slewtocoordinatesasync",
       {{"RightAscension", Kind::kNumber}, {"Declination", Kind::kNumber}}},
      {"synctocoordinates", {{"RightAscension", Kind::kNumber}, {"Declination", Kind::kNumber}}},
      {"sideofpier", {{"SideOfPier", Kind::kInt}}},
      {"declinationrate", {{"DeclinationRate", Kind::kNumber}}},
      {"rightascensionrate", {{"RightAscensionRate", Kind::kNumber}}},
      {"doesrefraction", {{"DoesRefraction", Kind::kBool}}},
      {"guideratedeclination", {{"GuideRateDeclination", Kind::kNumber}}},
      {"guideraterightascension", {{"GuideRateRightAscension", Kind::kNumber}}},
      {"slewsettletime", {{"SlewSettleTime", Kind::kInt}}},
      {"targetdeclination", {{"TargetDeclination", Kind::kNumber}}},
      {"targetrightascension", {{"TargetRightAscension", Kind::kNumber}}},
      {"tracking", {{"Tracking", Kind::kBool}}},
      {"trackingrate", {{"TrackingRate", Kind::kInt}}},
      {"utcdate", {{"UTCDate", Kind::kString}}},
  };
  return m;
}

const std::map<std::string, std::vector<Param>>& unimplemented_gets() {
  static const std::map<std::string, std::vector<Param>> m = {
      {"aperturearea", {}},
      {"aperturediameter", {}},
      {"focallength", {}},
      {"guideratedeclination", {}},
      {"guideraterightascension", {}},
      {"ispulseguiding", {}},
      {"slewsettletime", {}},
      {"targetdeclination", {}},
      {"targetrightascension", {}},
      {"destinationsideofpier",
       {{"RightAscension", Kind::kNumber}, {"Declination", Kind::kNumber}}},
  };
  return m;
}

// The Can* properties: all false (no motion method is implemented).
bool is_can_property(const std::string& member) {
  static const char* const names[] = {
      "canfindhome",      "canpark",    "canpulseguide",  "cansetdeclinationrate",
      "cansetguiderates", "cansetpark", "cansetpierside", "cansetrightascensionrate",
      "cansettracking",   "canslew",    "canslewaltaz",   "canslewaltazasync",
      "canslewasync",     "cansync",    "cansyncaltaz",   "canunpark"};
  for (const char* n : names) {
    if (member == n) return true;
  }
  return false;
}

uint64_t fnv1a(const std::string& text) {
  uint64_t h = 14695981039346656037ull;
  for (unsigned char c : text) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return h;
}

}  // namespace

std::string stable_uid(const std::string& text) {
  const uint64_t a = fnv1a(text), b = fnv1a(text + "#uid");
  char buf[40];
  std::snprintf(buf, sizeof buf, "%08x-%04x-%04x-%04x-%012llx", static_cast<unsigned>(a >> 32),
                static_cast<unsigned>((a >> 16) & 0xffff), static_cast<unsigned>(a & 0xffff),
                static_cast<unsigned>(b >> 48),
                static_cast<unsigned long long>(b & 0xffffffffffffull));
  return buf;
}

// One device request: its parameters and the client's transaction number.
struct Api::Call {
  std::string what;  // "GET /api/v1/telescope/0/altitude", for messages
  bool put = false;
  Params params;
  uint32_t client_transaction = 0;

  // A parameter by name: case-insensitive in a query (GET), exact in a form body (PUT).
  std::optional<std::string> find(const std::string& name) const {
    for (const auto& [n, v] : params) {
      if (put ? n == name : iequals(n, name)) return v;
    }
    return std::nullopt;
  }

  // Checks that every parameter is there and parses; the 400 to answer otherwise.
  std::optional<HttpResponse> check(const std::vector<Param>& wanted) const {
    for (const Param& p : wanted) {
      std::optional<std::string> v = find(p.name);
      if (!v) {
        return text(400, what + ": parameter " + p.name + " is missing" +
                             (put ? " (form parameter names are case-sensitive)" : ""));
      }
      bool ok = true;
      switch (p.kind) {
        case Kind::kBool:
          ok = parse_bool(*v).has_value();
          break;
        case Kind::kNumber:
          ok = parse_number(*v).has_value();
          break;
        case Kind::kInt:
          ok = parse_i32(*v).has_value();
          break;
        case Kind::kString:
          break;
      }
      if (!ok) {
        return text(400, what + ": parameter " + p.name + " is '" + *v + "', expected " +
                             kind_name(p.kind));
      }
    }
    return std::nullopt;
  }
};

#ifndef PLUMB_VERSION
#error "PLUMB_VERSION is defined by src/alpaca/CMakeLists.txt"
#endif

Api::Api(Sky& sky, ApiOptions options)
    : sky_(sky),
      options_([&] {
        if (options.version.empty()) options.version = PLUMB_VERSION;
        return std::move(options);
      }()),
      telescope_uid_(stable_uid(options_.uid_seed + "/telescope/0")),
      safety_uid_(stable_uid(options_.uid_seed + "/safetymonitor/0")) {}

HttpResponse Api::handle(const HttpRequest& request) {
  Result<std::string> path = percent_decode_path(request.path);
  if (!path.ok()) return text(400, request.path + ": " + path.status().message());
  const std::string& p = path.value();
  if (p.starts_with("/management/")) return management(request, p);
  if (p == "/setup" || p == "/setup/" || p.starts_with("/setup/v1/")) {
    if (request.method != "GET") return text(400, request.method + " " + p + ": use GET");
    if (p.starts_with("/setup/v1/")) {
      Device d;
      if (p == "/setup/v1/telescope/0/setup") {
        d = Device::kTelescope;
      } else if (p == "/setup/v1/safetymonitor/0/setup") {
        d = Device::kSafetyMonitor;
      } else {
        return text(400, p + ": no such device (this server has telescope/0 and "
                             "safetymonitor/0)");
      }
      return setup_page(&d);
    }
    return setup_page(nullptr);
  }
  static const std::string kApi = "/api/v1/";
  if (!p.starts_with(kApi)) {
    return text(400, p + ": not an Alpaca path (the device API is under /api/v1/, the "
                         "management API under /management/, the setup pages under /setup)");
  }
  // /api/v1/{type}/{number}/{member}
  const std::string rest = p.substr(kApi.size());
  const size_t s1 = rest.find('/');
  const size_t s2 = s1 == std::string::npos ? s1 : rest.find('/', s1 + 1);
  if (s2 == std::string::npos || rest.find('/', s2 + 1) != std::string::npos) {
    return text(400, p + ": expected /api/v1/DEVICE_TYPE/DEVICE_NUMBER/MEMBER");
  }
  const std::string type = rest.substr(0, s1);
  const std::string number = rest.substr(s1 + 1, s2 - s1 - 1);
  const std::string member = rest.substr(s2 + 1);
  Device d;
  if (type == "telescope") {
    d = Device::kTelescope;
  } else if (type == "safetymonitor") {
    d = Device::kSafetyMonitor;
  } else {
    return text(
        400, p + ": no device type '" + type + "' here (telescope and safetymonitor, lower case)");
  }
  std::optional<uint32_t> n = parse_u32(number);
  if (!n || *n != 0) {
    return text(400,
                p + ": no " + type + " number '" + number + "' (this server has " + type + " 0)");
  }
  if (member.empty()) return text(400, p + ": no member named");
  return device(request, d, member);
}

HttpResponse Api::device(const HttpRequest& request, Device d, const std::string& member) {
  Call call;
  call.what = request.method + " " + request.path;
  if (request.method != "GET" && request.method != "PUT") {
    return text(400, call.what + ": the Alpaca device API uses GET and PUT only");
  }
  call.put = request.method == "PUT";
  auto parsed =
      parse_form(call.put ? std::string_view(request.body) : std::string_view(request.query));
  if (!parsed.ok()) {
    return text(
        400, call.what + ": " + (call.put ? "form body: " : "query: ") + parsed.status().message());
  }
  call.params = std::move(parsed).value();
  // ClientID and ClientTransactionID are optional, but when given must be uint32.
  for (const char* id : {"ClientID", "ClientTransactionID"}) {
    std::optional<std::string> v = call.find(id);
    if (!v) continue;
    std::optional<uint32_t> u = parse_u32(*v);
    if (!u) {
      return text(400,
                  call.what + ": " + id + " is '" + *v + "', expected an unsigned 32-bit integer");
    }
    if (std::string(id) == "ClientTransactionID") call.client_transaction = *u;
  }

  const bool telescope = d == Device::kTelescope;
  std::optional<Outcome> out;
  std::optional<SkyState> sky;
  auto state = [&]() -> const SkyState& {
    if (!sky) sky = sky_.state();
    return *sky;
  };
  auto need = [&](const std::vector<Param>& params) -> std::optional<HttpResponse> {
    return call.check(params);
  };
  auto wrong_method = [&](const char* allowed) {
    return text(400, call.what + ": " + member + " is " + allowed + " only");
  };
  auto not_connected = [&] {
    return fail(kNotConnected, std::string(telescope ? "the telescope" : "the safety monitor") +
                                   " is not connected: PUT Connected=true (or Connect) first");
  };
  std::atomic<bool>& connected_flag = telescope ? telescope_connected_ : safety_connected_;
  const bool is_connected = connected_flag.load();

  // Members common to all devices.
  if (member == "connected") {
    if (!call.put) {
      out = value(is_connected);
    } else {
      if (auto bad = need({{"Connected", Kind::kBool}})) return *bad;
      connected_flag = *parse_bool(*call.find("Connected"));
      out = Outcome{};
    }
  } else if (member == "connect" || member == "disconnect") {
    if (!call.put) return wrong_method("PUT");
    connected_flag = member == "connect";  // completes at once: Connecting stays false
    out = Outcome{};
  } else if (member == "connecting") {
    if (call.put) return wrong_method("GET");
    out = value(false);
  } else if (member == "description" || member == "driverinfo" || member == "driverversion" ||
             member == "name" || member == "interfaceversion" || member == "supportedactions") {
    if (call.put) return wrong_method("GET");
    if (member == "description") {
      out = value(telescope ? "plumb: the telescope's position from MEMS accelerometers on the "
                              "tube and the hour axis (read-only: no motion commands)"
                            : "plumb: the horizon limit switch (unsafe below the limit, and "
                              "whenever the position is unknown, flagged or stale)");
    } else if (member == "driverinfo") {
      out = value("plumb alpaca " + options_.version +
                  (options_.driver_info.empty() ? "" : ": " + options_.driver_info));
    } else if (member == "driverversion") {
      out = value(options_.version);
    } else if (member == "name") {
      out = value(telescope ? "plumb telescope" : "plumb horizon limit");
    } else if (member == "interfaceversion") {
      out = value(telescope ? kTelescopeInterface : kSafetyInterface);
    } else {
      out = value(Json::array());
    }
  } else if (member == "action") {
    if (!call.put) return wrong_method("PUT");
    if (auto bad = need({{"Action", Kind::kString}, {"Parameters", Kind::kString}})) return *bad;
    out = fail(kActionNotImplemented, "action '" + *call.find("Action") +
                                          "' is not implemented (SupportedActions is empty)");
  } else if (member == "commandblind" || member == "commandbool" || member == "commandstring") {
    if (!call.put) return wrong_method("PUT");
    if (auto bad = need({{"Command", Kind::kString}, {"Raw", Kind::kBool}})) return *bad;
    out = fail(kNotImplemented, member + " is not implemented");
  } else if (member == "devicestate") {
    if (call.put) return wrong_method("GET");
    if (!is_connected) {
      out = not_connected();
    } else {
      const SkyState& s = state();
      Json list = Json::array();
      auto add = [&](const char* name, Json v) { list.push_back({{"Name", name}, {"Value", v}}); };
      if (telescope) {
        if (s.position_ok) {
          add("Altitude", s.alt_deg);
          add("Azimuth", s.az_deg);
          add("Declination", s.dec_deg);
          add("RightAscension", s.ra_hours);
          add("SideOfPier", s.side_of_pier);
        }
        add("AtHome", false);
        add("AtPark", false);
        add("SiderealTime", s.sidereal_hours);
        add("Slewing", false);
        add("Tracking", false);
        add("UTCDate", iso_utc(now_unix_s()));
      } else {
        add("IsSafe", s.safe);
      }
      add("TimeStamp", iso_utc(now_unix_s()));
      out = value(std::move(list));
    }
  } else if (!telescope) {
    if (member != "issafe") {
      return text(400, call.what + ": '" + member + "' is not a SafetyMonitor member");
    }
    if (call.put) return wrong_method("GET");
    // Unknown is unsafe: false before the client connects, and without a fresh, usable
    // position above the limit.
    out = value(is_connected && state().safe);
  } else if (call.put && unimplemented_puts().count(member)) {
    if (auto bad = need(unimplemented_puts().at(member))) return *bad;
    out = fail(kNotImplemented, member +
                                    " is not implemented: plumb only reads the telescope's "
                                    "position and never moves it");
  } else if (!call.put && unimplemented_gets().count(member)) {
    if (auto bad = need(unimplemented_gets().at(member))) return *bad;
    out = fail(kNotImplemented, member + " is not implemented by plumb's read-only telescope");
  } else if (member == "sitelatitude" || member == "sitelongitude" || member == "siteelevation") {
    const char* param = member == "sitelatitude"    ? "SiteLatitude"
                        : member == "sitelongitude" ? "SiteLongitude"
                                                    : "SiteElevation";
    if (call.put) {
      if (auto bad = need({{param, Kind::kNumber}})) return *bad;
    }
    if (!is_connected) {
      out = not_connected();
    } else if (!call.put) {
      const SiteDeg& site = state().site;
      out = value(member == "sitelatitude"    ? site.latitude_deg
                  : member == "sitelongitude" ? site.longitude_deg
                                              : site.elevation_m);
    } else {
      const double v = *parse_number(*call.find(param));
      SiteDeg site = state().site;
      (member == "sitelatitude"    ? site.latitude_deg
       : member == "sitelongitude" ? site.longitude_deg
                                   : site.elevation_m) = v;
      const bool in_range = member == "sitelatitude"    ? std::abs(v) <= 90
                            : member == "sitelongitude" ? std::abs(v) <= 180
                                                        : (v >= -300 && v <= 10000);
      Status st = in_range
                      ? sky_.set_site(site)
                      : Status(StatusCode::kInvalidInput,
                               std::string(param) + " " + std::to_string(v) + " is out of range (" +
                                   (member == "sitelatitude"    ? "-90 to 90 degrees"
                                    : member == "sitelongitude" ? "-180 to 180 degrees"
                                                                : "-300 to 10000 m") +
                                   ")");
      out = st.ok() ? Outcome{} : fail(kInvalidValue, st.message());
    }
  } else if (call.put) {
    return text(400, call.what + ": '" + member + "' is not a Telescope member that takes PUT");
  } else {
    // Telescope GET members that need a connection.
    std::optional<Outcome> answer;
    auto position = [&](double SkyState::*field) {
      const SkyState& s = state();
      return s.position_ok ? value(s.*field) : fail(s.error_number, s.error);
    };
    if (member == "canmoveaxis" || member == "axisrates") {
      if (auto bad = need({{"Axis", Kind::kInt}})) return *bad;
      const int axis = *parse_i32(*call.find("Axis"));
      if (axis < 0 || axis > 2) {
        answer = fail(kInvalidValue, "Axis " + std::to_string(axis) +
                                         " does not exist (0 primary, 1 secondary, 2 tertiary)");
      } else {
        answer = member == "canmoveaxis" ? value(false) : value(Json::array());
      }
    } else if (is_can_property(member)) {
      answer = value(false);
    } else if (member == "rightascension") {
      answer = position(&SkyState::ra_hours);
    } else if (member == "declination") {
      answer = position(&SkyState::dec_deg);
    } else if (member == "altitude") {
      answer = position(&SkyState::alt_deg);
    } else if (member == "azimuth") {
      answer = position(&SkyState::az_deg);
    } else if (member == "sideofpier") {
      const SkyState& s = state();
      answer = s.position_ok ? value(s.side_of_pier) : fail(s.error_number, s.error);
    } else if (member == "siderealtime") {
      answer = value(state().sidereal_hours);
    } else if (member == "alignmentmode") {
      answer = value(2);  // GermanPolar
    } else if (member == "equatorialsystem") {
      answer = value(1);  // Topocentric: apparent place of date, what the sky conversion gives
    } else if (member == "athome" || member == "atpark" || member == "slewing" ||
               member == "tracking") {
      answer = value(false);  // plumb neither parks, homes, slews nor drives the mount
    } else if (member == "declinationrate" || member == "rightascensionrate") {
      answer = value(0.0);
    } else if (member == "doesrefraction") {
      answer = value(state().does_refraction);
    } else if (member == "trackingrate") {
      answer = value(0);  // Sidereal
    } else if (member == "trackingrates") {
      answer = value(Json::array({0}));
    } else if (member == "utcdate") {
      answer = value(iso_utc(now_unix_s()));
    } else if (unimplemented_puts().count(member)) {
      return wrong_method("PUT");
    } else {
      return text(400, call.what + ": '" + member + "' is not a Telescope member");
    }
    out = is_connected ? std::move(answer) : not_connected();
  }

  Json body;
  if (out->error_number == 0 && out->value) body["Value"] = *out->value;
  body["ClientTransactionID"] = call.client_transaction;
  body["ServerTransactionID"] = next_server_id();
  body["ErrorNumber"] = out->error_number;
  body["ErrorMessage"] = out->error_message;
  return {200, "application/json; charset=utf-8", body.dump()};
}

HttpResponse Api::management(const HttpRequest& request, const std::string& path) {
  const std::string what = request.method + " " + path;
  if (path != "/management/apiversions" && path != "/management/v1/description" &&
      path != "/management/v1/configureddevices") {
    return text(400, what +
                         ": unknown management path (apiversions, v1/description, "
                         "v1/configureddevices)");
  }
  if (request.method != "GET") return text(400, what + ": the management API uses GET");
  auto parsed = parse_form(request.query);
  if (!parsed.ok()) return text(400, what + ": query: " + parsed.status().message());
  uint32_t client_transaction = 0;
  for (const auto& [name, v] : parsed.value()) {
    if (!iequals(name, "ClientID") && !iequals(name, "ClientTransactionID")) continue;
    std::optional<uint32_t> u = parse_u32(v);
    if (!u) {
      return text(400, what + ": " + name + " is '" + v + "', expected an unsigned 32-bit integer");
    }
    if (iequals(name, "ClientTransactionID")) client_transaction = *u;
  }
  Json body;
  if (path == "/management/apiversions") {
    body["Value"] = Json::array({1});
  } else if (path == "/management/v1/description") {
    body["Value"] = {{"ServerName", options_.server_name},
                     {"Manufacturer", "plumb"},
                     {"ManufacturerVersion", options_.version},
                     {"Location", options_.location}};
  } else {
    body["Value"] = Json::array({{{"DeviceName", "plumb telescope"},
                                  {"DeviceType", "Telescope"},
                                  {"DeviceNumber", 0},
                                  {"UniqueID", telescope_uid_}},
                                 {{"DeviceName", "plumb horizon limit"},
                                  {"DeviceType", "SafetyMonitor"},
                                  {"DeviceNumber", 0},
                                  {"UniqueID", safety_uid_}}});
  }
  body["ClientTransactionID"] = client_transaction;
  body["ServerTransactionID"] = next_server_id();
  return {200, "application/json; charset=utf-8", body.dump()};
}

HttpResponse Api::setup_page(Device* device) {
  const SkyState s = sky_.state();
  auto escape = [](const std::string& t) {
    std::string o;
    for (char c : t) {
      if (c == '<') {
        o += "&lt;";
      } else if (c == '>') {
        o += "&gt;";
      } else if (c == '&') {
        o += "&amp;";
      } else {
        o += c;
      }
    }
    return o;
  };
  std::string html =
      "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>plumb alpaca</title></head>"
      "<body><h1>plumb " +
      escape(options_.version) +
      "</h1><p>MEMS accelerometers as an absolute pointing sensor and horizon limit switch "
      "(read-only). Settings are given on the command line (<code>plumb alpaca "
      "--help</code>); there is nothing to configure here.</p>";
  if (device == nullptr || *device == Device::kTelescope) {
    html += "<h2>Telescope 0</h2><p>" +
            (s.position_ok ? "position ok" : "no position: " + escape(s.error)) + "</p>";
  }
  if (device == nullptr || *device == Device::kSafetyMonitor) {
    html += "<h2>SafetyMonitor 0</h2><p>" + std::string(s.safe ? "safe" : "UNSAFE") + ": " +
            escape(s.safety) + "</p>";
  }
  if (!options_.driver_info.empty()) html += "<p>" + escape(options_.driver_info) + "</p>";
  html += "</body></html>\n";
  return {200, "text/html; charset=utf-8", html};
}

}  // namespace plumb::alpaca
