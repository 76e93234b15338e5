"""Pure geometry: quaternions and frame conversions. No project imports beyond errors."""
