// The Alpaca API against its document: every device endpoint of the Telescope, the
// SafetyMonitor and the common members (the table below is every path of the OpenAPI document
// AlpacaDeviceAPI_v1.yaml, ASCOMRemote commit bf34ab38, for these two device types, with its
// 200 response schema), the management API, the error numbers, transaction IDs, parameter
// casing and the HTTP 400s. The values come from a scripted Sky.
#include "alpaca/api.h"

#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <regex>
#include <set>
#include <string>

#include "alpaca/schema_test_support.h"

namespace plumb::alpaca {
namespace {

using nlohmann::json;

class ScriptedSky : public Sky {
 public:
  SkyState s;
  std::vector<SiteDeg> sites_set;
  SkyState state() override { return s; }
  Status set_site(const SiteDeg& site) override {
    sites_set.push_back(site);
    s.site = site;
    return Status::Ok();
  }
};

SkyState good_state() {
  SkyState s;
  s.position_ok = true;
  s.error_number = 0;
  s.error = "";
  s.ra_hours = 5.25;
  s.dec_deg = -12.5;
  s.alt_deg = 33.0;
  s.az_deg = 181.5;
  s.side_of_pier = 1;
  s.sidereal_hours = 7.75;
  s.safe = true;
  s.safety = "safe: above";
  s.site = {47.9, 19.05, 120};
  return s;
}

HttpRequest request(const std::string& method, const std::string& path, const std::string& params) {
  HttpRequest r;
  r.method = method;
  r.path = path;
  r.target = path;
  if (method == "PUT") {
    r.body = params;
  } else {
    r.query = params;
  }
  return r;
}

struct Endpoint {
  const char* method;
  const char* device;
  const char* member;
  const char* response;  // the OpenAPI 200 response
  const char* params;    // valid values of its required parameters
};

const Endpoint kEndpoints[] = {
    {"PUT", "telescope", "action", "StringResponse", "Action=foo&Parameters="},
    {"PUT", "safetymonitor", "action", "StringResponse", "Action=foo&Parameters="},
    {"PUT", "telescope", "commandblind", "MethodResponse", "Command=x&Raw=false"},
    {"PUT", "safetymonitor", "commandblind", "MethodResponse", "Command=x&Raw=false"},
    {"PUT", "telescope", "commandbool", "BoolResponse", "Command=x&Raw=false"},
    {"PUT", "safetymonitor", "commandbool", "BoolResponse", "Command=x&Raw=false"},
    {"PUT", "telescope", "commandstring", "StringResponse", "Command=x&Raw=false"},
    {"PUT", "safetymonitor", "commandstring", "StringResponse", "Command=x&Raw=false"},
    {"PUT", "telescope", "connect", "MethodResponse", ""},
    {"PUT", "safetymonitor", "connect", "MethodResponse", ""},
    {"GET", "telescope", "connected", "BoolResponse", ""},
    {"GET", "safetymonitor", "connected", "BoolResponse", ""},
    {"PUT", "telescope", "connected", "MethodResponse", "Connected=true"},
    {"PUT", "safetymonitor", "connected", "MethodResponse", "Connected=true"},
    {"GET", "telescope", "connecting", "BoolResponse", ""},
    {"GET", "safetymonitor", "connecting", "BoolResponse", ""},
    {"GET", "telescope", "description", "StringResponse", ""},
    {"GET", "safetymonitor", "description", "StringResponse", ""},
    {"GET", "telescope", "devicestate", "DeviceStateResponse", ""},
    {"GET", "safetymonitor", "devicestate", "DeviceStateResponse", ""},
    {"PUT", "telescope", "disconnect", "MethodResponse", ""},
    {"PUT", "safetymonitor", "disconnect", "MethodResponse", ""},
    {"GET", "telescope", "driverinfo", "StringResponse", ""},
    {"GET", "safetymonitor", "driverinfo", "StringResponse", ""},
    {"GET", "telescope", "driverversion", "StringResponse", ""},
    {"GET", "safetymonitor", "driverversion", "StringResponse", ""},
    {"GET", "telescope", "interfaceversion", "IntResponse", ""},
    {"GET", "safetymonitor", "interfaceversion", "IntResponse", ""},
    {"GET", "telescope", "name", "StringResponse", ""},
    {"GET", "safetymonitor", "name", "StringResponse", ""},
    {"GET", "telescope", "supportedactions", "StringArrayResponse", ""},
    {"GET", "safetymonitor", "supportedactions", "StringArrayResponse", ""},
    {"GET", "safetymonitor", "issafe", "BoolResponse", ""},
    {"GET", "telescope", "alignmentmode", "AlignmentModeResponse", ""},
    {"GET", "telescope", "altitude", "DoubleResponse", ""},
    {"GET", "telescope", "aperturearea", "DoubleResponse", ""},
    {"GET", "telescope", "aperturediameter", "DoubleResponse", ""},
    {"GET", "telescope", "athome", "BoolResponse", ""},
    {"GET", "telescope", "atpark", "BoolResponse", ""},
    {"GET", "telescope", "azimuth", "DoubleResponse", ""},
    {"GET", "telescope", "canfindhome", "BoolResponse", ""},
    {"GET", "telescope", "canpark", "BoolResponse", ""},
    {"GET", "telescope", "canpulseguide", "BoolResponse", ""},
    {"GET", "telescope", "cansetdeclinationrate", "BoolResponse", ""},
    {"GET", "telescope", "cansetguiderates", "BoolResponse", ""},
    {"GET", "telescope", "cansetpark", "BoolResponse", ""},
    {"GET", "telescope", "cansetpierside", "BoolResponse", ""},
    {"GET", "telescope", "cansetrightascensionrate", "BoolResponse", ""},
    {"GET", "telescope", "cansettracking", "BoolResponse", ""},
    {"GET", "telescope", "canslew", "BoolResponse", ""},
    {"GET", "telescope", "canslewaltaz", "BoolResponse", ""},
    {"GET", "telescope", "canslewaltazasync", "BoolResponse", ""},
    {"GET", "telescope", "canslewasync", "BoolResponse", ""},
    {"GET", "telescope", "cansync", "BoolResponse", ""},
    {"GET", "telescope", "cansyncaltaz", "BoolResponse", ""},
    {"GET", "telescope", "canunpark", "BoolResponse", ""},
    {"GET", "telescope", "declination", "DoubleResponse", ""},
    {"GET", "telescope", "declinationrate", "DoubleResponse", ""},
    {"PUT", "telescope", "declinationrate", "MethodResponse", "DeclinationRate=0"},
    {"GET", "telescope", "doesrefraction", "BoolResponse", ""},
    {"PUT", "telescope", "doesrefraction", "MethodResponse", "DoesRefraction=false"},
    {"GET", "telescope", "equatorialsystem", "EquatorialCoordinateTypeResponse", ""},
    {"GET", "telescope", "focallength", "DoubleResponse", ""},
    {"GET", "telescope", "guideratedeclination", "DoubleResponse", ""},
    {"PUT", "telescope", "guideratedeclination", "MethodResponse", "GuideRateDeclination=0.004"},
    {"GET", "telescope", "guideraterightascension", "DoubleResponse", ""},
    {"PUT", "telescope", "guideraterightascension", "MethodResponse",
     "GuideRateRightAscension=0.004"},
    {"GET", "telescope", "ispulseguiding", "BoolResponse", ""},
    {"GET", "telescope", "rightascension", "RightAscensionResponse", ""},
    {"GET", "telescope", "rightascensionrate", "DoubleResponse", ""},
    {"PUT", "telescope", "rightascensionrate", "MethodResponse", "RightAscensionRate=0"},
    {"GET", "telescope", "sideofpier", "PierSideResponse", ""},
    {"PUT", "telescope", "sideofpier", "MethodResponse", "SideOfPier=0"},
    {"GET", "telescope", "siderealtime", "DoubleResponse", ""},
    {"GET", "telescope", "siteelevation", "DoubleResponse", ""},
    {"PUT", "telescope", "siteelevation", "MethodResponse", "SiteElevation=100"},
    {"GET", "telescope", "sitelatitude", "DoubleResponse", ""},
    {"PUT", "telescope", "sitelatitude", "MethodResponse", "SiteLatitude=47.9"},
    {"GET", "telescope", "sitelongitude", "DoubleResponse", ""},
    {"PUT", "telescope", "sitelongitude", "MethodResponse", "SiteLongitude=19"},
    {"GET", "telescope", "slewing", "BoolResponse", ""},
    {"GET", "telescope", "slewsettletime", "IntResponse", ""},
    {"PUT", "telescope", "slewsettletime", "MethodResponse", "SlewSettleTime=0"},
    {"GET", "telescope", "targetdeclination", "DeclinationResponse", ""},
    {"PUT", "telescope", "targetdeclination", "MethodResponse", "TargetDeclination=20"},
    {"GET", "telescope", "targetrightascension", "DoubleResponse", ""},
    {"PUT", "telescope", "targetrightascension", "MethodResponse", "TargetRightAscension=5.5"},
    {"GET", "telescope", "tracking", "BoolResponse", ""},
    {"PUT", "telescope", "tracking", "MethodResponse", "Tracking=false"},
    {"GET", "telescope", "trackingrate", "DriveRateResponse", ""},
    {"PUT", "telescope", "trackingrate", "MethodResponse", "TrackingRate=0"},
    {"GET", "telescope", "trackingrates", "DriveRatesResponse", ""},
    {"GET", "telescope", "utcdate", "TelescopeUTCDateResponse", ""},
    {"PUT", "telescope", "utcdate", "MethodResponse", "UTCDate=2026-12-20T01:00:00.0000000Z"},
    {"PUT", "telescope", "abortslew", "MethodResponse", ""},
    {"GET", "telescope", "axisrates", "AxisRatesResponse", "Axis=0"},
    {"GET", "telescope", "canmoveaxis", "BoolResponse", "Axis=0"},
    {"GET", "telescope", "destinationsideofpier", "PierSideResponse",
     "RightAscension=5.5&Declination=20"},
    {"PUT", "telescope", "findhome", "MethodResponse", ""},
    {"PUT", "telescope", "moveaxis", "MethodResponse", "Axis=0&Rate=1.5"},
    {"PUT", "telescope", "park", "MethodResponse", ""},
    {"PUT", "telescope", "pulseguide", "MethodResponse", "Direction=0&Duration=100"},
    {"PUT", "telescope", "setpark", "MethodResponse", ""},
    {"PUT", "telescope", "slewtoaltaz", "MethodResponse", "Azimuth=180&Altitude=45"},
    {"PUT", "telescope", "slewtoaltazasync", "MethodResponse", "Azimuth=180&Altitude=45"},
    {"PUT", "telescope", "slewtocoordinates", "MethodResponse",
     "RightAscension=5.5&Declination=20"},
    {"PUT", "telescope", "slewtocoordinatesasync", "MethodResponse",
     "RightAscension=5.5&Declination=20"},
    {"PUT", "telescope", "slewtotarget", "MethodResponse", ""},
    {"PUT", "telescope", "slewtotargetasync", "MethodResponse", ""},
    {"PUT", "telescope", "synctoaltaz", "MethodResponse", "Azimuth=180&Altitude=45"},
    {"PUT", "telescope", "synctocoordinates", "MethodResponse",
     "RightAscension=5.5&Declination=20"},
    {"PUT", "telescope", "synctotarget", "MethodResponse", ""},
    {"PUT", "telescope", "unpark", "MethodResponse", ""},

};

// What each endpoint must answer on a connected device with a usable position: 0, or the
// error number for members that this read-only telescope does not implement.
int expected_error(const Endpoint& e) {
  const std::string m = e.member, method = e.method;
  if (m == "action") return kActionNotImplemented;
  if (m.starts_with("command")) return kNotImplemented;
  static const std::set<std::string> telescope_gets = {"alignmentmode",
                                                       "altitude",
                                                       "athome",
                                                       "atpark",
                                                       "azimuth",
                                                       "declination",
                                                       "declinationrate",
                                                       "doesrefraction",
                                                       "equatorialsystem",
                                                       "rightascension",
                                                       "rightascensionrate",
                                                       "sideofpier",
                                                       "siderealtime",
                                                       "siteelevation",
                                                       "sitelatitude",
                                                       "sitelongitude",
                                                       "slewing",
                                                       "tracking",
                                                       "trackingrate",
                                                       "trackingrates",
                                                       "utcdate",
                                                       "axisrates",
                                                       "canmoveaxis"};
  static const std::set<std::string> common = {
      "connect",          "connected",  "connecting",       "description",
      "devicestate",      "disconnect", "driverinfo",       "driverversion",
      "interfaceversion", "name",       "supportedactions", "issafe"};
  if (common.count(m)) return 0;
  if (std::string(e.device) == "telescope") {
    if (m.starts_with("can") && method == "GET") return 0;
    if (method == "GET" && telescope_gets.count(m)) return 0;
    if (method == "PUT" && m.starts_with("site")) return 0;
  }
  return kNotImplemented;
}

TEST(AlpacaApi, EveryEndpointAnswersItsSchemaWithTheRightErrorNumber) {
  ScriptedSky sky;
  sky.s = good_state();
  Api api(sky, {});
  for (const char* dev : {"telescope", "safetymonitor"}) {
    HttpResponse r = api.handle(
        request("PUT", std::string("/api/v1/") + dev + "/0/connected", "Connected=true"));
    ASSERT_EQ(r.status, 200) << r.body;
  }
  uint32_t last_server_id = 0, client_id = 100;
  size_t checked = 0;
  // Disconnect last: it would make the members after it NotConnected.
  for (int pass = 0; pass < 2; ++pass) {
    for (const Endpoint& e : kEndpoints) {
      if ((std::string(e.member) == "disconnect") != (pass == 1)) continue;
      SCOPED_TRACE(std::string(e.method) + " " + e.device + "/" + e.member);
      const std::string params = std::string(e.params) + (e.params[0] ? "&" : "") +
                                 "ClientID=9&ClientTransactionID=" + std::to_string(++client_id);
      HttpResponse r = api.handle(
          request(e.method, std::string("/api/v1/") + e.device + "/0/" + e.member, params));
      ASSERT_EQ(r.status, 200) << r.body;
      EXPECT_EQ(r.content_type, "application/json; charset=utf-8");
      json j = json::parse(r.body);
      const int want = expected_error(e);
      std::string why = test::check_device_response(j, e.response, want == 0);
      EXPECT_EQ(why, "") << r.body;
      EXPECT_EQ(j["ErrorNumber"], want) << r.body;
      EXPECT_EQ(j["ClientTransactionID"], client_id);
      EXPECT_GT(j["ServerTransactionID"].get<uint32_t>(), last_server_id);
      last_server_id = j["ServerTransactionID"];
      if (want != 0) {
        EXPECT_NE(j["ErrorMessage"].get<std::string>(), "");
      }
      ++checked;
    }
  }
  EXPECT_EQ(checked, std::size(kEndpoints));
}

json get(Api& api, const std::string& path, const std::string& query = "") {
  HttpResponse r = api.handle(request("GET", path, query));
  EXPECT_EQ(r.status, 200) << path << ": " << r.body;
  return r.status == 200 ? json::parse(r.body) : json();
}

json put(Api& api, const std::string& path, const std::string& body) {
  HttpResponse r = api.handle(request("PUT", path, body));
  EXPECT_EQ(r.status, 200) << path << ": " << r.body;
  return r.status == 200 ? json::parse(r.body) : json();
}

TEST(AlpacaApi, ValuesComeFromTheSky) {
  ScriptedSky sky;
  sky.s = good_state();
  Api api(sky, {});
  put(api, "/api/v1/telescope/0/connect", "");
  put(api, "/api/v1/safetymonitor/0/connect", "");
  EXPECT_EQ(get(api, "/api/v1/telescope/0/rightascension")["Value"], 5.25);
  EXPECT_EQ(get(api, "/api/v1/telescope/0/declination")["Value"], -12.5);
  EXPECT_EQ(get(api, "/api/v1/telescope/0/altitude")["Value"], 33.0);
  EXPECT_EQ(get(api, "/api/v1/telescope/0/azimuth")["Value"], 181.5);
  EXPECT_EQ(get(api, "/api/v1/telescope/0/sideofpier")["Value"], 1);
  EXPECT_EQ(get(api, "/api/v1/telescope/0/siderealtime")["Value"], 7.75);
  EXPECT_EQ(get(api, "/api/v1/telescope/0/sitelongitude")["Value"], 19.05);
  EXPECT_EQ(get(api, "/api/v1/safetymonitor/0/issafe")["Value"], true);
  json state = get(api, "/api/v1/telescope/0/devicestate");
  std::set<std::string> names;
  for (const json& item : state["Value"]) names.insert(item["Name"]);
  EXPECT_EQ(names, (std::set<std::string>{"Altitude", "Azimuth", "Declination", "RightAscension",
                                          "SideOfPier", "AtHome", "AtPark", "SiderealTime",
                                          "Slewing", "Tracking", "UTCDate", "TimeStamp"}));
  // A site from the client goes to the sky; out of range is InvalidValue and goes nowhere.
  EXPECT_EQ(put(api, "/api/v1/telescope/0/sitelatitude", "SiteLatitude=-33.5")["ErrorNumber"], 0);
  ASSERT_EQ(sky.sites_set.size(), 1u);
  EXPECT_EQ(sky.sites_set[0].latitude_deg, -33.5);
  EXPECT_EQ(sky.sites_set[0].longitude_deg, 19.05);
  EXPECT_EQ(put(api, "/api/v1/telescope/0/sitelatitude", "SiteLatitude=95")["ErrorNumber"],
            kInvalidValue);
  EXPECT_EQ(put(api, "/api/v1/telescope/0/siteelevation", "SiteElevation=-400")["ErrorNumber"],
            kInvalidValue);
  EXPECT_EQ(sky.sites_set.size(), 1u);
  EXPECT_EQ(get(api, "/api/v1/telescope/0/canmoveaxis", "Axis=3")["ErrorNumber"], kInvalidValue);
  EXPECT_EQ(get(api, "/api/v1/telescope/0/axisrates", "Axis=-1")["ErrorNumber"], kInvalidValue);
}

// Unknown is unsafe, and a position that may not be used is an error with its reason.
TEST(AlpacaApi, NoUsablePositionIsAnErrorAndUnsafe) {
  ScriptedSky sky;
  Api api(sky, {});
  // Before connecting: NotConnected for the position, IsSafe false without an error.
  sky.s = good_state();
  EXPECT_EQ(get(api, "/api/v1/telescope/0/altitude")["ErrorNumber"], kNotConnected);
  json safe = get(api, "/api/v1/safetymonitor/0/issafe");
  EXPECT_EQ(safe["ErrorNumber"], 0);
  EXPECT_EQ(safe["Value"], false);
  EXPECT_EQ(get(api, "/api/v1/telescope/0/connected")["Value"], false);
  put(api, "/api/v1/telescope/0/connected", "Connected=true");
  put(api, "/api/v1/safetymonitor/0/connected", "Connected=true");
  EXPECT_EQ(get(api, "/api/v1/telescope/0/connected")["Value"], true);
  for (int number : {kNoPosition, kFlaggedSolution, kStalePosition}) {
    sky.s = good_state();
    sky.s.position_ok = false;
    sky.s.safe = false;
    sky.s.error_number = number;
    sky.s.error = "why " + std::to_string(number);
    for (const char* m : {"rightascension", "declination", "altitude", "azimuth", "sideofpier"}) {
      json j = get(api, std::string("/api/v1/telescope/0/") + m);
      EXPECT_EQ(j["ErrorNumber"], number) << m;
      EXPECT_EQ(j["ErrorMessage"], sky.s.error) << m;
      EXPECT_FALSE(j.contains("Value")) << m;
    }
    EXPECT_EQ(get(api, "/api/v1/safetymonitor/0/issafe")["Value"], false);
    // The clock and the site are still known.
    EXPECT_EQ(get(api, "/api/v1/telescope/0/siderealtime")["ErrorNumber"], 0);
  }
  put(api, "/api/v1/safetymonitor/0/disconnect", "");
  sky.s = good_state();
  EXPECT_EQ(get(api, "/api/v1/safetymonitor/0/issafe")["Value"], false);
}

TEST(AlpacaApi, TransactionIdsAndParameterCasing) {
  ScriptedSky sky;
  sky.s = good_state();
  Api api(sky, {});
  // GET: names in any case; no ID gives 0.
  EXPECT_EQ(get(api, "/api/v1/telescope/0/name", "clienttransactionid=41")["ClientTransactionID"],
            41);
  EXPECT_EQ(get(api, "/api/v1/telescope/0/name",
                "CLIENTTRANSACTIONID=42&clientid=1")["ClientTransactionID"],
            42);
  EXPECT_EQ(get(api, "/api/v1/telescope/0/name")["ClientTransactionID"], 0);
  EXPECT_EQ(get(api, "/api/v1/telescope/0/name", "ExtraParameter=1")["ErrorNumber"], 0);
  // PUT: names as the API spells them; a wrongly cased ID is ignored, a wrongly cased required
  // parameter is missing.
  EXPECT_EQ(put(api, "/api/v1/telescope/0/connected",
                "Connected=true&clienttransactionid=5")["ClientTransactionID"],
            0);
  EXPECT_EQ(put(api, "/api/v1/telescope/0/connected",
                "Connected=true&ClientTransactionID=6")["ClientTransactionID"],
            6);
  HttpResponse r = api.handle(request("PUT", "/api/v1/telescope/0/connected", "connected=true"));
  EXPECT_EQ(r.status, 400);
  EXPECT_EQ(r.content_type, "text/plain; charset=utf-8");
  EXPECT_NE(r.body.find("parameter Connected is missing"), std::string::npos) << r.body;
  // Server IDs count up from 1.
  ScriptedSky sky2;
  Api fresh(sky2, {});
  EXPECT_EQ(get(fresh, "/management/apiversions")["ServerTransactionID"], 1);
  EXPECT_EQ(get(fresh, "/api/v1/telescope/0/name")["ServerTransactionID"], 2);
}

TEST(AlpacaApi, MalformedRequestsAreHttp400WithAReason) {
  ScriptedSky sky;
  sky.s = good_state();
  Api api(sky, {});
  struct Case {
    const char* method;
    const char* path;
    const char* params;
    const char* says;
  };
  const Case cases[] = {
      {"GET", "/api/v1/Telescope/0/name", "", "no device type 'Telescope'"},
      {"GET", "/api/v1/camera/0/name", "", "no device type 'camera'"},
      {"GET", "/api/v2/telescope/0/name", "", "not an Alpaca path"},
      {"GET", "/apx/v1/telescope/0/name", "", "not an Alpaca path"},
      {"GET", "/api/v1/telescope/1/name", "", "no telescope number '1'"},
      {"GET", "/api/v1/telescope/-1/name", "", "no telescope number '-1'"},
      {"GET", "/api/v1/telescope/A/name", "", "no telescope number 'A'"},
      {"GET", "/api/v1/telescope/0/Name", "", "not a Telescope member"},
      {"GET", "/api/v1/telescope/0/descrip", "", "not a Telescope member"},
      {"GET", "/api/v1/safetymonitor/0/altitude", "", "not a SafetyMonitor member"},
      {"GET", "/api/v1/telescope/0", "", "expected /api/v1/DEVICE_TYPE"},
      {"GET", "/api/v1/telescope/0/abortslew", "", "abortslew is PUT only"},
      {"PUT", "/api/v1/telescope/0/name", "", "name is GET only"},
      {"PUT", "/api/v1/telescope/0/altitude", "", "not a Telescope member that takes PUT"},
      {"POST", "/api/v1/telescope/0/connected", "Connected=true", "GET and PUT only"},
      {"DELETE", "/api/v1/telescope/0/connected", "", "GET and PUT only"},
      {"PUT", "/api/v1/telescope/0/connected", "Connected=", "expected true or false"},
      {"PUT", "/api/v1/telescope/0/connected", "Connected=123456", "expected true or false"},
      {"PUT", "/api/v1/telescope/0/connected", "Connected=asdqwe", "expected true or false"},
      {"GET", "/api/v1/telescope/0/name", "ClientID=", "ClientID is ''"},
      {"GET", "/api/v1/telescope/0/name", "ClientID=%20%20", "ClientID is '  '"},
      {"GET", "/api/v1/telescope/0/name", "ClientTransactionID=-67890", "unsigned 32-bit"},
      {"GET", "/api/v1/telescope/0/name", "ClientTransactionID=qweqwe", "unsigned 32-bit"},
      {"GET", "/api/v1/telescope/0/name", "ClientTransactionID=4294967296", "unsigned 32-bit"},
      {"GET", "/api/v1/telescope/0/name", "x=%zz", "bad %-escape"},
      {"GET", "/api/v1/telescope/0/canmoveaxis", "", "parameter Axis is missing"},
      {"GET", "/api/v1/telescope/0/canmoveaxis", "Axis=one", "expected an integer"},
      {"PUT", "/api/v1/telescope/0/sitelatitude", "SiteLatitude=47,9", "a decimal number"},
      {"PUT", "/api/v1/telescope/0/sitelatitude", "SiteLatitude=nan", "a decimal number"},
      {"PUT", "/api/v1/telescope/0/moveaxis", "Axis=0", "parameter Rate is missing"},
      {"PUT", "/api/v1/telescope/0/slewtocoordinates", "RightAscension=1&declination=2",
       "parameter Declination is missing"},
      {"GET", "/management/v2/description", "", "unknown management path"},
      {"PUT", "/management/apiversions", "", "uses GET"},
      {"GET", "/setup/v1/camera/0/setup", "", "no such device"},
      {"GET", "/", "", "not an Alpaca path"},
  };
  for (const Case& c : cases) {
    HttpResponse r = api.handle(request(c.method, c.path, c.params));
    EXPECT_EQ(r.status, 400) << c.method << " " << c.path << " " << c.params << ": " << r.body;
    EXPECT_EQ(r.content_type, "text/plain; charset=utf-8");
    EXPECT_NE(r.body.find(c.says), std::string::npos)
        << c.path << " " << c.params << ": " << r.body;
  }
}

TEST(AlpacaApi, ManagementApiFollowsItsSchema) {
  ScriptedSky sky;
  ApiOptions o;
  o.uid_seed = "machine-a|127.0.0.1:7430|11";
  o.location = "latitude 47.9";
  Api api(sky, o);
  json v = get(api, "/management/apiversions", "ClientTransactionID=3");
  EXPECT_EQ(test::check_management_response(v, "IntArray"), "");
  EXPECT_EQ(v["Value"], json::array({1}));
  EXPECT_EQ(v["ClientTransactionID"], 3);
  json d = get(api, "/management/v1/description");
  EXPECT_EQ(test::check_management_response(d, "Description"), "");
  EXPECT_EQ(d["Value"]["Location"], "latitude 47.9");
  json c = get(api, "/management/v1/configureddevices");
  EXPECT_EQ(test::check_management_response(c, "ConfiguredDevices"), "");
  ASSERT_EQ(c["Value"].size(), 2u);
  EXPECT_EQ(c["Value"][0]["DeviceType"], "Telescope");
  EXPECT_EQ(c["Value"][1]["DeviceType"], "SafetyMonitor");
  // UniqueIDs: distinct per device, UUID-shaped (128 bits), the same for the same seed on
  // another start, different for another installation.
  const std::string t = c["Value"][0]["UniqueID"], s = c["Value"][1]["UniqueID"];
  EXPECT_NE(t, s);
  EXPECT_TRUE(std::regex_match(t, std::regex("[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-"
                                             "[0-9a-f]{12}")))
      << t;
  Api again(sky, o);
  EXPECT_EQ(again.telescope_uid(), t);
  o.uid_seed = "machine-b|127.0.0.1:7430|11";
  Api other(sky, o);
  EXPECT_NE(other.telescope_uid(), t);
  // The setup pages exist (the management API requires them).
  for (const char* p :
       {"/setup", "/setup/v1/telescope/0/setup", "/setup/v1/safetymonitor/0/setup"}) {
    HttpResponse r = api.handle(request("GET", p, ""));
    EXPECT_EQ(r.status, 200) << p;
    EXPECT_EQ(r.content_type, "text/html; charset=utf-8");
    EXPECT_NE(r.body.find("<html>"), std::string::npos);
  }
}

// The schema checker itself must be able to fail.
TEST(AlpacaSchemaCheck, RejectsWhatTheDocumentForbids) {
  const json ok = {{"Value", 1.5},
                   {"ClientTransactionID", 1},
                   {"ServerTransactionID", 2},
                   {"ErrorNumber", 0},
                   {"ErrorMessage", ""}};
  EXPECT_EQ(test::check_device_response(ok, "DoubleResponse", true), "");
  json no_id = ok;
  no_id.erase("ServerTransactionID");
  EXPECT_NE(test::check_device_response(no_id, "DoubleResponse", true), "");
  json bad_error = ok;
  bad_error["ErrorNumber"] = 17;
  EXPECT_NE(test::check_device_response(bad_error, "DoubleResponse", true), "");
  EXPECT_NE(test::check_device_response(ok, "BoolResponse", true), "");
  json ra = ok;
  ra["Value"] = 24.5;
  EXPECT_NE(test::check_device_response(ra, "RightAscensionResponse", true), "");
  json pier = ok;
  pier["Value"] = 2;
  EXPECT_NE(test::check_device_response(pier, "PierSideResponse", true), "");
  json date = ok;
  date["Value"] = "2026-12-20 01:00:00";
  EXPECT_NE(test::check_device_response(date, "TelescopeUTCDateResponse", true), "");
}

}  // namespace
}  // namespace plumb::alpaca
