"""controller_fmu."""
