"""plant_model."""
