# Time scales and observed places: a thin, documented layer over ERFA (Debian liberfa-dev).
plumb_module(NAME astro DEPS plumb_core erfa)
