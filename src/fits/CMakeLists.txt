# Plate-solved FITS images: headers through cfitsio, the pixel-to-sky transform through wcslib
# (both Debian: libcfitsio-dev, wcslib-dev), for `plumb pointing refs` (docs/plate-solving.md).
find_package(PkgConfig REQUIRED)
pkg_check_modules(CFITSIO REQUIRED IMPORTED_TARGET cfitsio)
pkg_check_modules(WCSLIB REQUIRED IMPORTED_TARGET wcslib)
plumb_module(NAME fits DEPS plumb_core plumb_astro PkgConfig::CFITSIO PkgConfig::WCSLIB)
