"""Per-window features of music and motion (paper 3.2, 3.3)."""
