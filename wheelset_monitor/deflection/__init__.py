"""deflection."""
