"""The registered environments: one module per version, sharing `HRIEnv`."""
