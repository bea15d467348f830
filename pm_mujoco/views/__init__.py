"""Views: the plot style, figures and offscreen rendering."""
