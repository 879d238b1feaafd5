"""Post-processing of experiments and simulations: critical strain, fold changes, microrheology,
the paper's energy estimators."""
