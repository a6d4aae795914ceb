#include "bus/transport.h"

#include <charconv>

#include "bus/serial_transport.h"
#include "bus/sim_transport.h"

namespace plumb::bus {

Result<std::unique_ptr<Transport>> open_transport(std::string_view spec) {
  const std::string forms =
      "use serial:DEVICE[:BAUD][:echo] (e.g. serial:/dev/ttyUSB0:115200; ':echo' for an "
      "adapter that hears its own transmission) or sim:SOCKET";
  if (spec.starts_with("sim:")) {
    std::string path(spec.substr(4));
    if (path.empty())
      return Status(StatusCode::kInvalidInput, "bus 'sim:' has no socket; " + forms);
    auto t = SimTransport::connect(path);
    if (!t.ok()) return t.status();
    return std::unique_ptr<Transport>(std::move(t.value()));
  }
  if (spec.starts_with("serial:")) {
    std::string_view rest = spec.substr(7);
    SerialOptions options;
    if (rest.ends_with(":echo")) {
      options.echo = true;
      rest.remove_suffix(5);
    }
    size_t colon = rest.rfind(':');
    std::string device(rest);
    if (colon != std::string_view::npos) {
      std::string_view baud = rest.substr(colon + 1);
      int value = 0;
      auto [end, ec] = std::from_chars(baud.data(), baud.data() + baud.size(), value);
      if (ec != std::errc() || end != baud.data() + baud.size() || value <= 0) {
        return Status(StatusCode::kInvalidInput, "bus '" + std::string(spec) + "': baud '" +
                                                     std::string(baud) +
                                                     "' is not a positive integer; " + forms);
      }
      options.baud = value;
      device = std::string(rest.substr(0, colon));
    }
    if (device.empty()) {
      return Status(StatusCode::kInvalidInput,
                    "bus '" + std::string(spec) + "' has no device; " + forms);
    }
    auto t = SerialTransport::open(device, options);
    if (!t.ok()) return t.status();
    return std::unique_ptr<Transport>(std::move(t.value()));
  }
  return Status(StatusCode::kInvalidInput, "unknown bus '" + std::string(spec) + "'; " + forms);
}

}  // namespace plumb::bus
