// The Alpaca response schemas, checked in C++ so that the tests need neither the network nor
// a JSON-schema validator at run time. Transcribed from the OpenAPI documents
// AlpacaDeviceAPI_v1.yaml and AlpacaManagementAPI_v1.yaml (ASCOMRemote commit bf34ab38,
// components/responses and components/schemas): the types, enumerations, ranges and the
// date-time pattern. The documents mark no field as required; the API Reference (version 10,
// §2.7) says that every HTTP 200 device response must carry ClientTransactionID,
// ServerTransactionID, ErrorNumber and ErrorMessage, and Value on success, so those are
// required here. ClientTransactionID 0 is accepted: the reference returns 0 when the client sent
// none, although the schema's minimum is 1.
//
//   std::string why = test::check_device_response(json, "DoubleResponse", /*value=*/true);
//   EXPECT_EQ(why, "");   // else the first violation, e.g. "Value: expected a number"
#pragma once

#include <nlohmann/json.hpp>

#include <regex>
#include <set>
#include <string>

namespace plumb::alpaca::test {

inline bool is_uint32(const nlohmann::json& v, uint64_t min = 0) {
  return v.is_number_integer() && v.get<int64_t>() >= static_cast<int64_t>(min) &&
         v.get<int64_t>() <= 4294967295ll;
}

inline bool is_one_of(const nlohmann::json& v, std::initializer_list<int> values) {
  if (!v.is_number_integer()) return false;
  for (int x : values) {
    if (v.get<int64_t>() == x) return true;
  }
  return false;
}

// "" if `j` is a valid 200 response of the named OpenAPI response; else the first problem.
// `value`: the transaction succeeded, so Value must be there (unless a MethodResponse).
inline std::string check_device_response(const nlohmann::json& j, const std::string& response,
                                         bool value) {
  if (!j.is_object()) return "not a JSON object";
  if (!j.contains("ClientTransactionID") || !is_uint32(j["ClientTransactionID"])) {
    return "ClientTransactionID: required, an unsigned 32-bit integer";
  }
  if (!j.contains("ServerTransactionID") || !is_uint32(j["ServerTransactionID"], 1)) {
    return "ServerTransactionID: required, an unsigned 32-bit integer >= 1";
  }
  if (!j.contains("ErrorNumber") || !j["ErrorNumber"].is_number_integer()) {
    return "ErrorNumber: required, an integer";
  }
  const int64_t number = j["ErrorNumber"];
  if (number != 0 && (number < 1024 || number > 4095)) return "ErrorNumber: 0 or 0x400..0xFFF";
  if (!j.contains("ErrorMessage") || !j["ErrorMessage"].is_string()) {
    return "ErrorMessage: required, a string";
  }
  if (!j["ErrorMessage"].get<std::string>().empty() && number == 0) {
    return "ErrorMessage without an ErrorNumber";
  }
  if (response == "MethodResponse") return "";
  if (!j.contains("Value")) return value ? "Value: required on success" : "";
  const nlohmann::json& v = j["Value"];
  if (response == "BoolResponse") return v.is_boolean() ? "" : "Value: expected a boolean";
  if (response == "DoubleResponse") return v.is_number() ? "" : "Value: expected a number";
  if (response == "IntResponse") return v.is_number_integer() ? "" : "Value: expected an integer";
  if (response == "StringResponse") return v.is_string() ? "" : "Value: expected a string";
  if (response == "StringArrayResponse") {
    if (!v.is_array()) return "Value: expected an array";
    for (const auto& s : v) {
      if (!s.is_string()) return "Value: expected strings";
    }
    return "";
  }
  if (response == "RightAscensionResponse") {
    return v.is_number() && v.get<double>() >= 0 && v.get<double>() <= 23.9999999999
               ? ""
               : "Value: a right ascension, 0 to 23.9999999999 hours";
  }
  if (response == "DeclinationResponse") {
    return v.is_number() && std::abs(v.get<double>()) <= 90 ? "" : "Value: a declination, -90..90";
  }
  if (response == "PierSideResponse") return is_one_of(v, {0, 1, -1}) ? "" : "Value: PierSide";
  if (response == "AlignmentModeResponse") {
    return is_one_of(v, {0, 1, 2}) ? "" : "Value: AlignmentMode";
  }
  if (response == "EquatorialCoordinateTypeResponse") {
    return is_one_of(v, {0, 1, 2, 3, 4}) ? "" : "Value: EquatorialCoordinateType";
  }
  if (response == "DriveRateResponse") return is_one_of(v, {0, 1, 2, 3}) ? "" : "Value: DriveRate";
  if (response == "DriveRatesResponse") {
    if (!v.is_array() || v.empty()) return "Value: at least one DriveRate";
    std::set<int64_t> seen;
    for (const auto& r : v) {
      if (!is_one_of(r, {0, 1, 2, 3}) || !seen.insert(r.get<int64_t>()).second) {
        return "Value: unique DriveRates";
      }
    }
    return "";
  }
  if (response == "AxisRatesResponse") {
    if (!v.is_array()) return "Value: an array of AxisRate";
    for (const auto& r : v) {
      if (!r.is_object() || !r.contains("Maximum") || !r.contains("Minimum") ||
          !r["Maximum"].is_number() || !r["Minimum"].is_number()) {
        return "Value: AxisRate needs Maximum and Minimum";
      }
    }
    return "";
  }
  if (response == "TelescopeUTCDateResponse") {
    static const std::regex pattern(
        R"(^(\d{4})-(\d{2})-(\d{2})T(\d{2}):(\d{2}):(\d{2})(?:\.(\d+))?Z$)");
    return v.is_string() && std::regex_match(v.get<std::string>(), pattern)
               ? ""
               : "Value: an ISO 8601 UTC date-time ending in Z";
  }
  if (response == "DeviceStateResponse") {
    if (!v.is_array()) return "Value: an array of DeviceState";
    std::set<std::string> names;
    for (const auto& item : v) {
      if (!item.is_object() || !item.contains("Name") || !item["Name"].is_string() ||
          !item.contains("Value")) {
        return "Value: DeviceState needs Name (string) and Value";
      }
      const auto& x = item["Value"];
      if (!x.is_string() && !x.is_number() && !x.is_boolean()) {
        return "Value: a DeviceState value is a string, number or boolean";
      }
      if (!names.insert(item["Name"]).second) return "Value: DeviceState items must be unique";
    }
    return "";
  }
  return "unknown response type " + response;
}

// The management API's responses: "IntArray", "Description", "ConfiguredDevices".
inline std::string check_management_response(const nlohmann::json& j, const std::string& kind) {
  if (!j.is_object()) return "not a JSON object";
  if (!j.contains("ClientTransactionID") || !is_uint32(j["ClientTransactionID"])) {
    return "ClientTransactionID: an unsigned 32-bit integer";
  }
  if (!j.contains("ServerTransactionID") || !is_uint32(j["ServerTransactionID"])) {
    return "ServerTransactionID: an unsigned 32-bit integer";
  }
  if (!j.contains("Value")) return "Value: required";
  const nlohmann::json& v = j["Value"];
  if (kind == "IntArray") {
    if (!v.is_array()) return "Value: an array";
    for (const auto& x : v) {
      if (!is_uint32(x, 1)) return "Value: integers 1..4294967295";
    }
    return "";
  }
  if (kind == "Description") {
    for (const char* k : {"ServerName", "Manufacturer", "ManufacturerVersion", "Location"}) {
      if (!v.is_object() || !v.contains(k) || !v[k].is_string()) {
        return std::string("Value.") + k + ": a string";
      }
    }
    return "";
  }
  if (kind == "ConfiguredDevices") {
    if (!v.is_array()) return "Value: an array";
    for (const auto& d : v) {
      if (!d.is_object() || !d.contains("DeviceName") || !d["DeviceName"].is_string() ||
          !d.contains("DeviceType") || !d["DeviceType"].is_string() ||
          !d.contains("DeviceNumber") || !is_uint32(d["DeviceNumber"]) || !d.contains("UniqueID") ||
          !d["UniqueID"].is_string()) {
        return "Value: DeviceName, DeviceType, DeviceNumber (uint32) and UniqueID";
      }
    }
    return "";
  }
  return "unknown management response " + kind;
}

}  // namespace plumb::alpaca::test
