"""fmu_support."""
