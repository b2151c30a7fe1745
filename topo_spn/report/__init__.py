"""Reproductions of the thesis' results: experiments, their summaries and figures (PNG,
drawn by :mod:`topo_spn.viz.place_grid_figures`)."""
