// The translation unit that compiles a precompiled-header target (cmake/Plumb.cmake).
