"""Planning over cost grids (OMPL) and terrain-aware, jerk-limited speed profiles (Ruckig, CasADi)."""

__all__: list[str] = []
