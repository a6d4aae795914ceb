# Plots of the paper's figures through gnuplot (pngcairo): data files, scripts and PNGs.
plumb_module(NAME plot DEPS plumb_core plumb_io)
