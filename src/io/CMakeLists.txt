plumb_module(NAME io DEPS plumb_core nlohmann_json::nlohmann_json)
