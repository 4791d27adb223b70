"""Views of the virtual gearbox: the gear pair drawn in its plane, and the Rerun sink."""
